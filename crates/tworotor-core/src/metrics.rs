//! Performance measures: the paper's estimation index P (eq. 6), RMS error, and step-response
//! metrics (overshoot, 10-90 % rise time, 2 % settling time, steady-state error, IAE).

/// P = sum (theta_hat - theta)^2 over the samples (eq. 6), in deg^2.
pub fn performance_index(est: &[f64], truth: &[f64]) -> f64 {
    est.iter().zip(truth).map(|(e, t)| (e - t) * (e - t)).sum()
}

/// Root-mean-square estimation error (deg); 0 for empty input.
pub fn rms(est: &[f64], truth: &[f64]) -> f64 {
    let n = est.len().min(truth.len());
    if n == 0 {
        return 0.0;
    }
    (performance_index(est, truth) / n as f64).sqrt()
}

/// Steps smaller than this (in the signal's unit: degrees for the rig, the simulator and the
/// report; the CRA design's unit step is exactly 1) get no overshoot percentage (NaN). Below a
/// degree the encoder's resolution and the loop's own transient at arming are a large part of
/// the step, and a percentage of them means nothing: a first step of 0.6 deg read 146 %.
pub const MIN_PERCENT_STEP: f64 = 1.0;

/// Metrics of one step from `from` to `to` at `t_step`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct StepMetrics {
    /// Time of the step (s).
    pub t_step: f64,
    /// Reference before the step.
    pub from: f64,
    /// Reference after the step.
    pub to: f64,
    /// Overshoot beyond `to`, percent of the step size (0 when there is none); NaN for a step
    /// smaller than [`MIN_PERCENT_STEP`].
    pub overshoot_pct: f64,
    /// Peak value reached in the step's direction.
    pub peak: f64,
    /// 10 % to 90 % rise time (s); `None` if 90 % is never reached.
    pub rise_time: Option<f64>,
    /// Time after the step until the response stays within 2 % of the step size of `to` (s);
    /// `None` if it is still outside at the end of the window.
    pub settling_time: Option<f64>,
    /// `to` minus the last value of the window.
    pub steady_state_error: f64,
    /// Integral of |to - y| over the window (deg s).
    pub iae: f64,
}

/// Step metrics of the samples `y` at times `t` inside the window [t_step, t_end), for a
/// reference stepping from `from` to `to`. Returns `None` for a zero step or an empty window.
pub fn step_metrics(
    t: &[f64],
    y: &[f64],
    t_step: f64,
    t_end: f64,
    from: f64,
    to: f64,
) -> Option<StepMetrics> {
    let d = to - from;
    if d == 0.0 || !d.is_finite() {
        return None;
    }
    let idx: Vec<usize> = (0..t.len().min(y.len()))
        .filter(|&i| t[i] >= t_step - 1e-12 && t[i] < t_end - 1e-12)
        .collect();
    let (&first, &last) = (idx.first()?, idx.last()?);
    let z = |i: usize| (y[i] - from) / d;
    let mut zmax = f64::NEG_INFINITY;
    let mut peak = y[first];
    let (mut t10, mut t90) = (None, None);
    let mut last_out = None;
    let mut iae = 0.0;
    for (n, &i) in idx.iter().enumerate() {
        let zi = z(i);
        if zi > zmax {
            zmax = zi;
            peak = y[i];
        }
        if t10.is_none() && zi >= 0.1 {
            t10 = Some(t[i]);
        }
        if t90.is_none() && zi >= 0.9 {
            t90 = Some(t[i]);
        }
        if (zi - 1.0).abs() > 0.02 {
            last_out = Some(n);
        }
        let dt = if i + 1 < t.len() && n + 1 < idx.len() {
            t[i + 1] - t[i]
        } else {
            0.0
        };
        iae += (to - y[i]).abs() * dt;
    }
    let settling_time = match last_out {
        None => Some(0.0),
        Some(n) if n + 1 < idx.len() => Some(t[idx[n + 1]] - t_step),
        Some(_) => None,
    };
    Some(StepMetrics {
        t_step,
        from,
        to,
        overshoot_pct: if d.abs() < MIN_PERCENT_STEP {
            f64::NAN
        } else {
            ((zmax - 1.0) * 100.0).max(0.0)
        },
        peak,
        rise_time: match (t10, t90) {
            (Some(a), Some(b)) => Some(b - a),
            _ => None,
        },
        settling_time,
        steady_state_error: to - y[last],
        iae,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn p_and_rms() {
        assert_eq!(performance_index(&[1.0, 2.0, 3.0], &[1.0, 0.0, 0.0]), 13.0);
        assert!((rms(&[1.0, 2.0, 3.0], &[1.0, 0.0, 0.0]) - (13.0f64 / 3.0).sqrt()).abs() < 1e-15);
        assert_eq!(rms(&[], &[]), 0.0);
    }

    #[test]
    fn metrics_of_a_second_order_response_match_the_formulas() {
        // y = 1 - e^{-zeta wn t}(cos wd t + zeta/sqrt(1-zeta^2) sin wd t):
        // overshoot = exp(-pi zeta / sqrt(1 - zeta^2)).
        let (zeta, wn) = (0.3f64, 2.0f64);
        let wd = wn * (1.0 - zeta * zeta).sqrt();
        let dt = 1e-4;
        let t: Vec<f64> = (0..200_000).map(|k| k as f64 * dt).collect();
        let y: Vec<f64> = t
            .iter()
            .map(|&t| {
                1.0 - (-zeta * wn * t).exp()
                    * ((wd * t).cos() + zeta / (1.0 - zeta * zeta).sqrt() * (wd * t).sin())
            })
            .collect();
        let m = step_metrics(&t, &y, 0.0, 20.0, 0.0, 1.0).expect("metrics");
        let os = (-std::f64::consts::PI * zeta / (1.0 - zeta * zeta).sqrt()).exp() * 100.0;
        assert!(
            (m.overshoot_pct - os).abs() < 1e-3,
            "{} vs {os}",
            m.overshoot_pct
        );
        // 2 % settling of this response is near 4/(zeta wn) = 6.67 s (envelope rule, loose).
        let ts = m.settling_time.expect("settles");
        assert!(ts > 4.0 && ts < 7.5, "{ts}");
        // IAE of an underdamped 2nd order: finite and positive; steady state reached.
        assert!(m.steady_state_error.abs() < 1e-4);
        assert!(m.iae > 0.0);
    }

    #[test]
    fn negative_steps_and_unsettled_windows() {
        let t: Vec<f64> = (0..100).map(|k| k as f64 * 0.1).collect();
        let y: Vec<f64> = t.iter().map(|&t| -15.0 * (1.0 - (-t).exp())).collect();
        let m = step_metrics(&t, &y, 0.0, 10.0, 0.0, -15.0).expect("metrics");
        assert_eq!(m.overshoot_pct, 0.0);
        // 10-90 % rise of 1 - e^{-t}: ln 9 = 2.197 s, sampled at 0.1 s.
        assert!((m.rise_time.expect("rises") - 9f64.ln()).abs() < 0.11);
        // Within 2 % after ln 50 = 3.91 s.
        assert!((m.settling_time.expect("settles") - 50f64.ln()).abs() < 0.11);
        let short = step_metrics(&t, &y, 0.0, 1.0, 0.0, -15.0).expect("metrics");
        assert_eq!(short.settling_time, None);
        assert!(step_metrics(&t, &y, 0.0, 1.0, 2.0, 2.0).is_none());
    }

    #[test]
    fn steps_under_one_degree_have_no_overshoot_percentage() {
        // The same response shape (10 % overshoot of the step, then settled) at three sizes,
        // plus an absolute bump of 0.4 deg such as the loop's transient at arming.
        let t: Vec<f64> = (0..200).map(|k| k as f64 * 0.05).collect();
        let run = |d: f64| -> Vec<f64> {
            t.iter()
                .map(|&t| {
                    let shape = if t < 1.0 {
                        t
                    } else {
                        1.0 + 0.1 * (-(t - 1.0) * 5.0).exp()
                    };
                    let bump = if (0.9..1.2).contains(&t) { 0.4 } else { 0.0 };
                    d * shape.min(1.1) + bump
                })
                .collect()
        };
        // 0.6 deg: a percentage would be (0.06 + 0.4) / 0.6 = 77 %; none is given.
        let small = step_metrics(&t, &run(0.6), 0.0, 10.0, 0.0, 0.6).expect("metrics");
        assert!(small.overshoot_pct.is_nan());
        assert!(small.iae.is_finite() && small.steady_state_error.abs() < 1e-3);
        let small_neg = step_metrics(&t, &run(-0.99), 0.0, 10.0, 0.0, -0.99).expect("metrics");
        assert!(small_neg.overshoot_pct.is_nan());
        // At exactly 1 (the CRA unit step) and above, the percentage is there:
        // 1 deg: (0.1 + 0.4) / 1 = 50 %; 15 deg: (1.5 + 0.4) / 15 = 12.67 %.
        let one = step_metrics(&t, &run(1.0), 0.0, 10.0, 0.0, 1.0).expect("metrics");
        assert!(
            (one.overshoot_pct - 50.0).abs() < 1e-9,
            "{}",
            one.overshoot_pct
        );
        let big = step_metrics(&t, &run(15.0), 0.0, 10.0, 0.0, 15.0).expect("metrics");
        assert!(
            (big.overshoot_pct - 1.9 / 15.0 * 100.0).abs() < 1e-9,
            "{}",
            big.overshoot_pct
        );
    }
}
