//! The two models behind the FMI functions, on top of the core: what to build from the
//! parameter values, what a communication step does, and what the outputs are.
//!
//! Values of all variables live in one `Vec<f64>` indexed like the variable table (integers and
//! booleans are exact in an f64).

use crate::vars::{Kind, Var};
use tworotor_core::control::{ControlLaw, LawConfig};
use tworotor_core::controller::{ControllerConfig, Gains, Limits, Structure};
use tworotor_core::estimator::{Estimator, FilterConfig, FilterKind, FilterParams};
use tworotor_core::plant::{Plant, RigParams};
use tworotor_core::sensors::{Readings, SensorParams, Sensors};

/// Index of a named variable in a table.
pub fn index(vars: &[Var], name: &str) -> usize {
    vars.iter()
        .position(|v| v.name == name)
        .unwrap_or_else(|| unreachable!("no variable {name} in the table"))
}

/// Index of a named variable, evaluated at compile time for the hot paths.
const fn pos(vars: &[Var], name: &str) -> usize {
    let n = name.as_bytes();
    let mut i = 0;
    while i < vars.len() {
        let v = vars[i].name.as_bytes();
        if v.len() == n.len() {
            let mut k = 0;
            while k < n.len() && v[k] == n[k] {
                k += 1;
            }
            if k == n.len() {
                return i;
            }
        }
        i += 1;
    }
    panic!("variable missing from the table")
}

const C_REF: usize = pos(crate::vars::CONTROLLER, "theta_ref");
const C_YA: usize = pos(crate::vars::CONTROLLER, "y_a");
const C_YG: usize = pos(crate::vars::CONTROLLER, "y_g");
const C_OUT: [usize; 5] = [
    pos(crate::vars::CONTROLLER, "u"),
    pos(crate::vars::CONTROLLER, "u_R"),
    pos(crate::vars::CONTROLLER, "u_L"),
    pos(crate::vars::CONTROLLER, "theta_hat"),
    pos(crate::vars::CONTROLLER, "bias_hat"),
];
const P_UR: usize = pos(crate::vars::PLANT, "u_R");
const P_UL: usize = pos(crate::vars::PLANT, "u_L");
const P_OUT: [usize; 4] = [
    pos(crate::vars::PLANT, "theta"),
    pos(crate::vars::PLANT, "theta_dot"),
    pos(crate::vars::PLANT, "y_a"),
    pos(crate::vars::PLANT, "y_g"),
];

/// Start values of a table (NaN where there is none; outputs are computed).
pub fn start_values(kind: Kind) -> Vec<f64> {
    kind.vars().iter().map(|v| v.start.unwrap_or(0.0)).collect()
}

struct Get<'a> {
    vars: &'static [Var],
    vals: &'a [f64],
}

impl Get<'_> {
    fn f(&self, name: &str) -> f64 {
        self.vals[index(self.vars, name)]
    }
    fn i(&self, name: &str) -> i32 {
        self.f(name) as i32
    }
    fn b(&self, name: &str) -> bool {
        self.f(name) != 0.0
    }
}

fn law_config(vals: &[f64]) -> Result<LawConfig, String> {
    let g = Get {
        vars: Kind::Controller.vars(),
        vals,
    };
    let cfg = LawConfig {
        filter: FilterConfig {
            kind: FilterKind::from_code(g.i("filter")).map_err(|e| e.to_string())?,
            params: FilterParams {
                a_c: g.f("a_c"),
                q: g.f("kf_q"),
                r_a: g.f("r_a"),
                r_g: g.f("r_g"),
                q_bias: Some(g.f("q_bias")),
                ..FilterParams::default()
            },
        },
        controller: ControllerConfig {
            gains: Gains {
                kp: g.f("kp"),
                ki: g.f("ki"),
                kd: g.f("kd"),
            },
            structure: Structure::from_code(g.i("structure")).map_err(|e| e.to_string())?,
            limits: Limits {
                u_nom: g.f("u_nom"),
                u_min: g.f("u_min"),
                u_max: g.f("u_max"),
            },
        },
        ts: g.f("Ts"),
    };
    cfg.filter.validate().map_err(|e| e.to_string())?;
    Ok(cfg)
}

fn rig_config(vals: &[f64]) -> (RigParams, SensorParams, u64, f64) {
    let g = Get {
        vars: Kind::Plant.vars(),
        vals,
    };
    let rig = RigParams {
        a: g.f("a"),
        b: g.f("b"),
        l: g.f("l"),
        j: g.f("J"),
        u_nom: g.f("u_nom"),
        pwm_min: g.f("pwm_min"),
        pwm_max: g.f("pwm_max"),
        saturation: g.b("saturation"),
        dead_band: g.f("dead_band"),
        viscous: g.f("viscous"),
        coulomb: g.f("coulomb"),
        pendulum: g.f("pendulum"),
        imbalance: g.f("imbalance"),
        thrust_quadratic: g.f("thrust_quadratic"),
        thrust_cubic: g.f("thrust_cubic"),
        delay: g.i("delay").max(0) as u32,
    };
    let sensors = SensorParams {
        noise: g.b("noise"),
        r_a: g.f("r_a"),
        r_g: g.f("r_g"),
        lever_arm: g.f("lever_arm"),
        gyro_bias: g.f("gyro_bias"),
        gyro_bias_rw: 0.0,
        encoder_counts: 0,
    };
    (rig, sensors, g.i("seed") as u64, g.f("theta0"))
}

/// The controller: the core's control law sampled at its own period.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ControllerModel {
    law: ControlLaw,
    t_start: f64,
    k: u64,
    out: [f64; 5],
}

/// The plant: the core's rig model and sensors.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlantModel {
    rig: RigParams,
    plant: Plant,
    sensors: Sensors,
    readings: Readings,
}

/// Either model.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[expect(
    clippy::large_enum_variant,
    reason = "an instance holds one model, built once; boxing the plant would buy nothing"
)]
pub enum Model {
    /// TwoRotorController.
    Controller(ControllerModel),
    /// TwoRotorPlant.
    Plant(PlantModel),
}

const PLANT_MAX_SUBSTEP: f64 = 1.0;

impl Model {
    /// Builds the model from parameter values at start time `t0`. The error names the parameter.
    pub fn build(kind: Kind, vals: &[f64], t0: f64) -> Result<Model, String> {
        match kind {
            Kind::Controller => {
                let cfg = law_config(vals)?;
                let law = ControlLaw::new(cfg).map_err(|e| e.to_string())?;
                let u_nom = cfg.controller.limits.u_nom;
                Ok(Model::Controller(ControllerModel {
                    law,
                    t_start: t0,
                    k: 0,
                    out: [0.0, u_nom, u_nom, 0.0, 0.0],
                }))
            }
            Kind::Plant => {
                let (rig, sp, seed, theta0) = rig_config(vals);
                let mut plant = Plant::new(rig, 0.0243).map_err(|e| e.to_string())?;
                plant.reset(theta0, 0.0);
                let mut sensors = Sensors::new(sp, seed).map_err(|e| e.to_string())?;
                let readings = sensors.sample(&plant.state(), 0.0243);
                Ok(Model::Plant(PlantModel {
                    rig,
                    plant,
                    sensors,
                    readings,
                }))
            }
        }
    }

    /// Checks a model read from a serialized FMU state, which may come from anywhere: its
    /// configuration must be one `build` accepts, and every number it steps from must be finite.
    /// The plant's discretization is rebuilt from its parameters (never trusted from the bytes).
    pub fn validate_restored(&mut self) -> Result<(), String> {
        let bad = |what: &str| Err(format!("serialized state refused: {what}"));
        match self {
            Model::Controller(m) => {
                let cfg = *m.law.config();
                ControlLaw::new(cfg).map_err(|e| format!("serialized state refused: {e}"))?;
                let e = m.law.filter().estimate();
                if !m.t_start.is_finite()
                    || m.out.iter().any(|v| !v.is_finite())
                    || ![e.theta, e.rate, e.bias].iter().all(|v| v.is_finite())
                {
                    return bad("a non-finite controller state");
                }
            }
            Model::Plant(m) => {
                let mut p = Plant::new(m.rig, m.plant.ts())
                    .map_err(|e| format!("serialized state refused: {e}"))?;
                let (x, u) = (m.plant.raw_state(), m.plant.last_pwm());
                if x.iter().chain(&u).any(|v| !v.is_finite()) {
                    return bad("a non-finite plant state");
                }
                p.set_pending(&m.plant.pending())
                    .map_err(|e| format!("serialized state refused: {e}"))?;
                Sensors::new(*m.sensors.params(), 0)
                    .map_err(|e| format!("serialized state refused: {e}"))?;
                let r = &m.readings;
                if ![r.y_a, r.y_g, r.theta_enc].iter().all(|v| v.is_finite()) {
                    return bad("non-finite sensor readings");
                }
                p.set_raw_state(x, u);
                m.plant = p;
            }
        }
        Ok(())
    }

    /// Controller sample instants (plant sub-steps) one doStep may cover: a larger step is
    /// refused, so that no host can make a single call run for minutes.
    pub const MAX_SAMPLES_PER_STEP: f64 = 1e7;

    /// The number of controller samples (plant sub-steps) a step of `h` covers.
    pub fn samples_in(&self, h: f64) -> f64 {
        match self {
            Model::Controller(m) => h / m.law.config().ts,
            Model::Plant(_) => h / PLANT_MAX_SUBSTEP,
        }
    }

    /// Writes the outputs into `vals`.
    pub fn write_outputs(&self, vals: &mut [f64]) {
        match self {
            Model::Controller(m) => {
                for (k, v) in C_OUT.iter().zip(m.out) {
                    vals[*k] = v;
                }
            }
            Model::Plant(m) => {
                let s = m.plant.state();
                let o = [s.theta, s.omega, m.readings.y_a, m.readings.y_g];
                for (k, v) in P_OUT.iter().zip(o) {
                    vals[*k] = v;
                }
            }
        }
    }

    /// Applies changed tunable parameters (bumplessly). On error nothing changes.
    pub fn retune(&mut self, vals: &[f64]) -> Result<(), String> {
        match self {
            Model::Controller(m) => {
                let cfg = law_config(vals)?;
                let mut law = m.law.clone();
                if cfg.filter != law.config().filter {
                    law.set_filter(cfg.filter).map_err(|e| e.to_string())?;
                }
                if cfg.controller != law.config().controller {
                    law.set_controller(cfg.controller)
                        .map_err(|e| e.to_string())?;
                }
                m.law = law;
                Ok(())
            }
            Model::Plant(_) => Ok(()),
        }
    }

    /// Advances from `t` by `h` with the inputs in `vals`; then writes the outputs.
    pub fn do_step(&mut self, vals: &mut [f64], t: f64, h: f64) {
        match self {
            Model::Controller(m) => {
                let (r, ya, yg) = (vals[C_REF], vals[C_YA], vals[C_YG]);
                let ts = m.law.config().ts;
                let end = t + h;
                let eps = 1e-9 * ts;
                // Every sample instant t_k = t_start + k Ts in [t, t + h) reads the (held) inputs.
                while m.t_start + m.k as f64 * ts < end - eps {
                    let o = m.law.step(r, ya, yg);
                    m.out = [o.out.u, o.out.u_r, o.out.u_l, o.est.theta, o.est.bias];
                    m.k += 1;
                }
            }
            Model::Plant(m) => {
                let (ur, ul) = (vals[P_UR], vals[P_UL]);
                let n = (h / PLANT_MAX_SUBSTEP).ceil().max(1.0);
                let hs = h / n;
                if m.plant.ts() != hs {
                    // Exact ZOH for this step size; the state carries over.
                    if let Ok(mut p) = Plant::new(m.rig, hs) {
                        p.set_raw_state(m.plant.raw_state(), m.plant.last_pwm());
                        // The same number of commands stays on its way (delay counts steps).
                        if p.set_pending(&m.plant.pending()).is_ok() {
                            m.plant = p;
                        }
                    }
                }
                for _ in 0..n as u64 {
                    m.plant.step(ur, ul);
                }
                m.readings = m.sensors.sample(&m.plant.state(), h);
            }
        }
        self.write_outputs(vals);
    }

    /// The controller's current estimate, for logging.
    pub fn theta_hat(&self) -> Option<f64> {
        match self {
            Model::Controller(m) => Some(m.law.filter().estimate().theta),
            Model::Plant(_) => None,
        }
    }
}
