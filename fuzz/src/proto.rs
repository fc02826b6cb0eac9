//! Fuzz target `proto_requests`: every request message of the gRPC API (proto/tworotor/v1),
//! and the record format that `log export` reads back, decoded from arbitrary bytes with prost;
//! then the core validation that the server's handlers run on them, and the core objects that
//! a request which passes validation configures.
//!
//! Checks, for each message type the bytes decode as:
//! - re-encoding is canonical: the encoded length is exact, and encode(decode(encode(m))) is
//!   encode(m);
//! - `FilterConfig` (Estimator.SetFilter): the parameters are checked as the server checks them
//!   (every kind must accept them); a configuration that passes builds, the filter switches to
//!   it bumplessly from each other kind, and its estimates stay finite whatever it is fed,
//!   including NaN and infinities (the core's invariant);
//! - `Gains` (Controller.SetGains): gains and structure that pass validation build a controller
//!   whose motor commands stay finite and inside the PWM range;
//! - `DesignRequest` (Controller.DesignGains): the CRA design never panics and the gains it
//!   returns pass the same validation (with the ratios imposed, up to alpha_1 = 10: beyond, one
//!   design takes seconds here, see [`FUZZ_MAX_ALPHA1`]).
//!
//! The conversions are the server's own (`tworotor_server::convert`), the same functions its
//! handlers call.

use crate::bytes::{Bytes, costly};
use prost::Message;
use std::sync::atomic::AtomicUsize;
use tworotor_core::TS_PAPER;
use tworotor_core::controller::{Controller, ControllerConfig};
use tworotor_core::cra::{self, Mode};
use tworotor_core::estimator::{Estimator, FilterConfig, FilterKind};
use tworotor_core::plant::RigParams;
use tworotor_server::{convert, pb};

pub fn run(data: &[u8]) {
    decode::<pb::Empty>(data);
    decode::<pb::SetpointRequest>(data);
    decode::<pb::SequenceRequest>(data);
    decode::<pb::SequenceStep>(data);
    decode::<pb::MotorPwmRequest>(data);
    decode::<pb::ThrustTestRequest>(data);
    decode::<pb::AcquireControlRequest>(data);
    decode::<pb::ReleaseControlRequest>(data);
    decode::<pb::HeartbeatRequest>(data);
    decode::<pb::EmergencyStopRequest>(data);
    decode::<pb::CalibrateRequest>(data);
    decode::<pb::SubscribeRequest>(data);
    if let Some(m) = decode::<pb::FollowRequest>(data)
        && let Some(s) = m.subscribe
    {
        let _ = convert::max_lag_ns("max_lag_ms", s.max_lag_ms);
    }
    decode::<pb::TelemetrySample>(data);
    // Sensor and command values to drive the configured objects with: the input read again.
    let mut b = Bytes::new(data);
    if let Some(m) = decode::<pb::FilterConfig>(data) {
        filter(&m, &mut b);
    }
    if let Some(m) = decode::<pb::Gains>(data) {
        gains(&m, &mut b);
    }
    if let Some(m) = decode::<pb::DesignRequest>(data) {
        design(&m);
    }
}

fn decode<M: Message + Default + std::fmt::Debug>(data: &[u8]) -> Option<M> {
    let m = M::decode(data).ok()?;
    let e = m.encode_to_vec();
    assert_eq!(m.encoded_len(), e.len(), "encoded_len of {m:?}");
    let again = M::decode(e.as_slice()).expect("a re-encoded message decodes");
    assert_eq!(again.encode_to_vec(), e, "re-encoding {m:?} is not stable");
    Some(m)
}

/// A sensor or command value: mostly plausible, sometimes NaN or infinite. Finite values are
/// kept within +-1e6, far beyond any sensor, so that growth is the filter's, not the input's.
fn input(b: &mut Bytes) -> f64 {
    let v = b.f64(&[0.0, 1.0, -1.0, 15.0, -15.0, 90.0, 1e3, -1e6, 1e6]);
    if v.is_finite() { v.clamp(-1e6, 1e6) } else { v }
}

const SAMPLES: usize = 64;

fn filter(p: &pb::FilterConfig, b: &mut Bytes) {
    let Ok(cfg) = convert::filter_core(p) else {
        return;
    };
    let check = |e: tworotor_core::estimator::Estimate, what: &str| {
        assert!(
            e.theta.is_finite() && e.rate.is_finite() && e.bias.is_finite(),
            "{what}: {e:?} from {cfg:?}"
        );
    };
    let mut f = cfg.build(TS_PAPER).expect("a validated filter builds");
    for _ in 0..SAMPLES {
        let (ya, yg) = (input(b), input(b));
        check(f.update(ya, yg), &format!("update({ya}, {yg})"));
    }
    for from in FilterKind::ALL {
        let mut g = FilterConfig::default_for(from)
            .build(TS_PAPER)
            .expect("the default filter builds");
        for k in 0..8 {
            g.update(k as f64, 1.0);
        }
        g.switch_to(cfg, TS_PAPER)
            .expect("a validated filter is accepted");
        check(g.estimate(), "after the switch");
        for _ in 0..SAMPLES / 4 {
            let (ya, yg) = (input(b), input(b));
            check(
                g.update(ya, yg),
                &format!("update({ya}, {yg}) after the switch"),
            );
        }
    }
}

fn gains(g: &pb::Gains, b: &mut Bytes) {
    let Ok(cfg) = convert::gains_core(g, ControllerConfig::default()) else {
        return;
    };
    let (lo, hi) = (cfg.limits.u_min, cfg.limits.u_max);
    let mut c = Controller::new(ControllerConfig::default(), TS_PAPER)
        .expect("the default controller builds");
    for k in 0..SAMPLES {
        if k == SAMPLES / 4 {
            // As SetGains: a change while running, bumpless.
            c.set_config(cfg).expect("validated gains are accepted");
        }
        let (r, y, w) = (input(b), input(b), input(b));
        let o = c.step(r, y, w);
        assert!(
            o.u.is_finite() && (lo..=hi).contains(&o.u_r) && (lo..=hi).contains(&o.u_l),
            "step({r}, {y}, {w}) gives {o:?} with {cfg:?}"
        );
    }
}

/// Designs the stable driver runs per process, and the largest alpha_1 designed with the ratios
/// imposed (by the stable driver, and under libFuzzer). A design samples the predicted step
/// responses at up to 2e6 points: from alpha_1 = 10 on it takes about 1 s under libFuzzer's
/// sanitizer and seconds in a debug build, which would make each such input a slow unit.
const STABLE_DESIGNS: usize = 8;
const STABLE_MAX_ALPHA1: f64 = 5.0;
const FUZZ_MAX_ALPHA1: f64 = 10.0;
static DESIGNS: AtomicUsize = AtomicUsize::new(0);
static SLOW_DESIGNS: AtomicUsize = AtomicUsize::new(0);

fn design(r: &pb::DesignRequest) {
    if !r.alpha1.is_finite() || r.tau.is_some_and(|t| !t.is_finite()) {
        return;
    }
    if r.tau.is_none() && r.alpha1 > FUZZ_MAX_ALPHA1 {
        return;
    }
    let slow = r.tau.is_none() && r.alpha1 > STABLE_MAX_ALPHA1;
    let allowed = if slow {
        costly(&SLOW_DESIGNS, 0)
    } else {
        costly(&DESIGNS, STABLE_DESIGNS)
    };
    if !allowed {
        return;
    }
    let mode = r.tau.map_or(Mode::Ratios, Mode::Tau);
    if let Ok(d) = cra::design(&RigParams::default(), r.alpha1, mode) {
        let g = d.analysis.gains;
        g.validate()
            .unwrap_or_else(|e| panic!("design({}, {mode:?}) gives {g:?}: {e}", r.alpha1));
    }
}

/// One valid message of every type, each with its fields set, for the corpus and the stable
/// run.
pub fn seeds() -> Vec<Vec<u8>> {
    vec![
        pb::SetpointRequest {
            theta_ref_deg: 15.0,
            ttl_ms: 500,
        }
        .encode_to_vec(),
        pb::SequenceRequest {
            paper: false,
            steps: vec![
                pb::SequenceStep {
                    theta_ref_deg: -15.0,
                    hold_s: 10.0,
                },
                pb::SequenceStep {
                    theta_ref_deg: 0.0,
                    hold_s: 2.5,
                },
            ],
            progress_rate_hz: 10.0,
        }
        .encode_to_vec(),
        pb::Gains {
            kd: 0.86,
            kp: 0.38,
            ki: 0.3,
            structure: pb::Structure::IPd as i32,
        }
        .encode_to_vec(),
        pb::DesignRequest {
            alpha1: 2.6,
            tau: Some(1.05),
            apply: true,
            structure: pb::Structure::PiD as i32,
            model_toml: Some(
                "format = 1\n[effects]\nviscous = { value = 0.5, unit = \"1/s\" }\n".into(),
            ),
        }
        .encode_to_vec(),
        pb::DesignRequest {
            alpha1: 2.6,
            tau: None,
            apply: false,
            structure: 0,
            model_toml: None,
        }
        .encode_to_vec(),
        pb::FilterConfig {
            kind: pb::FilterKind::BiasKalman as i32,
            a_c: Some(5.3),
            q: Some(50_000.0),
            r_a: Some(3.42),
            r_g: Some(1.22),
            q_bias: Some(0.0122),
        }
        .encode_to_vec(),
        pb::FilterConfig {
            kind: pb::FilterKind::Kalman as i32,
            a_c: None,
            q: Some(1e12),
            r_a: Some(1e-300),
            r_g: None,
            q_bias: Some(0.0),
        }
        .encode_to_vec(),
        pb::MotorPwmRequest {
            motor: pb::Motor::Left as i32,
            pwm: 55.0,
            ttl_ms: 200,
        }
        .encode_to_vec(),
        pb::ThrustTestRequest {
            motor: pb::Motor::Right as i32,
            base_pwm: 50.0,
            step_pwm: 10.0,
            duration_s: 5.0,
        }
        .encode_to_vec(),
        pb::AcquireControlRequest {
            client_name: "fuzz".into(),
            takeover: true,
        }
        .encode_to_vec(),
        pb::ReleaseControlRequest {
            lease_id: "0123456789abcdef00000001".into(),
        }
        .encode_to_vec(),
        pb::EmergencyStopRequest {
            reason: "stop".into(),
        }
        .encode_to_vec(),
        pb::CalibrateRequest {
            duration_s: 2.0,
            write: true,
        }
        .encode_to_vec(),
        pb::SubscribeRequest {
            rate_hz: 50.0,
            max_lag_ms: None,
        }
        .encode_to_vec(),
    ]
}
