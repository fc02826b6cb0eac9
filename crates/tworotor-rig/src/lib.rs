//! The rig interface that the server's control loop drives, and the built-in simulated rig.
//!
//! A rig is read once per period (sensors at t_k) and then commanded (the PWM pair held until the
//! next period). Three rigs implement it: the built-in simulation, a plant FMU, and the hardware
//! over its serial link (`serial`, with its wire protocol in `wire`, its timing in `link_timing`,
//! where the link runs in `link_endpoint`: a serial device or TCP, calibration in `calib`, and
//! the firmware emulator in `emulator`, on its end of the link from `emulator_link`: a
//! pseudo-terminal from `pty` on Unix, or TCP). `realtime` is the thread priority and timer
//! resolution of the threads that keep a rig's time. `sidecar` is the USB cable of an emulated
//! RP2040 (firmware/rp2040/sim), on a pty too (Unix).

pub mod calib;
pub mod emulator;
mod emulator_link;
pub mod link_endpoint;
pub mod link_timing;
#[cfg(unix)]
pub mod pty;
pub mod realtime;
pub mod serial;
#[cfg(unix)]
pub mod sidecar;
pub mod spec;
pub mod wire;

pub use spec::{RigSpec, SIM_RIG, open};

use tworotor_core::controller::Limits;
use tworotor_core::plant::RigParams;
use tworotor_core::sensors::SensorParams;
use tworotor_core::{ConfigError, sim};

/// One period's sensor readings.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RigReading {
    /// Rig time (s).
    pub t: f64,
    /// Accelerometer inclination (deg).
    pub y_a: f64,
    /// Gyro (deg/s).
    pub y_g: f64,
    /// Encoder angle (deg).
    pub theta: f64,
}

/// A rig failure: the link is down or the data cannot be trusted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RigError {
    #[error("rig link down: {0}")]
    LinkDown(String),
}

/// A rig's view of itself, for status and calibration.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Diagnostics {
    /// Link measurements, for a rig behind a link.
    pub link: Option<serial::LinkStats>,
    /// The last raw sensor frame, for a rig that has raw readings.
    pub raw: Option<wire::SensorFrame>,
}

/// What the control loop needs from a rig.
pub trait Rig: Send {
    /// A short description ("sim", "fmu:PATH", "serial:DEV").
    fn name(&self) -> String;
    /// Sensor readings at the current instant.
    fn read(&mut self) -> Result<RigReading, RigError>;
    /// Holds this PWM pair over the next period.
    fn command(&mut self, u_r: f64, u_l: f64) -> Result<(), RigError>;
    /// Makes the motors safe now, between periods (e-stop, disarm). The loop's next `command`
    /// holds the safe PWM anyway, so a rig whose time only moves at `command` (the simulated and
    /// FMU rigs) needs nothing here; a hardware link sends its stop at once.
    fn halt(&mut self) -> Result<(), RigError> {
        Ok(())
    }
    /// Tells the rig that the loop is about to drive the motors (arming, motor test). A hardware
    /// link arms its MCU here; the next `command` carries the first PWM.
    fn arm(&mut self) -> Result<(), RigError> {
        Ok(())
    }
    /// What the rig can tell about itself beyond its readings (a link's measurements, the last
    /// raw sensor frame); nothing for a rig without a link.
    fn diagnostics(&self) -> Diagnostics {
        Diagnostics::default()
    }
    /// The calibration in use, for a rig that has one.
    fn calibration(&self) -> Option<calib::Calibration> {
        None
    }
    /// Replaces the calibration.
    fn set_calibration(&mut self, _c: calib::Calibration) -> Result<(), RigError> {
        Err(RigError::LinkDown(format!(
            "the {} rig has no calibration",
            self.name()
        )))
    }
    /// The PWM of a motor in its safe state (off).
    fn safe_pwm(&self) -> f64;
    /// The PWM range a motor accepts.
    fn pwm_range(&self) -> (f64, f64);
    /// The operating point u_nom.
    fn u_nom(&self) -> f64;
    /// The controller's PWM limits for this rig: its operating point and its PWM range. The loop
    /// builds its control law with these, so a calibrated u_nom is the one the motors fly at.
    fn limits(&self) -> Limits {
        let (u_min, u_max) = self.pwm_range();
        Limits {
            u_nom: self.u_nom(),
            u_min,
            u_max,
        }
    }
}

/// The core's plant and sensors as a rig, advanced one period per command.
///
/// With its motors off (before the first arm, and from every halt to the next arm) the bar
/// returns to rest at 0 deg, as a real bar drops back onto its rest: the simulated plant has no
/// gravity torque, so a bar disarmed far out (after leaving the envelope) would otherwise stop
/// wherever its friction left it, its multi-turn encoder angle outside the envelope, and no arm
/// would be possible again without a restart.
#[derive(Debug)]
pub struct SimRig {
    inner: sim::SimulatedRig,
    params: RigParams,
    k: u64,
    ts: f64,
    /// The motors are off: the bar is being returned to rest.
    resting: bool,
}

impl SimRig {
    /// A simulated rig at rest at theta = 0, with the paper's sensor noise.
    pub fn new(
        params: RigParams,
        sensors: SensorParams,
        ts: f64,
        seed: u64,
    ) -> Result<Self, ConfigError> {
        Ok(SimRig {
            inner: sim::SimulatedRig::new(params, sensors, ts, seed)?,
            params,
            k: 0,
            ts,
            resting: true,
        })
    }
}

impl Rig for SimRig {
    fn name(&self) -> String {
        "sim".into()
    }

    fn read(&mut self) -> Result<RigReading, RigError> {
        let r = self.inner.read();
        Ok(RigReading {
            t: self.k as f64 * self.ts,
            y_a: r.y_a,
            y_g: r.y_g,
            theta: r.theta_enc,
        })
    }

    fn command(&mut self, u_r: f64, u_l: f64) -> Result<(), RigError> {
        if self.resting {
            self.inner.apply_resting(u_r, u_l);
        } else {
            self.inner.apply(u_r, u_l);
        }
        self.k += 1;
        Ok(())
    }

    fn halt(&mut self) -> Result<(), RigError> {
        self.resting = true;
        Ok(())
    }

    fn arm(&mut self) -> Result<(), RigError> {
        self.resting = false;
        Ok(())
    }

    fn safe_pwm(&self) -> f64 {
        self.params.pwm_min
    }

    fn pwm_range(&self) -> (f64, f64) {
        (self.params.pwm_min, self.params.pwm_max)
    }

    fn u_nom(&self) -> f64 {
        self.params.u_nom
    }
}

/// A plant FMU as the rig (`tworotor serve --rig fmu:PATH`): each period sets the motor inputs,
/// steps the FMU by Ts and reads its sensor outputs.
#[derive(Debug)]
pub struct FmuRig {
    inst: tworotor_fmi::Instance,
    path: std::path::PathBuf,
    vr_in: [u32; 2],
    vr_out: [u32; 3],
    t: f64,
    ts: f64,
    u_nom: f64,
    range: (f64, f64),
}

/// Names of the plant FMU's variables that the rig uses.
#[derive(Debug, Clone, PartialEq)]
pub struct FmuMapping {
    pub u_r: String,
    pub u_l: String,
    pub y_a: String,
    pub y_g: String,
    pub theta: String,
}

impl Default for FmuMapping {
    fn default() -> Self {
        FmuMapping {
            u_r: "u_R".into(),
            u_l: "u_L".into(),
            y_a: "y_a".into(),
            y_g: "y_g".into(),
            theta: "theta".into(),
        }
    }
}

impl FmuMapping {
    /// Parses `u_R=motorR,theta=angle,...` over the defaults.
    pub fn parse(s: &str) -> Result<Self, String> {
        let mut m = FmuMapping::default();
        for part in s.split(',').filter(|p| !p.trim().is_empty()) {
            let (k, v) = part
                .split_once('=')
                .ok_or_else(|| format!("mapping '{part}': expected NAME=FMU_VARIABLE"))?;
            let v = v.trim().to_string();
            match k.trim() {
                "u_R" => m.u_r = v,
                "u_L" => m.u_l = v,
                "y_a" => m.y_a = v,
                "y_g" => m.y_g = v,
                "theta" => m.theta = v,
                other => {
                    return Err(format!(
                        "mapping '{other}': must be one of u_R, u_L, y_a, y_g, theta"
                    ));
                }
            }
        }
        Ok(m)
    }
}

impl FmuRig {
    /// Loads and initializes a plant FMU for period `ts`.
    pub fn new(
        path: &std::path::Path,
        map: &FmuMapping,
        ts: f64,
        u_nom: f64,
        range: (f64, f64),
    ) -> Result<Self, tworotor_fmi::FmiError> {
        use tworotor_fmi::{Fmu, Instance, VarType};
        let fmu = Fmu::load(path)?;
        let mut inst = Instance::new(&fmu, "rig")?;
        let vr_in = [
            inst.var(&map.u_r, VarType::Real)?,
            inst.var(&map.u_l, VarType::Real)?,
        ];
        let vr_out = [
            inst.var(&map.y_a, VarType::Real)?,
            inst.var(&map.y_g, VarType::Real)?,
            inst.var(&map.theta, VarType::Real)?,
        ];
        inst.enter_initialization(0.0, None)?;
        inst.set_reals(&vr_in, &[u_nom, u_nom])?;
        inst.exit_initialization()?;
        Ok(FmuRig {
            inst,
            path: path.to_path_buf(),
            vr_in,
            vr_out,
            t: 0.0,
            ts,
            u_nom,
            range,
        })
    }
}

impl Rig for FmuRig {
    fn name(&self) -> String {
        format!("fmu:{}", self.path.display())
    }

    fn read(&mut self) -> Result<RigReading, RigError> {
        let mut v = [0.0; 3];
        self.inst
            .get_reals(&self.vr_out, &mut v)
            .map_err(|e| RigError::LinkDown(e.to_string()))?;
        if v.iter().any(|x| !x.is_finite()) {
            return Err(RigError::LinkDown(format!(
                "the plant FMU returned non-finite outputs {v:?}"
            )));
        }
        Ok(RigReading {
            t: self.t,
            y_a: v[0],
            y_g: v[1],
            theta: v[2],
        })
    }

    fn command(&mut self, u_r: f64, u_l: f64) -> Result<(), RigError> {
        let link = |e: tworotor_fmi::FmiError| RigError::LinkDown(e.to_string());
        self.inst
            .set_reals(&self.vr_in, &[u_r, u_l])
            .map_err(link)?;
        self.inst.do_step(self.t, self.ts).map_err(link)?;
        self.t += self.ts;
        Ok(())
    }

    fn safe_pwm(&self) -> f64 {
        self.range.0
    }

    fn pwm_range(&self) -> (f64, f64) {
        self.range
    }

    fn u_nom(&self) -> f64 {
        self.u_nom
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rig() -> SimRig {
        SimRig::new(SIM_RIG, SensorParams::default(), tworotor_core::TS_PAPER, 3).expect("rig")
    }

    #[test]
    fn a_halted_bar_returns_to_rest_along_the_critically_damped_curve() {
        let mut r = rig();
        r.arm().expect("arm");
        r.inner.plant.reset(240.0, 90.0);
        r.halt().expect("halt");
        let (th0, om0, w, ts) = (240.0, 90.0, sim::REST_RATE, r.ts);
        for k in 1..=200 {
            r.command(0.0, 0.0).expect("command");
            // The closed form at t = k Ts, not the per-period recursion the rig runs.
            let t = k as f64 * ts;
            let want = (th0 + (om0 + w * th0) * t) * (-w * t).exp();
            let got = r.inner.plant.raw_state()[0];
            assert!((got - want).abs() < 1e-9, "k {k}: {got} vs {want}");
        }
        // 200 periods (4.9 s of rig time): at rest, level.
        let [theta, omega, ..] = r.inner.plant.raw_state();
        assert!(theta.abs() < 0.01 && omega.abs() < 0.05, "{theta} {omega}");
        // Arming again hands the bar back to the plant: equal thrusts, no torque, it stays.
        r.arm().expect("arm");
        r.inner.plant.reset(20.0, 0.0);
        for _ in 0..50 {
            r.command(50.0, 50.0).expect("command");
        }
        let theta = r.inner.plant.raw_state()[0];
        assert!((theta - 20.0).abs() < 1e-6, "{theta}");
    }

    #[test]
    fn an_armed_bar_follows_the_plant_alone() {
        let mut a = rig();
        let mut plant =
            tworotor_core::plant::Plant::new(SIM_RIG, tworotor_core::TS_PAPER).expect("plant");
        a.arm().expect("arm");
        for k in 0..100 {
            let u = if k < 50 { 55.0 } else { 45.0 };
            a.command(u, 100.0 - u).expect("command");
            plant.step(u, 100.0 - u);
        }
        assert_eq!(a.inner.plant.raw_state(), plant.raw_state());
        assert!(plant.raw_state()[0].abs() > 1.0, "the bar moved");
    }
}
