//! Characteristic ratio assignment (CRA) of the PID gains, after Kim, Keel and Bhattacharyya.
//!
//! With the plant 2lb/(J s^3 + a s^2) and C(s) = (kd s^2 + kp s + ki)/s, the closed-loop
//! denominator is P(s) = J s^4 + a s^3 + 2lb kd s^2 + 2lb kp s + 2lb ki (eq. 15 with n = 4).
//! The characteristic ratios are alpha_i = a_i^2/(a_{i-1} a_{i+1}) (eq. 16) and the generalized
//! time constant tau = a_1/a_0. The rule (eq. 17) is
//! alpha_k = (sin(k pi/n) + sin(pi/n)) / (2 sin(k pi/n)) alpha_1, so for n = 4 alpha_2 =
//! 0.8536 alpha_1 and alpha_3 = alpha_1.
//!
//! The plant fixes a_4 = J and a_3 = a, so only three of {alpha_1, alpha_2, alpha_3, tau} can be
//! imposed:
//! - [`Mode::Ratios`] (default): alpha_1, alpha_2, alpha_3 by eq. (17); tau follows.
//! - [`Mode::Tau`]: tau, alpha_1, alpha_2; alpha_3 follows.

use super::controller::{Gains, Structure};
use super::linalg::{poly_add, poly_mul, roots, step_response};
use super::metrics::{StepMetrics, step_metrics};
use super::plant::RigParams;
use super::{ConfigError, check};
use nalgebra::Complex;

/// Target ratios alpha_1..alpha_{n-1} of eq. (17) for a polynomial of degree `n`.
pub fn target_ratios(alpha1: f64, n: usize) -> Vec<f64> {
    let pi = std::f64::consts::PI;
    let s1 = (pi / n as f64).sin();
    (1..n)
        .map(|k| {
            let sk = (k as f64 * pi / n as f64).sin();
            (sk + s1) / (2.0 * sk) * alpha1
        })
        .collect()
}

/// The characteristic ratios alpha_1..alpha_{n-1} of a polynomial (ascending coefficients).
pub fn char_ratios(p: &[f64]) -> Vec<f64> {
    (1..p.len().saturating_sub(1))
        .map(|i| p[i] * p[i] / (p[i - 1] * p[i + 1]))
        .collect()
}

/// The closed-loop denominator s D(s) + N(s)(ki + kp s + kd s^2) for plant N/D, ascending and
/// scaled as the plant is (leading coefficient J).
pub fn closed_loop_poly(rig: &RigParams, g: &Gains) -> Vec<f64> {
    let (num, den) = rig.transfer_function();
    poly_add(
        &poly_mul(&[0.0, 1.0], &den),
        &poly_mul(&num, &[g.ki, g.kp, g.kd]),
    )
}

/// Closed-loop numerators from theta_ref for the two structures (ignoring the filter).
pub fn reference_numerator(rig: &RigParams, g: &Gains, pi_d: bool) -> Vec<f64> {
    let (num, _) = rig.transfer_function();
    if pi_d {
        poly_mul(&num, &[g.ki, g.kp])
    } else {
        poly_mul(&num, &[g.ki])
    }
}

/// How the three free coefficients are fixed.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Impose alpha_1, alpha_2, alpha_3 (eq. 17); tau follows.
    Ratios,
    /// Impose tau (s), alpha_1, alpha_2; alpha_3 follows.
    Tau(f64),
}

/// Everything a designer wants to know about a gain set on the linear continuous-time loop.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Analysis {
    /// The gains analysed.
    pub gains: Gains,
    /// Closed-loop denominator, ascending, normalized to a monic polynomial.
    pub poly: Vec<f64>,
    /// alpha_1..alpha_3 of that polynomial.
    pub alphas: Vec<f64>,
    /// Generalized time constant a_1/a_0 (s).
    pub tau: f64,
    /// Closed-loop poles (rad/s), as [re, im] pairs.
    pub poles: Vec<[f64; 2]>,
    /// All poles in the open left half plane.
    pub stable: bool,
    /// Predicted unit step response with the all-pole numerator a_0 (= I-PD).
    pub i_pd: Option<StepMetrics>,
    /// Predicted unit step response of the Fig. 4 structure, pi-d (zero at -ki/kp).
    pub pi_d: Option<StepMetrics>,
}

impl Analysis {
    /// The predicted unit step response of each structure, Fig. 4's (pi-d) first.
    pub fn predicted(&self) -> [(Structure, Option<StepMetrics>); 2] {
        [(Structure::PiD, self.pi_d), (Structure::IPd, self.i_pd)]
    }
}

/// The summary of an [`Analysis`] that `design --json` prints and the Python module's `design`
/// and `analyze` return: one shape, serialized by each with serde.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AnalysisSummary {
    pub kd: f64,
    pub kp: f64,
    pub ki: f64,
    pub tau: f64,
    pub alphas: Vec<f64>,
    pub poles: Vec<[f64; 2]>,
    pub stable: bool,
    pub poly: Vec<f64>,
    pub predicted: PredictedSteps,
}

/// The predicted step metrics of both structures, by their names.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PredictedSteps {
    #[serde(rename = "pi-d")]
    pub pi_d: Option<StepMetrics>,
    #[serde(rename = "i-pd")]
    pub i_pd: Option<StepMetrics>,
}

impl From<&Analysis> for AnalysisSummary {
    fn from(d: &Analysis) -> Self {
        AnalysisSummary {
            kd: d.gains.kd,
            kp: d.gains.kp,
            ki: d.gains.ki,
            tau: d.tau,
            alphas: d.alphas.clone(),
            poles: d.poles.clone(),
            stable: d.stable,
            poly: d.poly.clone(),
            predicted: PredictedSteps {
                pi_d: d.pi_d,
                i_pd: d.i_pd,
            },
        }
    }
}

/// What `design --json` prints for a design and the Python module's `design` returns: the
/// analysis summary with the request (alpha_1, mode) and eq. (17)'s targets.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DesignSummary {
    #[serde(flatten)]
    pub analysis: AnalysisSummary,
    pub alpha1: f64,
    pub mode: Mode,
    pub targets: Vec<f64>,
}

impl From<&Design> for DesignSummary {
    fn from(d: &Design) -> Self {
        DesignSummary {
            analysis: AnalysisSummary::from(&d.analysis),
            alpha1: d.alpha1,
            mode: d.mode,
            targets: d.targets.clone(),
        }
    }
}

/// A CRA design: the gains and their analysis.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Design {
    /// Requested alpha_1.
    pub alpha1: f64,
    /// The mode used.
    pub mode: Mode,
    /// Target ratios of eq. (17), alpha_1..alpha_3.
    pub targets: Vec<f64>,
    /// The resulting gains and loop.
    pub analysis: Analysis,
}

/// Unit step response metrics of num/den on the continuous-time loop, sampled finely enough and
/// long enough to settle. `None` when the loop is unstable.
pub fn predict_step(num: &[f64], den: &[f64]) -> Option<StepMetrics> {
    let r = roots(den);
    if r.iter().any(|p| p.re >= 0.0) || r.is_empty() {
        return None;
    }
    let slow = r.iter().map(|p| -p.re).fold(f64::INFINITY, f64::min);
    let fast = r.iter().map(|p| p.norm()).fold(0.0, f64::max);
    let t_end = (12.0 / slow).min(1e4);
    let dt = (0.02 / fast).min(t_end / 20_000.0);
    let n = ((t_end / dt).ceil() as usize).min(2_000_000);
    let dc = num[0] / den[0];
    let y: Vec<f64> = step_response(num, den, dt, n)
        .into_iter()
        .map(|v| v / dc)
        .collect();
    let t: Vec<f64> = (0..n).map(|k| k as f64 * dt).collect();
    step_metrics(&t, &y, 0.0, f64::INFINITY, 0.0, 1.0)
}

/// The closed loop's poles and whether it is stable: the part of [`analyze`] that needs no step
/// response, so cheap (one 4x4 eigenvalue problem) that the server's control loop checks it
/// whenever gains change while armed.
#[derive(Debug, Clone, PartialEq)]
pub struct Stability {
    /// Closed-loop poles (rad/s), as [re, im] pairs.
    pub poles: Vec<[f64; 2]>,
    /// All poles in the open left half plane.
    pub stable: bool,
}

/// How far left of the imaginary axis (relative to the fastest pole, at least 1 rad/s) a pole
/// must lie to count as stable. The eigenvalues put a pole that is exactly at the origin (no
/// integral gain: the controller's integrator is left alone) a few 1e-17 to either side, and a
/// multiple one some 1e-8 (a multiple root spreads as a root of the rounding error); below
/// 1e-6 relative, the time constant is millions of times the slowest mode's anyway.
pub const STABILITY_MARGIN: f64 = 1e-6;

/// The stability verdict of a gain set on the rig's linear model, as [`analyze`] gives it.
pub fn stability(rig: &RigParams, gains: &Gains) -> Stability {
    let poles: Vec<Complex<f64>> = roots(&closed_loop_poly(rig, gains));
    let fastest = poles.iter().map(|z| z.norm()).fold(1.0, f64::max);
    Stability {
        stable: !poles.is_empty() && poles.iter().all(|z| z.re < -STABILITY_MARGIN * fastest),
        poles: poles.iter().map(|z| [z.re, z.im]).collect(),
    }
}

/// Analyses a gain set on the rig's linear model.
pub fn analyze(rig: &RigParams, gains: &Gains) -> Analysis {
    let p = closed_loop_poly(rig, gains);
    let lead = *p.last().unwrap_or(&1.0);
    let monic: Vec<f64> = p.iter().map(|c| c / lead).collect();
    let Stability { poles, stable } = stability(rig, gains);
    let (i_pd, pi_d) = if stable && gains.ki > 0.0 {
        (
            predict_step(&reference_numerator(rig, gains, false), &p),
            predict_step(&reference_numerator(rig, gains, true), &p),
        )
    } else {
        (None, None)
    };
    Analysis {
        gains: *gains,
        alphas: char_ratios(&p),
        tau: if p[0] != 0.0 {
            p[1] / p[0]
        } else {
            f64::INFINITY
        },
        poly: monic,
        poles,
        stable,
        i_pd,
        pi_d,
    }
}

/// CRA design of (kd, kp, ki) for the rig's linear model.
pub fn design(rig: &RigParams, alpha1: f64, mode: Mode) -> Result<Design, ConfigError> {
    rig.validate()?;
    check(
        "alpha1",
        alpha1,
        |v| v > 1.0 && v <= 100.0,
        "must be in (1, 100]",
    )?;
    let (num, den) = rig.transfer_function();
    // Raw coefficients of s D(s): [0, den0, den1, den2, den3] -> a4 = den3, a3 = den2, and the
    // plant's own contributions to a2 and a1 (non-zero only with viscous friction).
    let a4 = den[3];
    let a3 = den[2];
    let a2_plant = den[1];
    let a1_plant = den[0];
    let nk = num[0];
    let t = target_ratios(alpha1, 4);
    let (a2, a1, a0) = match mode {
        Mode::Ratios => {
            let a2 = a3 * a3 / (t[2] * a4);
            let a1 = a2 * a2 / (t[1] * a3);
            (a2, a1, a1 * a1 / (alpha1 * a2))
        }
        Mode::Tau(tau) => {
            check("tau", tau, |v| v > 0.0 && v <= 1e4, "must be in (0, 1e4] s")?;
            let a0 = t[1] * alpha1 * alpha1 * a3 / tau.powi(3);
            let a1 = tau * a0;
            (tau * tau * a0 / alpha1, a1, a0)
        }
    };
    let gains = Gains {
        kd: (a2 - a2_plant) / nk,
        kp: (a1 - a1_plant) / nk,
        ki: a0 / nk,
    };
    gains.validate().map_err(|e| {
        ConfigError::Invalid(format!(
            "alpha1 = {} with {mode:?} needs gains outside the allowed range ({e})",
            super::Shortest(alpha1)
        ))
    })?;
    Ok(Design {
        alpha1,
        mode,
        targets: t,
        analysis: analyze(rig, &gains),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq17_for_n4() {
        let t = target_ratios(2.6, 4);
        assert!((t[0] - 2.6).abs() < 1e-15);
        assert!((t[1] - 2.6 * (1.0 + 0.5f64.sqrt()) / 2.0).abs() < 1e-12);
        assert!((t[2] - 2.6).abs() < 1e-12);
    }

    #[test]
    fn paper_a0_is_2lb_over_j() {
        let rig = RigParams::default();
        let g = Gains::PAPER_CRA_PRINTED;
        let a = analyze(&rig, &g);
        assert!((a.poly[0] - 228.3105).abs() < 1e-4, "{}", a.poly[0]);
        assert!(a.stable);
    }

    #[test]
    fn a_pole_on_the_imaginary_axis_is_not_stable_whichever_side_rounding_puts_it() {
        let rig = RigParams::default();
        let g = |kd, kp, ki| Gains { kd, kp, ki };
        // No integral gain: a pole exactly at the origin (J s^4 + a s^3 + K kd s^2 + K kp s);
        // no gain at all: a triple one, and -a/J.
        for gains in [g(0.86, 0.38, 0.0), g(1.0, 2.0, 0.0), g(0.0, 0.0, 0.0)] {
            let s = stability(&rig, &gains);
            assert!(!s.stable, "{gains:?}: {:?}", s.poles);
            assert_eq!(analyze(&rig, &gains).stable, s.stable);
            let origin = s.poles.iter().filter(|p| p[0].abs() < 1e-6).count();
            assert!(origin >= 1, "{:?}", s.poles);
        }
        let s = stability(&rig, &g(0.0, 0.0, 0.0));
        assert!(
            s.poles.iter().any(|p| (p[0] + rig.a / rig.j).abs() < 1e-9),
            "{:?}",
            s.poles
        );
        // Near the boundary, as Routh-Hurwitz puts it: ki = 5 is stable (poles -0.0028 +- 2.45i),
        // ki = 10 is not.
        assert!(stability(&rig, &g(0.86, 0.38, 5.0)).stable);
        assert!(!stability(&rig, &g(0.86, 0.38, 10.0)).stable);
    }

    #[test]
    fn bad_alpha_is_refused() {
        let rig = RigParams::default();
        assert!(design(&rig, 0.5, Mode::Ratios).is_err());
        assert!(design(&rig, f64::NAN, Mode::Ratios).is_err());
        assert!(
            design(&rig, 2.6, Mode::Tau(-1.0))
                .unwrap_err()
                .to_string()
                .contains("tau")
        );
    }
}
