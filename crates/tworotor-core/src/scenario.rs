//! Reference scenarios and the hand-shake motion.
//!
//! - `step:X`: theta_ref = 0 until t = 1 s, then X deg.
//! - `paper-steps`: [`PAPER_STEPS`], 0, -15, 0, 15, 0 deg, 10 s each (Fig. 13).
//! - `handshake`: rotors off, the bar moved by hand (section 3.4): a seeded sum of sinusoids with
//!   frequencies log-uniform in 0.1..1.5 Hz and amplitudes falling as 1/f (a hand moves slowly
//!   far and quickly near), scaled to the requested RMS angle and faded in over the first second,
//!   so that angle, rate and acceleration are smooth and known exactly.

use super::rng::Rng;
use super::{ConfigError, check};

/// A reference or motion scenario.
#[derive(Debug, Clone, PartialEq)]
pub enum Scenario {
    /// 0 until `t_step`, then `amplitude` deg.
    Step {
        /// Step size (deg).
        amplitude: f64,
        /// Step time (s).
        t_step: f64,
    },
    /// Piecewise-constant reference: (start time, value) pairs in time order.
    Steps(Vec<(f64, f64)>),
    /// Rotors off, the bar moved by hand.
    Handshake(HandMotion),
}

/// The paper's step sequence (Fig. 13) as (theta_ref in deg, hold in s): what `paper-steps`
/// runs, the server's `RunSequence` with `paper` runs and `GetPaperSteps` serves.
pub const PAPER_STEPS: [(f64, f64); 5] = tworotor_paper::STEPS;

impl Scenario {
    /// The paper's step sequence, [`PAPER_STEPS`].
    pub fn paper_steps() -> Self {
        let mut t = 0.0;
        Scenario::Steps(
            PAPER_STEPS
                .iter()
                .map(|&(v, hold)| {
                    let s = (t, v);
                    t += hold;
                    s
                })
                .collect(),
        )
    }

    /// Parses `step:X`, `paper-steps` or `handshake` (seeded with `seed`).
    pub fn parse(s: &str, seed: u64) -> Result<Self, ConfigError> {
        if let Some(x) = s.strip_prefix("step:") {
            let a: f64 = x.trim().parse().map_err(|_| {
                ConfigError::Invalid(format!("scenario '{s}': '{x}' is not a number of degrees"))
            })?;
            check("step amplitude", a, |v| v.abs() <= 90.0, "|X| <= 90 deg")?;
            return Ok(Scenario::Step {
                amplitude: a,
                t_step: 1.0,
            });
        }
        match s {
            "paper-steps" => Ok(Scenario::paper_steps()),
            "handshake" => Ok(Scenario::Handshake(HandMotion::new(seed, 20.0))),
            _ => Err(ConfigError::Invalid(format!(
                "unknown scenario '{s}': expected step:X, paper-steps or handshake"
            ))),
        }
    }

    /// The natural length of the scenario (s).
    pub fn default_duration(&self) -> f64 {
        match self {
            Scenario::Step { t_step, .. } => t_step + 9.0,
            Scenario::Steps(v) => v.last().map_or(10.0, |l| l.0 + 10.0),
            Scenario::Handshake(_) => 30.0,
        }
    }

    /// theta_ref at time `t`.
    pub fn reference(&self, t: f64) -> f64 {
        match self {
            Scenario::Step { amplitude, t_step } => {
                if t >= *t_step - 1e-12 {
                    *amplitude
                } else {
                    0.0
                }
            }
            Scenario::Steps(v) => v
                .iter()
                .take_while(|(ts, _)| t >= *ts - 1e-12)
                .last()
                .map_or(0.0, |s| s.1),
            Scenario::Handshake(_) => 0.0,
        }
    }

    /// The steps as (time, from, to), for step metrics.
    pub fn steps(&self) -> Vec<(f64, f64, f64)> {
        match self {
            Scenario::Step { amplitude, t_step } => vec![(*t_step, 0.0, *amplitude)],
            Scenario::Steps(v) => v
                .windows(2)
                .filter(|w| w[0].1 != w[1].1)
                .map(|w| (w[1].0, w[0].1, w[1].1))
                .collect(),
            Scenario::Handshake(_) => Vec::new(),
        }
    }
}

/// A smooth random hand motion theta(t) with exact derivatives.
#[derive(Debug, Clone, PartialEq)]
pub struct HandMotion {
    /// (amplitude deg, angular frequency rad/s, phase rad).
    comps: Vec<(f64, f64, f64)>,
    fade: f64,
}

impl HandMotion {
    /// Eight components, scaled so that the steady RMS angle is `rms_deg`.
    pub fn new(seed: u64, rms_deg: f64) -> Self {
        let mut rng = Rng::new(seed ^ 0x4A4E_4453_4841_4B45);
        let tau = std::f64::consts::TAU;
        let mut comps: Vec<(f64, f64, f64)> = (0..8)
            .map(|_| {
                let f = 0.1 * 15f64.powf(rng.uniform());
                (1.0 / f, tau * f, tau * rng.uniform())
            })
            .collect();
        let ms: f64 = comps.iter().map(|c| c.0 * c.0 / 2.0).sum();
        let k = rms_deg / ms.sqrt();
        for c in &mut comps {
            c.0 *= k;
        }
        HandMotion { comps, fade: 1.0 }
    }

    /// Angle (deg), rate (deg/s) and acceleration (deg/s^2) at time `t`.
    pub fn at(&self, t: f64) -> (f64, f64, f64) {
        let (mut s, mut s1, mut s2) = (0.0, 0.0, 0.0);
        for &(a, w, ph) in &self.comps {
            let (sn, cs) = (w * t + ph).sin_cos();
            s += a * sn;
            s1 += a * w * cs;
            s2 -= a * w * w * sn;
        }
        // Fade-in e(t) = 1 - exp(-(t/T)^2), with its exact derivatives.
        let tt = self.fade;
        let x = (-(t / tt).powi(2)).exp();
        let e = 1.0 - x;
        let e1 = 2.0 * t / (tt * tt) * x;
        let e2 = (2.0 / (tt * tt) - 4.0 * t * t / tt.powi(4)) * x;
        (e * s, e1 * s + e * s1, e2 * s + 2.0 * e1 * s1 + e * s2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_and_reference() {
        let s = Scenario::parse("step:15", 0).expect("parse");
        assert_eq!(s.reference(0.99), 0.0);
        assert_eq!(s.reference(1.0), 15.0);
        let p = Scenario::parse("paper-steps", 0).expect("parse");
        assert_eq!(p.reference(15.0), -15.0);
        assert_eq!(p.reference(35.0), 15.0);
        assert_eq!(p.steps().len(), 4);
        assert_eq!(p.default_duration(), 50.0);
        assert!(Scenario::parse("step:abc", 0).is_err());
        assert!(Scenario::parse("step:NaN", 0).is_err());
        assert!(
            Scenario::parse("walk", 0)
                .unwrap_err()
                .to_string()
                .contains("walk")
        );
    }

    #[test]
    fn hand_motion_derivatives_are_consistent() {
        let h = HandMotion::new(3, 20.0);
        let d = 1e-5;
        for &t in &[0.3, 2.0, 7.7, 19.0] {
            let (a0, v0, acc0) = h.at(t);
            let (ap, vp, _) = h.at(t + d);
            let (am, vm, _) = h.at(t - d);
            assert!(
                ((ap - am) / (2.0 * d) - v0).abs() < 1e-4 * (1.0 + v0.abs()),
                "rate at {t}"
            );
            assert!(
                ((vp - vm) / (2.0 * d) - acc0).abs() < 1e-3 * (1.0 + acc0.abs()),
                "acc at {t}"
            );
            assert!(a0.is_finite());
        }
        assert_eq!(h.at(0.0).0, 0.0);
    }
}
