//! Conversions between the protobuf messages and the core's types, with the checks that a
//! request's values get on the way in (each error names the field). Public so that the fuzz
//! target `proto_requests` runs exactly these.

use super::control_loop::{LoopSample, MotorId, Safety, StatusSnap};
use super::error::ServerError;
use super::pb;
use tworotor_core::controller::{ControllerConfig, Gains, Structure};
use tworotor_core::estimator::{FilterConfig, FilterKind, FilterParams};
use tworotor_core::metrics::StepMetrics;
use tworotor_core::{ConfigError, Shortest};

/// A field that must be a finite number.
pub fn finite(name: &str, v: f64) -> Result<f64, ServerError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(ServerError::InvalidArgument(format!(
            "{name} = {}: must be a finite number",
            Shortest(v)
        )))
    }
}

/// A rate field (messages per second): finite and >= 0 (0: every period).
pub fn rate(name: &str, v: f64) -> Result<f64, ServerError> {
    let v = finite(name, v)?;
    if v < 0.0 {
        return Err(ServerError::InvalidArgument(format!(
            "{name} = {}: must be >= 0",
            Shortest(v)
        )));
    }
    Ok(v)
}

/// The default lag bound of a telemetry subscription (ms), when the request leaves it unset.
pub const DEFAULT_MAX_LAG_MS: u32 = 250;
/// The largest lag bound a subscription may ask for (ms).
pub const MAX_MAX_LAG_MS: u32 = 600_000;

/// A subscription's `max_lag_ms` (field `name`) as nanoseconds: unset gives the default, 0 no
/// time bound.
pub fn max_lag_ns(name: &str, v: Option<u32>) -> Result<Option<u64>, ServerError> {
    match v.unwrap_or(DEFAULT_MAX_LAG_MS) {
        0 => Ok(None),
        ms if ms <= MAX_MAX_LAG_MS => Ok(Some(u64::from(ms) * 1_000_000)),
        ms => Err(ServerError::InvalidArgument(format!(
            "{name} = {ms}: must be at most {MAX_MAX_LAG_MS} (0: no time bound)"
        ))),
    }
}

/// Every how many loop periods a stream at `rate` Hz sends, for a loop at `loop_rate` Hz.
pub fn decimation(rate: f64, loop_rate: f64) -> u64 {
    if rate <= 0.0 || rate >= loop_rate {
        1
    } else {
        (loop_rate / rate).round().max(1.0) as u64
    }
}

pub fn safety_pb(s: Safety) -> pb::SafetyState {
    match s {
        Safety::Disarmed => pb::SafetyState::Disarmed,
        Safety::Armed => pb::SafetyState::Armed,
        Safety::MotorTest => pb::SafetyState::MotorTest,
        Safety::EStop => pb::SafetyState::Estop,
    }
}

pub fn filter_kind_pb(k: FilterKind) -> pb::FilterKind {
    match k {
        FilterKind::Cf => pb::FilterKind::Complementary,
        FilterKind::Kf => pb::FilterKind::Kalman,
        FilterKind::Ikf => pb::FilterKind::IndirectKalman,
        FilterKind::Bkf => pb::FilterKind::BiasKalman,
    }
}

pub fn structure_pb(s: Structure) -> pb::Structure {
    match s {
        Structure::PiD => pb::Structure::PiD,
        Structure::IPd => pb::Structure::IPd,
    }
}

/// The controller structure of field `field`.
pub fn structure_core(v: i32, field: &str) -> Result<Structure, ServerError> {
    match pb::Structure::try_from(v) {
        Ok(pb::Structure::PiD) => Ok(Structure::PiD),
        Ok(pb::Structure::IPd) => Ok(Structure::IPd),
        _ => Err(ServerError::InvalidArgument(format!(
            "{field} = {v}: must be PI_D (1) or I_PD (2)"
        ))),
    }
}

pub fn motor_core(v: i32) -> Result<MotorId, ServerError> {
    match pb::Motor::try_from(v) {
        Ok(pb::Motor::Right) => Ok(MotorId::Right),
        Ok(pb::Motor::Left) => Ok(MotorId::Left),
        _ => Err(ServerError::InvalidArgument(format!(
            "motor = {v}: must be RIGHT (1) or LEFT (2)"
        ))),
    }
}

pub fn filter_pb(c: &FilterConfig) -> pb::FilterConfig {
    pb::FilterConfig {
        kind: filter_kind_pb(c.kind) as i32,
        a_c: Some(c.params.a_c),
        q: Some(c.params.q),
        r_a: Some(c.params.r_a),
        r_g: Some(c.params.r_g),
        q_bias: Some(c.params.q_bias()),
    }
}

/// Estimator.SetFilter's configuration: unset fields take the defaults, and every field given
/// must be valid, also those this kind does not use (they are stored and read back), so the
/// parameters are checked against every kind.
pub fn filter_core(p: &pb::FilterConfig) -> Result<FilterConfig, ServerError> {
    let kind = match pb::FilterKind::try_from(p.kind) {
        Ok(pb::FilterKind::Complementary) => FilterKind::Cf,
        Ok(pb::FilterKind::Kalman) => FilterKind::Kf,
        Ok(pb::FilterKind::IndirectKalman) => FilterKind::Ikf,
        Ok(pb::FilterKind::BiasKalman) => FilterKind::Bkf,
        _ => {
            return Err(ServerError::InvalidArgument(format!(
                "kind = {}: must be COMPLEMENTARY, KALMAN, INDIRECT_KALMAN or BIAS_KALMAN",
                p.kind
            )));
        }
    };
    let d = FilterParams::default();
    let c = FilterConfig {
        kind,
        params: FilterParams {
            a_c: p.a_c.unwrap_or(d.a_c),
            q: p.q.unwrap_or(d.q),
            r_a: p.r_a.unwrap_or(d.r_a),
            r_g: p.r_g.unwrap_or(d.r_g),
            q_bias: p.q_bias,
            bias_p0: d.bias_p0,
        },
    };
    for k in FilterKind::ALL {
        FilterConfig {
            kind: k,
            params: c.params,
        }
        .validate()
        .map_err(in_request_terms)?;
    }
    Ok(c)
}

/// Where the core's name of a parameter is not the request's field: (core, request). The core
/// says `kf_q` (as the FMU's variable does, beside `a_c`); FilterConfig says `q`.
const CORE_TO_REQUEST: &[(&str, &str)] = &[("kf_q", "q")];

/// A core configuration error as INVALID_ARGUMENT, naming the request's own field.
fn in_request_terms(e: ConfigError) -> ServerError {
    let field = |name: &'static str| {
        CORE_TO_REQUEST
            .iter()
            .find(|(core, _)| *core == name)
            .map_or(name, |(_, request)| request)
    };
    let e = match e {
        ConfigError::NonFinite { name, value } => ConfigError::NonFinite {
            name: field(name),
            value,
        },
        ConfigError::OutOfRange { name, value, limit } => ConfigError::OutOfRange {
            name: field(name),
            value,
            limit,
        },
        other => other,
    };
    ServerError::InvalidArgument(e.to_string())
}

pub fn gains_pb(c: &ControllerConfig) -> pb::Gains {
    pb::Gains {
        kd: c.gains.kd,
        kp: c.gains.kp,
        ki: c.gains.ki,
        structure: structure_pb(c.structure) as i32,
    }
}

/// Controller.SetGains: `base` (the configuration in use) with the gains and structure of `g`,
/// validated.
pub fn gains_core(g: &pb::Gains, base: ControllerConfig) -> Result<ControllerConfig, ServerError> {
    let structure = structure_core(g.structure, "structure")?;
    let gains = Gains {
        kp: g.kp,
        ki: g.ki,
        kd: g.kd,
    };
    gains.validate().map_err(in_request_terms)?;
    Ok(ControllerConfig {
        gains,
        structure,
        ..base
    })
}

/// A step's summary as a sequence stream reports it (a step that did not settle has
/// settling time -1).
pub fn step_summary_pb(step: u32, m: &StepMetrics) -> pb::StepSummary {
    pb::StepSummary {
        step,
        from_deg: m.from,
        to_deg: m.to,
        overshoot_pct: m.overshoot_pct,
        settling_time_s: m.settling_time.unwrap_or(-1.0),
        steady_state_error_deg: m.steady_state_error,
        iae: m.iae,
    }
}

/// The protobuf form of a loop sample, with the subscriber's drop count so far.
pub fn sample_pb(s: &LoopSample, dropped: u64) -> pb::TelemetrySample {
    pb::TelemetrySample {
        t_s: s.t,
        seq: s.seq,
        theta_ref_deg: s.theta_ref,
        theta_deg: s.theta,
        theta_hat_deg: s.theta_hat,
        y_a_deg: s.y_a,
        y_g_dps: s.y_g,
        u: s.u,
        u_r: s.u_r,
        u_l: s.u_l,
        filter: s.filter.map_or(0, |k| filter_kind_pb(k) as i32),
        safety: safety_pb(s.safety) as i32,
        loop_work_us: s.work_us,
        loop_late_us: s.late_us,
        late_periods: s.late_periods,
        dropped,
        bias_hat_dps: s.bias_hat,
        wall_time_unix_ns: s.wall_ns,
        rig_healthy: s.healthy,
        link_rtt_us: s.link_rtt_us,
    }
}

/// The link section of Session.GetStatus.
pub fn link_pb(l: tworotor_rig::serial::LinkStats) -> pb::LinkStatus {
    pb::LinkStatus {
        connected: l.connected,
        down_cause: l.down_cause,
        reconnects: l.reconnects,
        frames_tx: l.frames_tx,
        frames_rx: l.frames_rx,
        frames_lost: l.frames_lost,
        corrupt_frames: l.corrupt,
        timeouts: l.timeouts,
        rtt_last_us: l.timing.rtt_last_us,
        rtt_p50_us: l.timing.rtt_p50_us,
        rtt_max_us: l.timing.rtt_max_us,
        mcu_state: l.mcu_state.map(|m| format!("{m:?}")).unwrap_or_default(),
        firmware: l.firmware,
        uplink_latency_us: l.timing.uplink_us,
        downlink_latency_us: l.timing.downlink_us,
        mcu_period_us: l.timing.mcu_period_us,
        mcu_period_jitter_us: l.timing.mcu_period_jitter_us,
        not_armed_frames: l.not_armed,
    }
}

/// Session.GetStatus from the loop's snapshot and what only the server knows (the lease holder,
/// the period and the envelope).
pub fn status_pb(s: StatusSnap, lease_holder: String, ts: f64, envelope_deg: f64) -> pb::Status {
    pb::Status {
        safety: safety_pb(s.safety) as i32,
        latched_cause: s.latched_cause,
        estop_latched: s.estop,
        lease_holder,
        rig_healthy: s.rig_healthy,
        rig: s.rig,
        time_s: s.last.t,
        seq: s.last.seq,
        theta_ref_deg: s.last.theta_ref,
        theta_deg: s.last.theta,
        theta_hat_deg: s.last.theta_hat,
        estimator_settled: s.settled,
        loop_period_s: ts,
        overruns: s.overruns,
        late_periods: s.late_periods,
        sequence_running: s.sequence_running,
        envelope_deg,
        realtime: s.realtime,
        link: s.link.map(link_pb),
        later_estops: s.later_estops,
        last_estop_reason: s.last_estop_reason,
    }
}
