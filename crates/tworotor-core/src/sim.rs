//! Closed-loop simulation at the controller period: plant, sensors, estimator and controller.
//!
//! Order within period k (t_k = k Ts): sample the sensors at the plant state x(t_k), run the
//! control law on those readings, record the sample, then hold the command over [t_k, t_k+1)
//! while the plant advances (zero-order hold, no computation delay).

use super::control::{ControlLaw, LawConfig};
use super::controller::{ControllerConfig, Gains, Limits, Structure};
use super::estimator::FilterConfig;
use super::estimator::{Estimate, Estimator};
use super::metrics::{StepMetrics, step_metrics};
use super::metrics::{performance_index, rms};
use super::plant::{Plant, RigParams};
use super::scenario::Scenario;
use super::sensors::{Readings, SensorParams, Sensors};
use super::{ConfigError, check};

/// One recorded period.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sample {
    /// Time (s).
    pub t: f64,
    /// Reference (deg).
    pub theta_ref: f64,
    /// Encoder angle (deg).
    pub theta: f64,
    /// Estimated angle (deg).
    pub theta_hat: f64,
    /// Accelerometer inclination (deg).
    pub y_a: f64,
    /// Gyro (deg/s).
    pub y_g: f64,
    /// Differential command (PWM).
    pub u: f64,
    /// Right motor PWM.
    pub u_r: f64,
    /// Left motor PWM.
    pub u_l: f64,
    /// True (unquantized) angle (deg); not part of the CSV.
    pub theta_true: f64,
    /// Estimated gyro bias (deg/s); not part of the CSV.
    pub bias_hat: f64,
}

/// The rig's model: plant and sensors.
#[derive(Debug, Clone)]
pub struct SimulatedRig {
    /// The plant.
    pub plant: Plant,
    /// The sensors.
    pub sensors: Sensors,
}

impl SimulatedRig {
    /// A rig at rest at theta = 0.
    pub fn new(
        rig: RigParams,
        sensors: SensorParams,
        ts: f64,
        seed: u64,
    ) -> Result<Self, ConfigError> {
        Ok(SimulatedRig {
            plant: Plant::new(rig, ts)?,
            sensors: Sensors::new(sensors, seed)?,
        })
    }

    /// Reads the sensors at the current instant.
    pub fn read(&mut self) -> Readings {
        let s = self.plant.state();
        let ts = self.plant.ts();
        self.sensors.sample(&s, ts)
    }

    /// Holds the PWM pair over one period.
    pub fn apply(&mut self, u_r: f64, u_l: f64) {
        self.plant.step(u_r, u_l);
    }

    /// Holds the PWM pair over one period with the motors off: the bar returns to rest at 0 deg
    /// as a real bar drops back onto its rest. The plant of eq. (4) has no gravity torque (nor has
    /// a model file without a pendulum or an imbalance term), so a bar let go far out would otherwise stop wherever friction left it, its encoder angle
    /// outside the arming envelope. The bar follows the exact solution of the critically damped
    /// theta'' = -2 w theta' - w^2 theta (w = [`REST_RATE`]) over Ts from the period's start;
    /// the rotor thrusts keep following the plant's own lags.
    pub fn apply_resting(&mut self, u_r: f64, u_l: f64) {
        let [theta, omega, ..] = self.plant.raw_state();
        self.plant.step(u_r, u_l);
        let (w, t) = (REST_RATE, self.plant.ts());
        let c = omega + w * theta;
        let e = (-w * t).exp();
        let mut x = self.plant.raw_state();
        x[0] = (theta + c * t) * e;
        x[1] = (omega - w * c * t) * e;
        let pwm = self.plant.last_pwm();
        self.plant.set_raw_state(x, pwm);
    }
}

/// How fast a bar with its motors off returns to rest (rad/s): the natural frequency of a
/// critically damped return, so from 60 deg at 100 deg/s it is within 1 deg of level in about
/// 2 s of rig time.
pub const REST_RATE: f64 = 4.0;

/// Everything a simulation needs.
#[derive(Debug, Clone)]
pub struct SimConfig {
    /// Plant parameters.
    pub rig: RigParams,
    /// Sensor parameters.
    pub sensors: SensorParams,
    /// Estimator, controller and Ts.
    pub law: LawConfig,
    /// Scenario.
    pub scenario: Scenario,
    /// Duration (s); `None` for the scenario's own.
    pub duration: Option<f64>,
    /// Noise seed.
    pub seed: u64,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            rig: RigParams::default(),
            sensors: SensorParams::default(),
            law: LawConfig::default(),
            scenario: Scenario::paper_steps(),
            duration: None,
            seed: 1,
        }
    }
}

/// A closed-loop run as `tworotor simulate` and the Python module's `simulate` take it: names
/// and defaults of the CLI's flags.
#[derive(Debug, Clone)]
pub struct SimOptions {
    /// `paper-steps`, `step:X` or `handshake`.
    pub scenario: String,
    pub filter: FilterConfig,
    pub gains: Gains,
    pub structure: Structure,
    /// The plant's nonlinear effects on ([`RigParams::with_nonlinear_effects`]).
    pub nonlinear: bool,
    /// A rig model (`rig-model.toml`) to fly instead of Table 2: its plant, its gyro bias added
    /// to `sensors`', its u_nom. None: Table 2, bit for bit.
    pub model: Option<crate::rig_model::RigModel>,
    pub sensors: SensorParams,
    pub ts: f64,
    /// None: the scenario's own.
    pub duration: Option<f64>,
    pub seed: u64,
}

impl SimOptions {
    /// The simulation these options describe (the scenario parsed, the limits the defaults).
    pub fn config(&self) -> Result<SimConfig, ConfigError> {
        let (rig, sensors, limits) = match &self.model {
            None if self.nonlinear => (
                RigParams::default().with_nonlinear_effects(),
                self.sensors,
                Limits::default(),
            ),
            None => (RigParams::default(), self.sensors, Limits::default()),
            Some(_) if self.nonlinear => {
                return Err(ConfigError::Invalid(
                    "nonlinear and a rig model: the model says which effects are on".into(),
                ));
            }
            Some(m) => {
                m.check_period(self.ts)?;
                let limits = Limits {
                    u_nom: m.u_nom,
                    ..Limits::default()
                };
                (m.rig_params(), m.sensor_params(self.sensors), limits)
            }
        };
        Ok(SimConfig {
            rig,
            sensors,
            law: LawConfig {
                filter: self.filter,
                controller: ControllerConfig {
                    gains: self.gains,
                    structure: self.structure,
                    limits,
                },
                ts: self.ts,
            },
            scenario: Scenario::parse(&self.scenario, self.seed)?,
            duration: self.duration,
            seed: self.seed,
        })
    }
}

/// The estimation error of a run: the paper's index P (eq. 6) and the RMS of theta_hat against
/// the encoder.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct EstimationError {
    #[serde(rename = "P")]
    pub p: f64,
    pub rms: f64,
}

/// What `simulate --json` prints and the Python module's `simulate` attaches to its frame.
/// (Fields in alphabetical order, as the JSON objects of the CLI are.)
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RunSummary {
    pub estimation: EstimationError,
    pub max_abs_u: f64,
    pub n: usize,
    pub steps: Vec<StepMetrics>,
    pub ts: f64,
}

impl RunSummary {
    /// The summary of `samples`, a run of `cfg`.
    pub fn of(cfg: &SimConfig, samples: &[Sample]) -> Self {
        let th: Vec<f64> = samples.iter().map(|x| x.theta_hat).collect();
        let enc: Vec<f64> = samples.iter().map(|x| x.theta).collect();
        RunSummary {
            estimation: EstimationError {
                p: performance_index(&th, &enc),
                rms: rms(&th, &enc),
            },
            max_abs_u: samples.iter().map(|x| x.u.abs()).fold(0.0, f64::max),
            n: samples.len(),
            steps: scenario_metrics(&cfg.scenario, samples),
            ts: cfg.law.ts,
        }
    }
}

/// Runs the configured simulation and returns one sample per period.
pub fn simulate(cfg: &SimConfig) -> Result<Vec<Sample>, ConfigError> {
    let ts = super::sample_period(cfg.law.ts)?;
    let dur = cfg
        .duration
        .unwrap_or_else(|| cfg.scenario.default_duration());
    check(
        "duration",
        dur,
        |v| v > 0.0 && v <= 1e7,
        "must be in (0, 1e7] s",
    )?;
    let n = (dur / ts).round() as usize;
    let mut law = ControlLaw::new(cfg.law)?;
    let mut rig = SimulatedRig::new(cfg.rig, cfg.sensors, ts, cfg.seed)?;
    let mut out = Vec::with_capacity(n);
    if let Scenario::Handshake(hand) = &cfg.scenario {
        // Rotors off: the hand moves the bar, the estimator watches.
        for k in 0..n {
            let t = k as f64 * ts;
            let (theta, omega, alpha) = hand.at(t);
            let st = super::plant::PlantState {
                theta,
                omega,
                alpha,
                ..Default::default()
            };
            let r = rig.sensors.sample(&st, ts);
            let est = law.filter_mut().update(r.y_a, r.y_g);
            out.push(record(t, 0.0, &r, &est, [0.0; 3], theta));
        }
        return Ok(out);
    }
    for k in 0..n {
        let t = k as f64 * ts;
        let r_ref = cfg.scenario.reference(t);
        let theta_true = rig.plant.state().theta;
        let r = rig.read();
        let o = law.step(r_ref, r.y_a, r.y_g);
        out.push(record(
            t,
            r_ref,
            &r,
            &o.est,
            [o.out.u, o.out.u_r, o.out.u_l],
            theta_true,
        ));
        rig.apply(o.out.u_r, o.out.u_l);
    }
    Ok(out)
}

fn record(t: f64, theta_ref: f64, r: &Readings, e: &Estimate, u: [f64; 3], truth: f64) -> Sample {
    Sample {
        t,
        theta_ref,
        theta: r.theta_enc,
        theta_hat: e.theta,
        y_a: r.y_a,
        y_g: r.y_g,
        u: u[0],
        u_r: u[1],
        u_l: u[2],
        theta_true: truth,
        bias_hat: e.bias,
    }
}

/// Step metrics of the encoder angle for each step of the scenario; each step's window ends at
/// the next step or at the end of the run.
pub fn scenario_metrics(scenario: &Scenario, samples: &[Sample]) -> Vec<StepMetrics> {
    let t: Vec<f64> = samples.iter().map(|s| s.t).collect();
    let y: Vec<f64> = samples.iter().map(|s| s.theta).collect();
    let steps = scenario.steps();
    let t_last = t.last().copied().unwrap_or(0.0) + 1e-9;
    steps
        .iter()
        .enumerate()
        .filter_map(|(i, &(ts, from, to))| {
            let end = steps.get(i + 1).map_or(t_last, |n| n.0);
            step_metrics(&t, &y, ts, end, from, to)
        })
        .collect()
}
