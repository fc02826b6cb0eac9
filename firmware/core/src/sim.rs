//! A rig simulated on the MCU, for boards without one (the QEMU board): eq. (4) of the paper per
//! motor, as the host's `core::plant` models it (thrust lags T' = -(a/J) T + b u, bar
//! theta'' = (l/J)(T_R - T_L), theta in degrees), integrated by RK4 on 1 ms sub-steps of the
//! period, and the sensors as the host's default `core::sensors` and `rig::calib` model them:
//! accelerometer inclination and gyro with Gaussian noise, a 4096-count encoder, made into raw
//! counts with the nominal calibration. The noise comes from a seeded xorshift generator, so a
//! seed gives one run; it is not the host's generator, so a run matches the host's simulated rig
//! statistically, not sample by sample.

use crate::hw::RawSample;
use tworotor_paper::TABLE2;
use tworotor_wire::pwm_of_duty;

/// The simulated rig's constants (the defaults are the host's `RigParams`, `SensorParams` and
/// `Calibration` defaults: the paper's Table 2 and variances from `tworotor-paper`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimParams {
    pub a: f64,
    pub b: f64,
    pub l: f64,
    pub j: f64,
    /// The PWM range the duty maps onto.
    pub pwm_min: f64,
    pub pwm_max: f64,
    /// The PWM both thrusts start in equilibrium with.
    pub u_nom: f64,
    /// Period per `step` (s).
    pub ts: f64,
    /// Accelerometer inclination and gyro noise variances (deg², (deg/s)²); 0 for none.
    pub r_a: f64,
    pub r_g: f64,
    pub counts_per_rev: u32,
    /// Raw counts per g (both accelerometer axes) and deg/s per gyro count.
    pub accel_per_g: f64,
    pub gyro_per_count: f64,
    pub seed: u64,
}

impl Default for SimParams {
    fn default() -> Self {
        SimParams {
            a: TABLE2.a,
            b: TABLE2.b,
            l: TABLE2.l,
            j: TABLE2.j,
            pwm_min: 0.0,
            pwm_max: 100.0,
            u_nom: 50.0,
            ts: tworotor_paper::TS,
            r_a: tworotor_paper::R_A,
            r_g: tworotor_paper::R_G,
            counts_per_rev: 4096,
            accel_per_g: 1000.0,
            gyro_per_count: 0.05,
            seed: 1,
        }
    }
}

/// The plant state: theta (deg), omega (deg/s), right and left thrust.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SimState {
    pub theta: f64,
    pub omega: f64,
    pub thrust: [f64; 2],
}

/// The simulated rig.
#[derive(Debug, Clone)]
pub struct OnChipRig {
    p: SimParams,
    x: SimState,
    rng: u64,
}

const SUBSTEP: f64 = 0.001;

impl OnChipRig {
    /// At rest, level, both thrusts in equilibrium at u_nom.
    pub fn new(p: SimParams) -> OnChipRig {
        let t0 = p.b * p.j / p.a * p.u_nom;
        OnChipRig {
            p,
            x: SimState {
                theta: 0.0,
                omega: 0.0,
                thrust: [t0, t0],
            },
            rng: p.seed.max(1),
        }
    }

    pub fn state(&self) -> SimState {
        self.x
    }

    /// Holds the duties over one period.
    pub fn step(&mut self, duty_r: u16, duty_l: u16) {
        let p = self.p;
        let u = [
            pwm_of_duty(duty_r, p.pwm_min, p.pwm_max),
            pwm_of_duty(duty_l, p.pwm_min, p.pwm_max),
        ];
        let n = libm::ceil(p.ts / SUBSTEP).max(1.0) as u32;
        let h = p.ts / f64::from(n);
        let f = |x: [f64; 4]| -> [f64; 4] {
            let m = p.a / p.j;
            [
                x[1],
                p.l / p.j * (x[2] - x[3]),
                -m * x[2] + p.b * u[0],
                -m * x[3] + p.b * u[1],
            ]
        };
        let add = |x: [f64; 4], k: [f64; 4], s: f64| {
            [
                x[0] + s * k[0],
                x[1] + s * k[1],
                x[2] + s * k[2],
                x[3] + s * k[3],
            ]
        };
        let mut x = [
            self.x.theta,
            self.x.omega,
            self.x.thrust[0],
            self.x.thrust[1],
        ];
        for _ in 0..n {
            let k1 = f(x);
            let k2 = f(add(x, k1, h / 2.0));
            let k3 = f(add(x, k2, h / 2.0));
            let k4 = f(add(x, k3, h));
            for i in 0..4 {
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
        self.x = SimState {
            theta: x[0],
            omega: x[1],
            thrust: [x[2], x[3]],
        };
    }

    /// Reads the sensors at the current state, in raw counts.
    pub fn sample(&mut self) -> RawSample {
        let p = self.p;
        let y_a = self.x.theta + libm::sqrt(p.r_a) * self.gauss();
        let y_g = self.x.omega + libm::sqrt(p.r_g) * self.gauss();
        let r = y_a.to_radians();
        let sat = |v: f64| libm::round(v).clamp(-32767.0, 32767.0) as i16;
        let encoder = libm::round(self.x.theta * f64::from(p.counts_per_rev) / 360.0);
        RawSample {
            accel_x: sat(p.accel_per_g * libm::sin(r)),
            accel_z: sat(p.accel_per_g * libm::cos(r)),
            gyro: sat(y_g / p.gyro_per_count),
            encoder: encoder.clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32,
        }
    }

    /// xorshift64*, uniform in (0, 1).
    fn uniform(&mut self) -> f64 {
        let mut x = self.rng;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.rng = x;
        let v = x.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11;
        (v as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// A standard normal draw (Box–Muller).
    fn gauss(&mut self) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        libm::sqrt(-2.0 * libm::log(u1)) * libm::cos(2.0 * core::f64::consts::PI * u2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_held_differential_follows_the_analytic_step_of_eq4() {
        // Δu = ±5 PWM about u_nom: ΔT' = -m ΔT + b Δu, theta'' = (l/J) (T_R - T_L), so
        // theta(t) = (l/J)(2 b Δu / m) [t²/2 - t/m + (1 - e^{-mt})/m²].
        let p = SimParams {
            r_a: 0.0,
            r_g: 0.0,
            ..SimParams::default()
        };
        let mut s = OnChipRig::new(p);
        let du = 5.0;
        let d = |u: f64| tworotor_wire::duty(u, p.pwm_min, p.pwm_max);
        let (dr, dl) = (d(p.u_nom + du), d(p.u_nom - du));
        // The duty quantization, exactly as the firmware sees it.
        let du_q = (pwm_of_duty(dr, 0.0, 100.0) - pwm_of_duty(dl, 0.0, 100.0)) / 2.0;
        for _ in 0..20 {
            s.step(dr, dl);
        }
        let t = 20.0 * p.ts;
        let m = p.a / p.j;
        let theta = p.l / p.j
            * (2.0 * p.b * du_q / m)
            * (t * t / 2.0 - t / m + (1.0 - libm::exp(-m * t)) / (m * m));
        let got = s.state().theta;
        assert!((got - theta).abs() < 1e-6 * theta.abs(), "{got} vs {theta}");
        // The encoder reads it, quantized to 4096 counts per revolution.
        let raw = s.sample();
        assert_eq!(raw.encoder, libm::round(theta * 4096.0 / 360.0) as i32);
        assert_eq!(raw.gyro, libm::round(s.state().omega / 0.05) as i16);
    }

    #[test]
    fn noise_has_the_configured_variance() {
        let p = SimParams::default();
        let mut s = OnChipRig::new(p);
        let n = 20_000;
        let (mut sum, mut sq) = (0.0, 0.0);
        for _ in 0..n {
            let g = f64::from(s.sample().gyro) * p.gyro_per_count;
            sum += g;
            sq += g * g;
        }
        let mean = sum / f64::from(n);
        let var = sq / f64::from(n) - mean * mean;
        // R_g = 1.22 plus the count quantization (0.05²/12); 20 000 draws: 2 % is > 4 sigma.
        assert!(mean.abs() < 0.05, "mean {mean}");
        assert!((var - 1.22).abs() < 0.03 * 1.22, "variance {var}");
    }
}
