//! The computations of the reproduction, pure functions of the seed: the hand-shake datasets,
//! the filter sweeps, Fig. 12's rows and Fig. 13's runs.

use tworotor_core::control::LawConfig;
use tworotor_core::controller::{ControllerConfig, Gains, Limits, Structure};
use tworotor_core::cra::{self, Mode};
use tworotor_core::estimator::{FilterConfig, FilterKind, run_log};
use tworotor_core::metrics::performance_index;
use tworotor_core::plant::RigParams;
use tworotor_core::scenario::{HandMotion, Scenario};
use tworotor_core::sensors::SensorParams;
use tworotor_core::sim::{Sample, SimConfig, scenario_metrics, simulate};
use tworotor_core::{ConfigError, TS_PAPER};

/// Length of the hand-shake record (s): 4938 samples at Ts.
pub const HANDSHAKE_S: f64 = 120.0;
/// RMS angle of the hand motion (deg).
pub const HANDSHAKE_RMS: f64 = 20.0;
/// The constant gyro bias (deg/s) of the "biased gyro" dataset. The paper names gyro bias as the
/// gyro's main error; 1.6 deg/s is the size at which a complementary filter's optimum lands near
/// the paper's a_c = 5.3 (bias error b/a_c against accelerometer noise R_a a_c Ts/2).
pub const PAPER_BIAS: f64 = 1.6;

/// The hand-shake dataset (rotors off) with a constant gyro bias.
pub fn handshake(seed: u64, bias: f64) -> Result<Vec<Sample>, ConfigError> {
    simulate(&SimConfig {
        sensors: SensorParams {
            gyro_bias: bias,
            ..Default::default()
        },
        scenario: Scenario::Handshake(HandMotion::new(seed, HANDSHAKE_RMS)),
        duration: Some(HANDSHAKE_S),
        seed,
        ..Default::default()
    })
}

/// P of a filter on a dataset, against the encoder (eq. 6).
pub fn p_of(cfg: &FilterConfig, data: &[Sample]) -> Result<f64, ConfigError> {
    let mut f = cfg.build(TS_PAPER)?;
    let ya: Vec<f64> = data.iter().map(|s| s.y_a).collect();
    let yg: Vec<f64> = data.iter().map(|s| s.y_g).collect();
    let th: Vec<f64> = run_log(&mut f, &ya, &yg).iter().map(|e| e.theta).collect();
    let enc: Vec<f64> = data.iter().map(|s| s.theta).collect();
    Ok(performance_index(&th, &enc))
}

pub(crate) fn with(kind: FilterKind, set: impl Fn(&mut FilterConfig)) -> FilterConfig {
    let mut c = FilterConfig::default_for(kind);
    set(&mut c);
    c
}

/// Index of the smallest finite value.
pub fn argmin(v: &[(f64, f64)]) -> usize {
    let mut best = 0;
    for (i, p) in v.iter().enumerate() {
        if p.1 < v[best].1 {
            best = i;
        }
    }
    best
}

/// The a_c grid of Fig. 6: 157 values from 0.5 to 20 in steps of 0.125.
pub fn ac_grid() -> Vec<f64> {
    (0..157).map(|k| 0.5 + 0.125 * k as f64).collect()
}

/// The Q grid of Fig. 8: 10^0 .. 10^8, 10 points a decade.
pub fn q_grid() -> Vec<f64> {
    (0..=80).map(|k| 10f64.powf(k as f64 / 10.0)).collect()
}

/// One row of Fig. 12.
#[derive(Debug, Clone, Copy)]
pub struct Fig12Row {
    pub alpha1: f64,
    pub tau: f64,
    pub gains: Gains,
    pub stable: bool,
    pub os_allpole: f64,
    /// Predicted overshoot of the Fig. 4 structure (pi-d) and of I-PD, continuous time.
    pub os_pi_d: f64,
    pub os_i_pd: f64,
    /// The digital loops at Ts with the complementary filter.
    pub os_pi_d_discrete: f64,
    pub os_i_pd_discrete: f64,
}

/// Overshoot (percent) of a noise-free 1 deg step simulation, from the true angle.
fn sim_overshoot(
    gains: Gains,
    structure: Structure,
    ts: f64,
    filter: FilterConfig,
) -> Result<f64, ConfigError> {
    let cfg = SimConfig {
        sensors: SensorParams::ideal(),
        law: LawConfig {
            filter,
            controller: ControllerConfig {
                gains,
                structure,
                limits: Limits::default(),
            },
            ts,
        },
        scenario: Scenario::Step {
            amplitude: 1.0,
            t_step: 0.0,
        },
        duration: Some(40.0),
        ..Default::default()
    };
    let s = simulate(&cfg)?;
    let peak = s
        .iter()
        .map(|x| x.theta_true)
        .fold(f64::NEG_INFINITY, f64::max);
    if !peak.is_finite() || peak > 1e6 {
        return Ok(f64::NAN);
    }
    Ok(((peak - 1.0) * 100.0).max(0.0))
}

/// Fig. 12: overshoot against alpha_1 from 1.5 to 4.0 in steps of 0.05, CRA in the default mode.
pub fn fig12() -> Result<Vec<Fig12Row>, ConfigError> {
    let rig = RigParams::default();
    let mut fast = FilterConfig::default_for(FilterKind::Cf);
    fast.params.a_c = 2000.0;
    let cf = FilterConfig::default_for(FilterKind::Cf);
    (0..=50)
        .map(|k| {
            let alpha1 = 1.5 + 0.05 * k as f64;
            let d = cra::design(&rig, alpha1, Mode::Ratios)?;
            let a = &d.analysis;
            let os = |m: Option<tworotor_core::metrics::StepMetrics>| {
                m.map_or(f64::NAN, |m| m.overshoot_pct)
            };
            let (ipd, pid_d, ipd_d) = if a.stable {
                (
                    sim_overshoot(a.gains, Structure::IPd, 5e-4, fast)?,
                    sim_overshoot(a.gains, Structure::PiD, TS_PAPER, cf)?,
                    sim_overshoot(a.gains, Structure::IPd, TS_PAPER, cf)?,
                )
            } else {
                (f64::NAN, f64::NAN, f64::NAN)
            };
            Ok(Fig12Row {
                alpha1,
                tau: a.tau,
                gains: a.gains,
                stable: a.stable,
                os_allpole: os(a.i_pd),
                os_pi_d: os(a.pi_d),
                os_i_pd: ipd,
                os_pi_d_discrete: pid_d,
                os_i_pd_discrete: ipd_d,
            })
        })
        .collect()
}

/// One closed-loop run of Fig. 13.
#[derive(Debug, Clone)]
pub struct Fig13Run {
    pub key: &'static str,
    pub label: String,
    pub samples: Vec<Sample>,
    pub mean_overshoot: f64,
    pub max_overshoot: f64,
}

/// Fig. 13: the paper's step sequence with several gain sets, structures and plants.
pub fn fig13(seed: u64) -> Result<Vec<Fig13Run>, ConfigError> {
    let rig = RigParams::default();
    let cra26 = cra::design(&rig, 2.6, Mode::Ratios)?.analysis.gains;
    let runs = [
        (
            "hw_pi_d",
            "hardware gains, pi-d (Fig. 4), linear plant",
            Gains::PAPER_HARDWARE,
            Structure::PiD,
            false,
        ),
        (
            "cra_pi_d",
            "CRA alpha1=2.6, pi-d (Fig. 4), linear plant",
            cra26,
            Structure::PiD,
            false,
        ),
        (
            "cra_i_pd",
            "CRA alpha1=2.6, i-pd, linear plant",
            cra26,
            Structure::IPd,
            false,
        ),
        (
            "hw_pi_d_nl",
            "hardware gains, pi-d (Fig. 4), nonlinear plant",
            Gains::PAPER_HARDWARE,
            Structure::PiD,
            true,
        ),
        (
            "cra_i_pd_nl",
            "CRA alpha1=2.6, i-pd, nonlinear plant",
            cra26,
            Structure::IPd,
            true,
        ),
    ];
    runs.iter()
        .map(|&(key, label, gains, structure, nl)| {
            let cfg = SimConfig {
                rig: if nl {
                    rig.with_nonlinear_effects()
                } else {
                    rig
                },
                law: LawConfig {
                    controller: ControllerConfig {
                        gains,
                        structure,
                        limits: Limits::default(),
                    },
                    ..Default::default()
                },
                scenario: Scenario::paper_steps(),
                seed,
                ..Default::default()
            };
            let samples = simulate(&cfg)?;
            let m = scenario_metrics(&cfg.scenario, &samples);
            let os: Vec<f64> = m.iter().map(|m| m.overshoot_pct).collect();
            Ok(Fig13Run {
                key,
                label: label.to_string(),
                mean_overshoot: os.iter().sum::<f64>() / os.len().max(1) as f64,
                max_overshoot: os.iter().copied().fold(0.0, f64::max),
                samples,
            })
        })
        .collect()
}
