//! The rig: two first-order rotor thrust lags, the torque they make about the pivot and the bar's
//! inertia, i.e. eq. (4) of the paper, G(s) = 2 l b / (J s^3 + a s^2), from u = (u_R - u_L)/2 to
//! theta, written per motor so that per-motor PWM effects have somewhere to act.
//!
//! Reading of eq. (4) (see ARCHITECTURE.md): theta is in degrees, as the paper's gains are, and
//! each rotor's thrust obeys T' = -(a/J) T + b u_pwm, so the motor pole is at s = -a/J
//! (= -14.29 rad/s, a 70 ms time constant with Table 2) and the torque gives
//! theta'' = (l/J)(T_R - T_L). Multiplying out gives exactly eq. (4).
//!
//! State: [theta (deg), omega (deg/s), T_R, T_L] (thrust in the model's units). The linear part is
//! discretized exactly (zero-order hold through the matrix exponential). When a state
//! nonlinearity (Coulomb friction, the pendulum or the imbalance term) is switched on, the step is
//! integrated by RK4 on 1 ms sub-steps instead.
//!
//! Input effects act on each motor's PWM before its thrust lag, in this order: an input delay of
//! whole steps (the command of step k drives the motor over step k + delay), saturation, the ESC
//! dead band, then the thrust curve (a quadratic and a cubic term in the PWM's deviation from
//! u_nom). Because they act on the input of a linear lag, the exact discretization still holds
//! with them on. All of them are off by default, which leaves every computation as it was.

use super::{ConfigError, check, linalg, non_negative, positive, sample_period};
use nalgebra::DMatrix;

const DEG: f64 = 180.0 / std::f64::consts::PI;

/// Width (deg/s) of the tanh that regularizes Coulomb friction near zero speed, so that the
/// integrator does not chatter. Documented in ARCHITECTURE.md.
pub const COULOMB_EPS: f64 = 0.5;

/// The terms of the bar's angular acceleration that friction, the pendulum and the imbalance add,
/// prepared once per parameter set for the many evaluations of an integration: the one place
/// where they act,
///
///   theta'' = torque - viscous omega - coulomb tanh(omega / COULOMB_EPS)
///             - pendulum DEG sin(theta / DEG) - imbalance cos(theta / DEG),
///
/// the last two as one sine, R sin(theta / DEG + phi) with R = hypot(pendulum DEG, imbalance)
/// and phi = atan2(imbalance, pendulum DEG), which is the same sum (to rounding) at the cost
/// of one trigonometric call.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BarTerms {
    viscous: f64,
    coulomb: f64,
    gravity: f64,
    phase: f64,
}

impl BarTerms {
    /// The terms of `p`.
    pub fn of(p: &RigParams) -> BarTerms {
        let (s, c) = (p.pendulum * DEG, p.imbalance);
        BarTerms {
            viscous: p.viscous,
            coulomb: p.coulomb,
            gravity: s.hypot(c),
            phase: c.atan2(s),
        }
    }

    /// theta'' (deg/s^2) at angle `theta` (deg) and rate `omega` (deg/s) under the rotors'
    /// torque `torque` = (l/J)(T_R - T_L) (deg/s^2).
    #[inline]
    pub fn accel(&self, theta: f64, omega: f64, torque: f64) -> f64 {
        let mut a = torque - self.viscous * omega;
        if self.coulomb != 0.0 {
            a -= self.coulomb * tanh(omega / COULOMB_EPS);
        }
        if self.gravity != 0.0 {
            a -= self.gravity * (theta / DEG + self.phase).sin();
        }
        a
    }
}

/// tanh from one exp: (e^2x - 1) / (e^2x + 1), exactly +-1 beyond |x| = 20 (where tanh rounds
/// to +-1 in f64). Within 2e-16 of tanh everywhere (tested), at a third of libm's cost (expm1).
#[inline]
fn tanh(x: f64) -> f64 {
    if x.abs() > 20.0 {
        return x.signum();
    }
    let e = (2.0 * x).exp();
    (e - 1.0) / (e + 1.0)
}

/// Physical rig parameters: Table 2 of the paper, the PWM operating point and the optional
/// nonlinear effects (all off by default).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct RigParams {
    /// Motor model coefficient a (Table 2).
    pub a: f64,
    /// Motor model coefficient b (Table 2).
    pub b: f64,
    /// Rotor-to-pivot distance l (m).
    pub l: f64,
    /// Bar moment of inertia J (kg m^2).
    pub j: f64,
    /// Nominal PWM of both motors (percent of full scale); u_R = u_nom + u, u_L = u_nom - u.
    pub u_nom: f64,
    /// Lowest PWM a motor accepts (percent).
    pub pwm_min: f64,
    /// Highest PWM a motor accepts (percent).
    pub pwm_max: f64,
    /// Clamp each motor's PWM to [pwm_min, pwm_max] (off by default: the linear plant).
    pub saturation: bool,
    /// ESC dead band (PWM percent): a change of a motor's PWM from u_nom smaller than this gives
    /// no change of thrust, larger changes are reduced by it.
    pub dead_band: f64,
    /// Viscous friction: theta'' gets -viscous * omega (1/s).
    pub viscous: f64,
    /// Coulomb friction: theta'' gets -coulomb * sign(omega) (deg/s^2).
    pub coulomb: f64,
    /// Pendulum term: theta'' gets -pendulum * sin(theta), in rad/s^2 (= m g d / J; positive
    /// means the centre of mass is below the pivot).
    pub pendulum: f64,
    /// Imbalance: theta'' gets -imbalance * cos(theta) (deg/s^2): the torque of a centre of mass
    /// off the pivot along the bar (positive: towards the left rotor, so it pulls theta down).
    pub imbalance: f64,
    /// Thrust curve, quadratic term (1/%): a motor's effective PWM is
    /// u_nom + d + thrust_quadratic d^2 + thrust_cubic d^3, d its deviation from u_nom after
    /// saturation and dead band. (Under symmetric commands, u_R - u_nom = u_nom - u_L, the
    /// quadratic term cancels exactly in T_R - T_L.)
    pub thrust_quadratic: f64,
    /// Thrust curve, cubic term (1/%^2).
    pub thrust_cubic: f64,
    /// Input delay in whole plant steps: the PWM given at step k drives the motors over step
    /// k + delay (the motors hold u_nom before the first command arrives).
    pub delay: u32,
}

impl Default for RigParams {
    fn default() -> Self {
        RigParams::PAPER
    }
}

/// Longest input delay a plant accepts (steps).
pub const MAX_DELAY: u32 = 1000;

impl RigParams {
    /// Table 2 of the paper (`tworotor_paper::TABLE2`), u_nom = 50 in a PWM range of [0, 100],
    /// and no nonlinear effects: the defaults.
    pub const PAPER: RigParams = RigParams {
        a: tworotor_paper::TABLE2.a,
        b: tworotor_paper::TABLE2.b,
        l: tworotor_paper::TABLE2.l,
        j: tworotor_paper::TABLE2.j,
        u_nom: 50.0,
        pwm_min: 0.0,
        pwm_max: 100.0,
        saturation: false,
        dead_band: 0.0,
        viscous: 0.0,
        coulomb: 0.0,
        pendulum: 0.0,
        imbalance: 0.0,
        thrust_quadratic: 0.0,
        thrust_cubic: 0.0,
        delay: 0,
    };

    /// The same rig with the nonlinear effects that the paper blames for its overshoot switched
    /// on at plausible sizes: PWM saturation, a 1 % ESC dead band, viscous and Coulomb friction
    /// and a slightly bottom-heavy bar.
    pub fn with_nonlinear_effects(mut self) -> Self {
        self.saturation = true;
        self.dead_band = 1.0;
        self.viscous = 0.2;
        self.coulomb = 5.0;
        self.pendulum = 1.0;
        self
    }

    /// Rejects non-finite or out-of-range values, naming the parameter.
    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("a", self.a)?;
        positive("b", self.b)?;
        positive("l", self.l)?;
        positive("J", self.j)?;
        let (lo, hi) = (self.pwm_min, self.pwm_max);
        check("pwm_min", lo, |_| true, "")?;
        check(
            "pwm_max",
            hi,
            |v| v > lo,
            &format!("must be > pwm_min = {lo}"),
        )?;
        check(
            "u_nom",
            self.u_nom,
            |v| v > lo && v < hi,
            &format!("must be inside (pwm_min, pwm_max) = ({lo}, {hi})"),
        )?;
        non_negative("dead_band", self.dead_band)?;
        non_negative("viscous", self.viscous)?;
        non_negative("coulomb", self.coulomb)?;
        check("pendulum", self.pendulum, |_| true, "")?;
        check("imbalance", self.imbalance, |_| true, "")?;
        check("thrust_quadratic", self.thrust_quadratic, |_| true, "")?;
        check("thrust_cubic", self.thrust_cubic, |_| true, "")?;
        check(
            "delay",
            f64::from(self.delay),
            |v| v <= f64::from(MAX_DELAY),
            &format!("must be at most {MAX_DELAY} steps"),
        )?;
        Ok(())
    }

    /// The motor pole a/J (rad/s).
    pub fn motor_pole(&self) -> f64 {
        self.a / self.j
    }

    /// The gain 2 l b / J of the monic plant denominator s^2 (s + a/J).
    pub fn loop_gain(&self) -> f64 {
        2.0 * self.l * self.b / self.j
    }

    /// Numerator and denominator of eq. (4), ascending powers: 2lb / (J s^3 + a s^2), with the
    /// viscous term and the linearized pendulum term if set (the other effects are not linear).
    pub fn transfer_function(&self) -> (Vec<f64>, Vec<f64>) {
        // (J s + a)(s^2 + c s + k) with c = viscous and k = pendulum (sin(theta) ~ theta):
        // J s^3 + (a + J c) s^2 + (a c + J k) s + a k. With k = 0 this is eq. (4) with viscous.
        let c = self.viscous;
        let k = self.pendulum;
        if k == 0.0 {
            return (
                vec![2.0 * self.l * self.b],
                vec![0.0, self.a * c, self.a + self.j * c, self.j],
            );
        }
        (
            vec![2.0 * self.l * self.b],
            vec![
                self.a * k,
                self.a * c + self.j * k,
                self.a + self.j * c,
                self.j,
            ],
        )
    }

    /// Thrust of one motor in steady state at constant PWM `pwm`.
    pub fn steady_thrust(&self, pwm: f64) -> f64 {
        self.b * self.j / self.a * pwm
    }

    /// The PWM a motor's thrust lag sees: after saturation, the dead band and the thrust curve.
    pub fn effective_pwm(&self, pwm: f64) -> f64 {
        let mut p = pwm;
        if self.saturation {
            p = p.clamp(self.pwm_min, self.pwm_max);
        }
        if self.dead_band > 0.0 {
            let d = p - self.u_nom;
            p = self.u_nom + d.signum() * (d.abs() - self.dead_band).max(0.0);
        }
        if self.thrust_quadratic != 0.0 || self.thrust_cubic != 0.0 {
            let d = p - self.u_nom;
            p = self.u_nom + d + d * d * (self.thrust_quadratic + self.thrust_cubic * d);
        }
        p
    }

    /// The bar's angular acceleration (deg/s^2) at angle `theta` (deg) and rate `omega` (deg/s)
    /// under the rotors' torque `torque` = (l/J)(T_R - T_L) (deg/s^2), through [`BarTerms`].
    #[inline]
    pub fn bar_accel(&self, theta: f64, omega: f64, torque: f64) -> f64 {
        BarTerms::of(self).accel(theta, omega, torque)
    }

    /// True when friction, the pendulum or the imbalance term makes the plant nonlinear in its
    /// state (then it is integrated by RK4 instead of the exact discretization).
    pub fn has_state_nonlinearity(&self) -> bool {
        self.coulomb != 0.0 || self.pendulum != 0.0 || self.imbalance != 0.0
    }
}

/// The plant's state and its angular acceleration at this instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantState {
    /// Angle (deg).
    pub theta: f64,
    /// Rate (deg/s).
    pub omega: f64,
    /// Angular acceleration (deg/s^2).
    pub alpha: f64,
    /// Right rotor thrust (model units).
    pub thrust_r: f64,
    /// Left rotor thrust (model units).
    pub thrust_l: f64,
}

/// The rig model, stepped at a fixed period with the PWM inputs held (zero-order hold).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Plant {
    p: RigParams,
    ts: f64,
    phi: [[f64; 4]; 4],
    gam: [[f64; 2]; 4],
    substeps: usize,
    x: [f64; 4],
    last_pwm: [f64; 2],
    /// Commands on their way to the motors when `delay` > 0, oldest first (`delay` of them).
    #[serde(default)]
    pending: std::collections::VecDeque<[f64; 2]>,
    /// Count of steps whose inputs were not finite (the previous input was held instead).
    pub rejected_inputs: u64,
}

impl Plant {
    /// Builds the plant for sample period `ts`, at rest at theta = 0 with both motors at u_nom.
    pub fn new(p: RigParams, ts: f64) -> Result<Self, ConfigError> {
        p.validate()?;
        sample_period(ts)?;
        let k = p.l / p.j;
        let m = p.motor_pole();
        #[rustfmt::skip]
        let a = DMatrix::from_row_slice(4, 4, &[
            0.0, 1.0, 0.0, 0.0,
            0.0, -p.viscous, k, -k,
            0.0, 0.0, -m, 0.0,
            0.0, 0.0, 0.0, -m,
        ]);
        #[rustfmt::skip]
        let b = DMatrix::from_row_slice(4, 2, &[
            0.0, 0.0,
            0.0, 0.0,
            p.b, 0.0,
            0.0, p.b,
        ]);
        let (phi_m, gam_m) = linalg::zoh(&a, &b, ts);
        let mut phi = [[0.0; 4]; 4];
        let mut gam = [[0.0; 2]; 4];
        for i in 0..4 {
            for j in 0..4 {
                phi[i][j] = phi_m[(i, j)];
            }
            for j in 0..2 {
                gam[i][j] = gam_m[(i, j)];
            }
        }
        let substeps = (ts / 1e-3).ceil().max(1.0) as usize;
        let mut plant = Plant {
            p,
            ts,
            phi,
            gam,
            substeps,
            x: [0.0; 4],
            last_pwm: [p.u_nom; 2],
            pending: std::collections::VecDeque::new(),
            rejected_inputs: 0,
        };
        plant.reset(0.0, 0.0);
        Ok(plant)
    }

    /// The parameters the plant was built with.
    pub fn params(&self) -> &RigParams {
        &self.p
    }

    /// The sample period.
    pub fn ts(&self) -> f64 {
        self.ts
    }

    /// Puts the bar at `theta` (deg) and `omega` (deg/s) with both rotors in steady state at u_nom.
    pub fn reset(&mut self, theta: f64, omega: f64) {
        let t0 = self.p.steady_thrust(self.p.effective_pwm(self.p.u_nom));
        self.x = [theta, omega, t0, t0];
        self.last_pwm = [self.p.u_nom; 2];
        self.pending.clear();
        self.pending.extend(std::iter::repeat_n(
            [self.p.u_nom; 2],
            self.p.delay as usize,
        ));
    }

    /// The raw state vector [theta, omega, T_R, T_L].
    pub fn raw_state(&self) -> [f64; 4] {
        self.x
    }

    /// Restores a raw state vector, e.g. from an FMU snapshot.
    pub fn set_raw_state(&mut self, x: [f64; 4], last_pwm: [f64; 2]) {
        self.x = x;
        self.last_pwm = last_pwm;
    }

    /// The last PWM pair commanded (after replacing non-finite inputs).
    pub fn last_pwm(&self) -> [f64; 2] {
        self.last_pwm
    }

    /// The commands still on their way to the motors (oldest first), for snapshots.
    pub fn pending(&self) -> Vec<[f64; 2]> {
        self.pending.iter().copied().collect()
    }

    /// Restores the commands on their way (from [`Plant::pending`]); refused unless there are
    /// exactly `delay` of them, all finite.
    pub fn set_pending(&mut self, q: &[[f64; 2]]) -> Result<(), ConfigError> {
        if q.len() != self.p.delay as usize || q.iter().flatten().any(|v| !v.is_finite()) {
            return Err(ConfigError::Invalid(format!(
                "the delayed commands must be {} finite PWM pairs (delay = {}), got {}",
                self.p.delay,
                self.p.delay,
                q.len()
            )));
        }
        self.pending = q.iter().copied().collect();
        Ok(())
    }

    fn accel(&self, x: &[f64; 4]) -> f64 {
        self.accel_with(&BarTerms::of(&self.p), x)
    }

    fn accel_with(&self, bar: &BarTerms, x: &[f64; 4]) -> f64 {
        let p = &self.p;
        bar.accel(x[0], x[1], p.l / p.j * (x[2] - x[3]))
    }

    /// The current state and angular acceleration.
    pub fn state(&self) -> PlantState {
        PlantState {
            theta: self.x[0],
            omega: self.x[1],
            alpha: self.accel(&self.x),
            thrust_r: self.x[2],
            thrust_l: self.x[3],
        }
    }

    /// Advances one sample period with the PWM inputs `u_r`, `u_l` held. A non-finite input is
    /// replaced by the previous one and counted in `rejected_inputs`.
    pub fn step(&mut self, u_r: f64, u_l: f64) {
        let mut pwm = [u_r, u_l];
        for (i, v) in pwm.iter_mut().enumerate() {
            if !v.is_finite() {
                *v = self.last_pwm[i];
                self.rejected_inputs += 1;
            }
        }
        self.last_pwm = pwm;
        if self.p.delay > 0 {
            self.pending.push_back(pwm);
            pwm = self.pending.pop_front().unwrap_or(pwm);
        }
        let e = [self.p.effective_pwm(pwm[0]), self.p.effective_pwm(pwm[1])];
        if self.p.has_state_nonlinearity() {
            self.rk4(e);
        } else {
            let x = self.x;
            let mut y = [0.0; 4];
            for (i, yi) in y.iter_mut().enumerate() {
                let r = &self.phi[i];
                *yi = r[0] * x[0]
                    + r[1] * x[1]
                    + r[2] * x[2]
                    + r[3] * x[3]
                    + self.gam[i][0] * e[0]
                    + self.gam[i][1] * e[1];
            }
            self.x = y;
        }
    }

    fn deriv(&self, bar: &BarTerms, x: &[f64; 4], e: [f64; 2]) -> [f64; 4] {
        let m = self.p.motor_pole();
        [
            x[1],
            self.accel_with(bar, x),
            -m * x[2] + self.p.b * e[0],
            -m * x[3] + self.p.b * e[1],
        ]
    }

    fn rk4(&mut self, e: [f64; 2]) {
        // The friction and gravity terms prepared once per step, not at every stage.
        let bar = BarTerms::of(&self.p);
        let h = self.ts / self.substeps as f64;
        let add = |x: &[f64; 4], k: &[f64; 4], s: f64| {
            [
                x[0] + s * k[0],
                x[1] + s * k[1],
                x[2] + s * k[2],
                x[3] + s * k[3],
            ]
        };
        let mut x = self.x;
        for _ in 0..self.substeps {
            let k1 = self.deriv(&bar, &x, e);
            let k2 = self.deriv(&bar, &add(&x, &k1, h / 2.0), e);
            let k3 = self.deriv(&bar, &add(&x, &k2, h / 2.0), e);
            let k4 = self.deriv(&bar, &add(&x, &k3, h), e);
            for i in 0..4 {
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
        self.x = x;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_one_exp_tanh_is_libms_to_rounding() {
        let mut worst: f64 = 0.0;
        for k in -300_000..=300_000 {
            let x = f64::from(k) * 1e-4;
            worst = worst.max((tanh(x) - x.tanh()).abs());
        }
        for x in [1e-300, 1e-12, -3e-9, 19.99, 20.0, 20.01, -40.0, 1e300] {
            worst = worst.max((tanh(x) - x.tanh()).abs());
        }
        assert!(worst <= 2.5e-16, "worst {worst:e}");
        assert!(tanh(f64::NAN).is_nan());
        assert_eq!(tanh(f64::INFINITY), 1.0);
        assert_eq!(tanh(f64::NEG_INFINITY), -1.0);
    }

    #[test]
    fn bar_terms_are_the_sum_of_friction_pendulum_and_imbalance() {
        let p = RigParams {
            viscous: 0.4,
            coulomb: 8.0,
            pendulum: 1.5,
            imbalance: -3.0,
            ..RigParams::default()
        };
        let bar = BarTerms::of(&p);
        for (theta, omega, q) in [
            (0.0, 0.0, 0.0),
            (12.0, -3.0, 40.0),
            (-170.0, 0.2, -5.0),
            (359.0, 90.0, 1.0),
        ] {
            let r = theta / DEG;
            let want = q
                - 0.4 * omega
                - 8.0 * (omega / COULOMB_EPS).tanh()
                - 1.5 * DEG * r.sin()
                - -3.0 * r.cos();
            let got = bar.accel(theta, omega, q);
            assert!(
                (got - want).abs() < 1e-12 * want.abs().max(1.0),
                "{theta} {omega}: {got} vs {want}"
            );
        }
        // Every effect off: the torque alone, exactly.
        assert_eq!(
            BarTerms::of(&RigParams::default()).accel(25.0, 7.0, 3.5),
            3.5
        );
    }

    #[test]
    fn defaults_validate_and_bad_values_are_named() {
        RigParams::default().validate().expect("defaults");
        let p = RigParams {
            j: 0.0,
            ..Default::default()
        };
        assert!(p.validate().unwrap_err().to_string().starts_with("J = 0"));
        let p = RigParams {
            u_nom: 150.0,
            ..Default::default()
        };
        assert!(p.validate().unwrap_err().to_string().contains("u_nom"));
        assert!(Plant::new(RigParams::default(), 0.0).is_err());
    }

    #[test]
    fn saturation_and_dead_band_act_per_motor() {
        let p = RigParams {
            saturation: true,
            dead_band: 2.0,
            ..Default::default()
        };
        assert_eq!(p.effective_pwm(120.0), 98.0);
        assert_eq!(p.effective_pwm(51.5), 50.0);
        assert_eq!(p.effective_pwm(47.0), 49.0);
    }

    #[test]
    fn non_finite_input_holds_previous() {
        let mut pl = Plant::new(RigParams::default(), 0.01).expect("plant");
        pl.step(60.0, 40.0);
        pl.step(f64::NAN, f64::INFINITY);
        assert_eq!(pl.last_pwm(), [60.0, 40.0]);
        assert_eq!(pl.rejected_inputs, 2);
        assert!(pl.state().theta.is_finite());
    }
}
