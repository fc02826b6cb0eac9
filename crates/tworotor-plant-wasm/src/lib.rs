//! The rig beside an emulated RP2040: the core's plant and sensors (`tworotor_core::sim::SimulatedRig`,
//! the model every other rig flies) driven by the two ESC pulse widths that the emulator harness
//! (firmware/rp2040/sim) measures on the PWM pins, stepped every millisecond of emulated time. It
//! is built for wasm32 and called in the harness's process (`abi`), so a step costs a function
//! call, not a round trip to another process.

pub mod abi;

use tworotor_core::ConfigError;
use tworotor_core::plant::RigParams;
use tworotor_core::sensors::SensorParams;
use tworotor_core::sim::SimulatedRig;

/// The plant's settings.
#[derive(Debug, Clone, Copy)]
pub struct PlantConfig {
    /// The step (s): the harness's slice of emulated time.
    pub dt: f64,
    pub rig: RigParams,
    pub sensors: SensorParams,
    pub seed: u64,
    /// The ESCs' pulse range (µs): motors off (duty 0) and full throttle; the firmware's
    /// `EscConfig` (firmware/rp2040/src/main.rs) drives the same range.
    pub esc_us: (f64, f64),
}

impl Default for PlantConfig {
    fn default() -> Self {
        PlantConfig {
            dt: 1e-3,
            rig: RigParams::default(),
            sensors: SensorParams::default(),
            seed: 1,
            esc_us: (1000.0, 2000.0),
        }
    }
}

/// The physical state a step ends in, as the harness's simulated sensors take it. `repr(C)`:
/// the harness reads it out of the wasm memory as six f64.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantOut {
    /// Time since the start (s).
    pub t: f64,
    /// The true angle (deg), for the harness's log.
    pub theta: f64,
    /// The encoder's count (the core's quantized encoder angle in its counts per revolution).
    pub encoder: f64,
    /// Specific force along the bar and normal to it (g), from the core's accelerometer
    /// inclination with its noise: (sin y_a, cos y_a).
    pub f_bar: f64,
    pub f_normal: f64,
    /// The gyro rate about the pivot (deg/s), with the core's noise and bias.
    pub rate: f64,
}

/// The core's plant and sensors behind ESC pulse widths.
#[derive(Debug, Clone)]
pub struct EscPlant {
    rig: SimulatedRig,
    params: RigParams,
    esc_us: (f64, f64),
    counts_per_rev: u32,
    dt: f64,
    out: PlantOut,
}

impl EscPlant {
    pub fn new(cfg: &PlantConfig) -> Result<EscPlant, ConfigError> {
        let (lo, hi) = cfg.esc_us;
        if !(lo.is_finite() && hi.is_finite() && 0.0 < lo && lo < hi) {
            return Err(ConfigError::Invalid(format!(
                "esc_us = ({lo}, {hi}) µs: must be 0 < motors-off pulse < full-throttle pulse"
            )));
        }
        // The harness turns the count into quadrature edges: an unquantized encoder has none.
        if cfg.sensors.encoder_counts == 0 {
            return Err(ConfigError::Invalid(
                "sensors.encoder_counts = 0: the emulated board's encoder needs counts per revolution"
                    .into(),
            ));
        }
        Ok(EscPlant {
            rig: SimulatedRig::new(cfg.rig, cfg.sensors, cfg.dt, cfg.seed)?,
            params: cfg.rig,
            esc_us: cfg.esc_us,
            counts_per_rev: cfg.sensors.encoder_counts,
            dt: cfg.dt,
            out: PlantOut {
                f_normal: 1.0,
                ..Default::default()
            },
        })
    }

    /// The motor PWM (the plant's percent) an ESC makes of a pulse: linear over the ESC's range,
    /// clamped to it. A pin without pulses (below half the motors-off pulse, or not a number) is
    /// an ESC without a signal, which stops its motor: the same as the motors-off pulse.
    pub fn pwm_of_pulse(&self, us: f64) -> f64 {
        let (lo, hi) = self.esc_us;
        let f = if us >= lo / 2.0 {
            ((us - lo) / (hi - lo)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        self.params.pwm_min + f * (self.params.pwm_max - self.params.pwm_min)
    }

    /// Holds the two pulse widths over one `dt`, then samples the sensors at the new state.
    pub fn step(&mut self, right_us: f64, left_us: f64) -> &PlantOut {
        let (u_r, u_l) = (self.pwm_of_pulse(right_us), self.pwm_of_pulse(left_us));
        // Both ESCs at motors-off (or without a signal): the firmware has disarmed, and the bar
        // drops back onto its rest, as SimRig's does from a halt. Within 1 µs of the motors-off
        // pulse, as measured on the emulated pins (the firmware's is 999.999 µs).
        let off = self.pwm_of_pulse(self.esc_us.0 + 1.0);
        if u_r <= off && u_l <= off {
            self.rig.apply_resting(u_r, u_l);
        } else {
            self.rig.apply(u_r, u_l);
        }
        let theta = self.rig.plant.state().theta;
        let r = self.rig.read();
        let encoder = (r.theta_enc * f64::from(self.counts_per_rev) / 360.0).round();
        let a = r.y_a.to_radians();
        self.out = PlantOut {
            t: self.out.t + self.dt,
            theta,
            encoder,
            f_bar: a.sin(),
            f_normal: a.cos(),
            rate: r.y_g,
        };
        &self.out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pulses_map_onto_the_plants_pwm_range() {
        let p = EscPlant::new(&PlantConfig::default()).expect("plant");
        assert_eq!(p.pwm_of_pulse(1000.0), 0.0);
        assert_eq!(p.pwm_of_pulse(1500.0), 50.0);
        assert_eq!(p.pwm_of_pulse(2000.0), 100.0);
        assert!((p.pwm_of_pulse(1250.5) - 25.05).abs() < 1e-9);
        // Beyond the range: clamped; no pulses at all: the ESC stops its motor.
        assert_eq!(p.pwm_of_pulse(2400.0), 100.0);
        assert_eq!(p.pwm_of_pulse(900.0), 0.0);
        assert_eq!(p.pwm_of_pulse(0.0), 0.0);
        assert_eq!(p.pwm_of_pulse(f64::NAN), 0.0);
    }

    #[test]
    fn a_pulse_difference_turns_the_bar_as_eq_4_says() {
        // Without noise, 1 ms steps: eq. (4) from rest under a constant u = (u_R - u_L)/2, with
        // k = a/J, gives theta(t) = (2 l b u / (J k)) (t^2/2 - t/k + (1 - e^{-k t})/k^2), in
        // degrees (the model's units): the same plant the simulated rig and the FMU step.
        let cfg = PlantConfig {
            sensors: SensorParams {
                encoder_counts: 4096,
                ..SensorParams::ideal()
            },
            ..Default::default()
        };
        let mut p = EscPlant::new(&cfg).expect("plant");
        for _ in 0..499 {
            p.step(1510.0, 1490.0);
        }
        let out = *p.step(1510.0, 1490.0);
        let r = RigParams::default();
        let (u, t, k) = (1.0, out.t, r.a / r.j);
        let want = 2.0 * r.l * r.b * u / (r.j * k)
            * (t * t / 2.0 - t / k + (1.0 - (-k * t).exp()) / (k * k));
        assert!((out.t - 0.5).abs() < 1e-9);
        assert!(
            (out.theta - want).abs() < 1e-6 * want.abs(),
            "{} vs {want}",
            out.theta
        );
        // Ideal sensors: the accelerometer's specific force is that of the true angle, the
        // encoder its count.
        assert!((out.f_bar - out.theta.to_radians().sin()).abs() < 1e-12);
        assert!((out.f_normal - out.theta.to_radians().cos()).abs() < 1e-12);
        assert_eq!(out.encoder, (out.theta * 4096.0 / 360.0).round());
    }

    #[test]
    fn with_both_escs_off_the_bar_returns_to_rest_and_with_one_on_it_does_not() {
        // Disarmed at 50 deg and 30 deg/s (a bar that left the envelope): the closed form of the
        // critically damped return, theta(t) = (theta0 + (omega0 + w theta0) t) e^{-w t}.
        let mut p = EscPlant::new(&PlantConfig::default()).expect("plant");
        let (th0, om0, w) = (50.0, 30.0, tworotor_core::sim::REST_RATE);
        p.rig.plant.reset(th0, om0);
        for k in 1..=3000 {
            let out = *p.step(1000.0, 0.0);
            let t = f64::from(k) * 1e-3;
            let want = (th0 + (om0 + w * th0) * t) * (-w * t).exp();
            assert!(
                (out.theta - want).abs() < 1e-9,
                "k {k}: {} vs {want}",
                out.theta
            );
        }
        // 3 s later: level to within a degree, so the firmware may arm again.
        assert!(p.out.theta.abs() < 1.0, "{}", p.out.theta);
        // One ESC above motors-off: the plant alone, which (no gravity in eq. 4) moves the bar
        // away from 20 deg under the thrust difference instead of returning it.
        p.rig.plant.reset(20.0, 0.0);
        for _ in 0..500 {
            p.step(1000.0, 1200.0);
        }
        assert!(p.out.theta < 19.0, "{}", p.out.theta);
    }

    #[test]
    fn noise_is_the_cores_sensor_noise() {
        // At rest, with the default sensors: the inclination's and the rate's variances are the
        // paper's R_a = 3.42 deg^2 and R_g = 1.22 (deg/s)^2, per sample.
        let mut p = EscPlant::new(&PlantConfig::default()).expect("plant");
        let n = 20_000;
        let (mut sa, mut sg) = (0.0, 0.0);
        for _ in 0..n {
            let o = p.step(1000.0, 1000.0);
            let y_a = o.f_bar.atan2(o.f_normal).to_degrees();
            sa += y_a * y_a;
            sg += o.rate * o.rate;
        }
        let (va, vg) = (sa / f64::from(n), sg / f64::from(n));
        // Relative standard error of a variance estimate over 20 000 samples: 1 %.
        assert!((va / 3.42 - 1.0).abs() < 0.05, "R_a {va}");
        assert!((vg / 1.22 - 1.0).abs() < 0.05, "R_g {vg}");
    }

    #[test]
    fn a_bad_esc_range_or_an_unquantized_encoder_is_refused_by_name() {
        let cfg = PlantConfig {
            esc_us: (2000.0, 1000.0),
            ..Default::default()
        };
        let e = EscPlant::new(&cfg).expect_err("reversed range");
        assert!(e.to_string().contains("esc_us"), "{e}");
        let cfg = PlantConfig {
            sensors: SensorParams::ideal(),
            ..Default::default()
        };
        let e = EscPlant::new(&cfg).expect_err("no encoder counts");
        assert!(e.to_string().contains("encoder_counts"), "{e}");
    }
}
