//! `tworotor reproduce`: determinism, true optima, and Fig. 12 against partial fractions.

use nalgebra::Complex;
use std::path::{Path, PathBuf};
use tworotor_core::linalg::roots;
use tworotor_report::{Options, run};

fn out_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tworotor-repro-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn table(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).expect("csv");
    let mut lines = text.lines();
    let header = lines
        .next()
        .expect("header")
        .split(',')
        .map(String::from)
        .collect();
    let rows = lines
        .map(|l| {
            l.split(',')
                .map(|x| x.parse::<f64>().expect("number"))
                .collect()
        })
        .collect();
    (header, rows)
}

/// Overshoot (percent) of a0/P(s) by partial fractions at the roots of P, on a 1 ms grid.
fn allpole_overshoot(poly: &[f64]) -> f64 {
    let n = poly.len() - 1;
    let dp: Vec<f64> = (1..=n).map(|i| i as f64 * poly[i]).collect();
    let res: Vec<(Complex<f64>, Complex<f64>)> = roots(poly)
        .into_iter()
        .map(|p| {
            let d = dp
                .iter()
                .rev()
                .fold(Complex::new(0.0, 0.0), |acc, &c| acc * p + c);
            (Complex::new(poly[0], 0.0) / (p * d), p)
        })
        .collect();
    let peak = (1..60_000)
        .map(|k| {
            let t = k as f64 * 1e-3;
            1.0 + res.iter().map(|(r, p)| (r * (p * t).exp()).re).sum::<f64>()
        })
        .fold(f64::NEG_INFINITY, f64::max);
    ((peak - 1.0) * 100.0).max(0.0)
}

#[test]
fn reproduce_is_deterministic_and_its_numbers_check_out() {
    let (a, b) = (out_dir("a"), out_dir("b"));
    let sa = run(&Options {
        out: a.clone(),
        seed: 7,
        quiet: true,
    })
    .expect("run a");
    run(&Options {
        out: b.clone(),
        seed: 7,
        quiet: true,
    })
    .expect("run b");
    for f in [
        "fig6_cf_ac_sweep.csv",
        "fig8_kf_q_sweep.csv",
        "table3.csv",
        "fig12_overshoot_alpha1.csv",
        "fig13_step_tracking.csv",
    ] {
        let (x, y) = (
            std::fs::read(a.join(f)).expect("a"),
            std::fs::read(b.join(f)).expect("b"),
        );
        assert!(!x.is_empty(), "{f} empty");
        assert!(x == y, "{f} differs between two runs with the same seed");
    }
    for f in [
        "fig6_cf_ac_sweep.svg",
        "fig8_kf_q_sweep.svg",
        "fig10_estimates.svg",
        "fig12_overshoot_alpha1.svg",
        "fig13_step_tracking.svg",
        "report.md",
    ] {
        let text = std::fs::read_to_string(a.join(f)).expect(f);
        assert!(text.len() > 1000, "{f} too small");
    }
    let other = out_dir("c");
    run(&Options {
        out: other.clone(),
        seed: 8,
        quiet: true,
    })
    .expect("run c");
    assert_ne!(
        std::fs::read(a.join("fig6_cf_ac_sweep.csv")).expect("a"),
        std::fs::read(other.join("fig6_cf_ac_sweep.csv")).expect("c")
    );

    // Fig. 6: at least 100 a_c values over 0.5..20, and the reported optimum is the curve's
    // minimum, strictly inside the grid.
    let (h, rows) = table(&a.join("fig6_cf_ac_sweep.csv"));
    assert_eq!(h, ["a_c", "P_bias", "P_no_bias"]);
    assert!(rows.len() >= 100);
    assert_eq!(rows[0][0], 0.5);
    assert_eq!(rows[rows.len() - 1][0], 20.0);
    let i = (0..rows.len())
        .min_by(|&i, &j| rows[i][1].total_cmp(&rows[j][1]))
        .expect("min");
    assert!(
        i > 0 && i + 1 < rows.len(),
        "optimum at the edge of the grid"
    );
    assert_eq!((rows[i][0], rows[i][1]), sa.cf_best);
    assert!(rows.iter().all(|r| r[1] >= sa.cf_best.1));
    // With a 1.6 deg/s gyro bias the optimum lands near the paper's 5.3.
    assert!(
        (sa.cf_best.0 - 5.3).abs() < 1.5,
        "a_c optimum {}",
        sa.cf_best.0
    );

    // Fig. 8: at least 6 decades, log-spaced, optimum is the minimum.
    let (_, rows) = table(&a.join("fig8_kf_q_sweep.csv"));
    assert!(rows[rows.len() - 1][0] / rows[0][0] >= 1e6);
    let ratio = rows[1][0] / rows[0][0];
    assert!(
        rows.windows(2)
            .all(|w| (w[1][0] / w[0][0] / ratio - 1.0).abs() < 1e-9)
    );
    assert!(rows.iter().all(|r| r[1] >= sa.kf_best.1));

    // Fig. 12: alpha_1 1.5..4.0 by <= 0.1; each stable row's all-pole overshoot matches partial
    // fractions of the polynomial rebuilt from its gains to 0.5 percentage points.
    let (h, rows) = table(&a.join("fig12_overshoot_alpha1.csv"));
    for c in [
        "alpha1",
        "tau",
        "kd",
        "kp",
        "ki",
        "overshoot_allpole_pct",
        "overshoot_pi_d_pct",
        "overshoot_i_pd_pct",
    ] {
        assert!(h.iter().any(|x| x == c), "missing column {c}");
    }
    assert!((rows[0][0] - 1.5).abs() < 1e-12 && (rows[rows.len() - 1][0] - 4.0).abs() < 1e-9);
    assert!(rows.windows(2).all(|w| w[1][0] - w[0][0] <= 0.1 + 1e-12));
    let (j, a_, l, b) = (0.0219, 0.3129, 0.25, 10.0);
    let k = 2.0 * l * b / j;
    let mut checked = 0;
    for r in &rows {
        let (kd, kp, ki) = (r[2], r[3], r[4]);
        let poly = [k * ki, k * kp, k * kd, a_ / j, 1.0];
        let os_pf = allpole_overshoot(&poly);
        if r[5] == 1.0 {
            assert!(
                (r[6] - os_pf).abs() < 0.5,
                "alpha1 {}: {} vs {os_pf}",
                r[0],
                r[6]
            );
            // The I-PD loop, simulated on a fine step, has the all-pole response.
            assert!(
                (r[8] - r[6]).abs() < 0.5,
                "alpha1 {}: i-pd {} vs allpole {}",
                r[0],
                r[8],
                r[6]
            );
            // The zero of pi-d (Fig. 4) always adds overshoot.
            assert!(r[7] > r[6]);
            checked += 1;
        } else {
            assert!(r[6].is_nan());
        }
    }
    assert!(checked >= 40, "only {checked} stable rows");
}
