//! One function per figure or table of the paper: each computes from the shared [`Context`]
//! (through `data`) and writes its CSV and SVG.

use super::data::{self, Fig12Row, Fig13Run, PAPER_BIAS, argmin, p_of, with};
use super::plot::{self, Mark, Panel, Series};
use super::{Context, ReportError, io_err};
use std::fmt::Write as _;
use tworotor_core::estimator::{FilterConfig, FilterKind, run_log};
use tworotor_core::sim::Sample;
use tworotor_core::{ConfigError, TS_PAPER};
use tworotor_io::csv::write_table;

/// The filter sweeps of Fig. 6 (a_c) and Fig. 8 (Q), each on both datasets: (x, P) points.
#[derive(Debug, Clone)]
pub struct Sweeps {
    pub cf: Vec<(f64, f64)>,
    pub kf: Vec<(f64, f64)>,
    pub cf_clean: Vec<(f64, f64)>,
    pub kf_clean: Vec<(f64, f64)>,
}

impl Sweeps {
    /// The complementary filter's optimum on the biased data.
    pub fn cf_best(&self) -> (f64, f64) {
        self.cf[argmin(&self.cf)]
    }

    /// The Kalman filter's optimum on the biased data.
    pub fn kf_best(&self) -> (f64, f64) {
        self.kf[argmin(&self.kf)]
    }

    fn cf_clean_best(&self) -> (f64, f64) {
        self.cf_clean[argmin(&self.cf_clean)]
    }

    fn kf_clean_best(&self) -> (f64, f64) {
        self.kf_clean[argmin(&self.kf_clean)]
    }
}

/// One row of Table 3: a filter, the paper's P (NaN where the paper has none) and ours on the
/// two datasets.
#[derive(Debug, Clone)]
pub struct Table3Row {
    pub filter: String,
    pub paper: f64,
    pub no_bias: f64,
    pub bias: f64,
}

fn progress(quiet: bool, n: u64, what: &str) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let pb = indicatif::ProgressBar::new(n);
    pb.set_style(
        indicatif::ProgressStyle::with_template("{msg:28} [{bar:40}] {pos}/{len}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_message(what.to_string());
    pb
}

/// P of the filters `cfg(x)` over `grid` on `data`, with a progress bar.
fn sweep(
    quiet: bool,
    what: &str,
    grid: &[f64],
    data: &[Sample],
    cfg: impl Fn(f64) -> FilterConfig,
) -> Result<Vec<(f64, f64)>, ConfigError> {
    let pb = progress(quiet, grid.len() as u64, what);
    let r = grid
        .iter()
        .map(|&x| {
            pb.inc(1);
            Ok((x, p_of(&cfg(x), data)?))
        })
        .collect();
    pb.finish_and_clear();
    r
}

/// Fig. 6's and Fig. 8's sweeps on both datasets.
pub(crate) fn sweeps(cx: &Context<'_>) -> Result<Sweeps, ReportError> {
    let q = cx.opts.quiet;
    let cf = |a| with(FilterKind::Cf, |c| c.params.a_c = a);
    let kf = |x| with(FilterKind::Kf, |c| c.params.q = x);
    Ok(Sweeps {
        cf: sweep(q, "Fig. 6: a_c sweep", &data::ac_grid(), &cx.biased, cf)?,
        kf: sweep(q, "Fig. 8: Q sweep", &data::q_grid(), &cx.biased, kf)?,
        cf_clean: sweep(
            q,
            "Fig. 6: a_c sweep, no bias",
            &data::ac_grid(),
            &cx.clean,
            cf,
        )?,
        kf_clean: sweep(
            q,
            "Fig. 8: Q sweep, no bias",
            &data::q_grid(),
            &cx.clean,
            kf,
        )?,
    })
}

/// A sweep's CSV: x, P with bias, P without.
fn sweep_csv(
    cx: &Context<'_>,
    name: &str,
    x: &str,
    biased: &[(f64, f64)],
    clean: &[(f64, f64)],
) -> Result<(), ReportError> {
    let rows: Vec<[f64; 3]> = biased
        .iter()
        .zip(clean)
        .map(|(a, b)| [a.0, a.1, b.1])
        .collect();
    write_table(
        &cx.path(name),
        &[x, "P_bias", "P_no_bias"],
        rows.iter().map(|r| &r[..]),
    )?;
    Ok(())
}

/// Both datasets' sweep curves, for a panel.
fn sweep_series(biased: &[(f64, f64)], clean: &[(f64, f64)]) -> Vec<Series> {
    vec![
        Series {
            name: format!("gyro bias {PAPER_BIAS} deg/s"),
            points: biased.to_vec(),
        },
        Series {
            name: "no gyro bias".into(),
            points: clean.to_vec(),
        },
    ]
}

/// Fig. 6: the complementary filter's P against a_c.
pub(crate) fn fig6(cx: &Context<'_>, s: &Sweeps) -> Result<(), ReportError> {
    sweep_csv(cx, "fig6_cf_ac_sweep.csv", "a_c", &s.cf, &s.cf_clean)?;
    let best = s.cf_best();
    plot::draw(
        &cx.path("fig6_cf_ac_sweep.svg"),
        "Fig. 6: complementary filter, P against a_c (hand-shake data, 120 s)",
        &[Panel {
            title: format!("gyro bias {PAPER_BIAS} deg/s and no bias; paper: a_c = 5.3, P = 1656"),
            x_label: "a_c (rad/s)".into(),
            y_label: "P (deg^2)".into(),
            series: sweep_series(&s.cf, &s.cf_clean),
            marks: vec![
                Mark {
                    at: best,
                    label: format!(" optimum a_c = {:.3}, P = {:.0}", best.0, best.1),
                },
                Mark {
                    at: (5.3, 1656.0),
                    label: " paper: a_c = 5.3, P = 1656".into(),
                },
            ],
            y_range: Some((0.0, 3.0 * best.1.max(1656.0))),
            ..Default::default()
        }],
    )
    .map_err(ReportError::Plot)
}

/// Fig. 8: the Kalman filter's P against Q.
pub(crate) fn fig8(cx: &Context<'_>, s: &Sweeps) -> Result<(), ReportError> {
    sweep_csv(cx, "fig8_kf_q_sweep.csv", "q", &s.kf, &s.kf_clean)?;
    let best = s.kf_best();
    plot::draw(
        &cx.path("fig8_kf_q_sweep.svg"),
        "Fig. 8: Kalman filter, P against Q (hand-shake data, 120 s)",
        &[Panel {
            title: "paper: P falls as Q grows; Q = 50000 gives P = 1670".into(),
            x_label: "Q ((deg/s^2)^2 s), log scale".into(),
            y_label: "P (deg^2)".into(),
            log_x: true,
            series: sweep_series(&s.kf, &s.kf_clean),
            marks: vec![
                Mark {
                    at: best,
                    label: format!(" optimum Q = {:.3e}, P = {:.0}", best.0, best.1),
                },
                Mark {
                    at: (5e4, 1670.0),
                    label: " paper: Q = 50000, P = 1670".into(),
                },
            ],
            y_range: None,
        }],
    )
    .map_err(ReportError::Plot)
}

/// Table 3: every filter at its best tuning (the sweeps' optima) or defaults, both datasets.
pub(crate) fn table3(cx: &Context<'_>, s: &Sweeps) -> Result<Vec<Table3Row>, ReportError> {
    let ikf = FilterConfig::default_for(FilterKind::Ikf);
    let bkf = FilterConfig::default_for(FilterKind::Bkf);
    let (cf, cfc, kf, kfc) = (
        s.cf_best(),
        s.cf_clean_best(),
        s.kf_best(),
        s.kf_clean_best(),
    );
    let rows = vec![
        Table3Row {
            filter: format!("complementary (a_c = {:.3} / {:.3})", cfc.0, cf.0),
            paper: 1656.0,
            no_bias: cfc.1,
            bias: cf.1,
        },
        Table3Row {
            filter: format!("Kalman (Q = {:.3e} / {:.3e})", kfc.0, kf.0),
            paper: 1670.0,
            no_bias: kfc.1,
            bias: kf.1,
        },
        Table3Row {
            filter: "indirect Kalman (K from R_a, R_g)".to_string(),
            paper: 2973.0,
            no_bias: p_of(&ikf, &cx.clean)?,
            bias: p_of(&ikf, &cx.biased)?,
        },
        Table3Row {
            filter: "bias Kalman (ours, defaults)".to_string(),
            paper: f64::NAN,
            no_bias: p_of(&bkf, &cx.clean)?,
            bias: p_of(&bkf, &cx.biased)?,
        },
    ];
    let path = cx.path("table3.csv");
    let mut t3 = String::from("filter,P_paper,P_no_bias,P_bias\n");
    for r in &rows {
        let pp = if r.paper.is_finite() {
            r.paper.to_string()
        } else {
            String::new()
        };
        let _ = writeln!(t3, "\"{}\",{pp},{},{}", r.filter, r.no_bias, r.bias);
    }
    std::fs::write(&path, t3).map_err(io_err(&path))?;
    Ok(rows)
}

/// Fig. 10: every filter's estimate against the encoder on the first 30 s of the biased data.
pub(crate) fn fig10(cx: &Context<'_>) -> Result<(), ReportError> {
    let biased = &cx.biased;
    let n30 = (30.0 / TS_PAPER) as usize;
    let enc: Vec<(f64, f64)> = biased.iter().take(n30).map(|s| (s.t, s.theta)).collect();
    let ya: Vec<f64> = biased.iter().map(|s| s.y_a).collect();
    let yg: Vec<f64> = biased.iter().map(|s| s.y_g).collect();
    let mut panels = Vec::new();
    for kind in FilterKind::ALL {
        let cfg = FilterConfig::default_for(kind);
        let est = run_log(&mut cfg.build(TS_PAPER)?, &ya, &yg);
        let pts: Vec<(f64, f64)> = biased
            .iter()
            .zip(&est)
            .take(n30)
            .map(|(s, e)| (s.t, e.theta))
            .collect();
        panels.push(Panel {
            title: format!(
                "{} (P over 120 s = {:.0})",
                kind.name(),
                p_of(&cfg, biased)?
            ),
            x_label: "t (s)".into(),
            y_label: "theta (deg)".into(),
            series: vec![
                Series {
                    name: "encoder".into(),
                    points: enc.clone(),
                },
                Series {
                    name: format!("{} estimate", kind.name()),
                    points: pts,
                },
            ],
            ..Default::default()
        });
    }
    plot::draw(
        &cx.path("fig10_estimates.svg"),
        &format!("Fig. 10: estimates on hand-shake data (gyro bias {PAPER_BIAS} deg/s)"),
        &panels,
    )
    .map_err(ReportError::Plot)
}

/// Fig. 12: step overshoot against alpha_1, CSV and SVG.
pub(crate) fn fig12(cx: &Context<'_>) -> Result<Vec<Fig12Row>, ReportError> {
    let pb = progress(cx.opts.quiet, 1, "Fig. 12: alpha_1 sweep");
    let f12 = data::fig12()?;
    pb.finish_and_clear();
    let rows: Vec<[f64; 11]> = f12
        .iter()
        .map(|r| {
            [
                r.alpha1,
                r.tau,
                r.gains.kd,
                r.gains.kp,
                r.gains.ki,
                r.stable as u8 as f64,
                r.os_allpole,
                r.os_pi_d,
                r.os_i_pd,
                r.os_pi_d_discrete,
                r.os_i_pd_discrete,
            ]
        })
        .collect();
    write_table(
        &cx.path("fig12_overshoot_alpha1.csv"),
        &[
            "alpha1",
            "tau",
            "kd",
            "kp",
            "ki",
            "stable",
            "overshoot_allpole_pct",
            "overshoot_pi_d_pct",
            "overshoot_i_pd_pct",
            "overshoot_pi_d_discrete_cf_pct",
            "overshoot_i_pd_discrete_cf_pct",
        ],
        rows.iter().map(|r| &r[..]),
    )?;
    let col = |g: fn(&Fig12Row) -> f64| -> Vec<(f64, f64)> {
        f12.iter().map(|r| (r.alpha1, g(r))).collect()
    };
    let r26 = f12.iter().find(|r| (r.alpha1 - 2.6).abs() < 1e-9).copied();
    let series = |name: &str, g: fn(&Fig12Row) -> f64| Series {
        name: name.into(),
        points: col(g),
    };
    plot::draw(
        &cx.path("fig12_overshoot_alpha1.svg"),
        "Fig. 12: step overshoot against alpha_1 (CRA, alpha_1..alpha_3 by eq. 17)",
        &[Panel {
            title: "continuous-time linear loop (filter ignored) and the digital loop at Ts with the complementary filter".into(),
            x_label: "alpha_1".into(),
            y_label: "overshoot (%)".into(),
            series: vec![
                series("all-pole CRA polynomial", |r| r.os_allpole),
                series("pi-d (Fig. 4)", |r| r.os_pi_d),
                series("i-pd (fine-step simulation)", |r| r.os_i_pd),
                series("pi-d, digital at Ts with CF", |r| r.os_pi_d_discrete),
                series("i-pd, digital at Ts with CF", |r| r.os_i_pd_discrete),
            ],
            marks: r26
                .map(|r| {
                    vec![Mark {
                        at: (2.6, r.os_allpole),
                        label: " paper's choice alpha_1 = 2.6".into(),
                    }]
                })
                .unwrap_or_default(),
            ..Default::default()
        }],
    )
    .map_err(ReportError::Plot)?;
    Ok(f12)
}

/// Fig. 13: the step experiments, CSV and SVG.
pub(crate) fn fig13(cx: &Context<'_>) -> Result<Vec<Fig13Run>, ReportError> {
    let pb = progress(cx.opts.quiet, 1, "Fig. 13: step experiments");
    let runs = data::fig13(cx.opts.seed)?;
    pb.finish_and_clear();
    let mut header = vec!["t".to_string(), "theta_ref".to_string()];
    for r in &runs {
        header.push(format!("{}_theta", r.key));
        header.push(format!("{}_theta_hat", r.key));
    }
    let hdr: Vec<&str> = header.iter().map(String::as_str).collect();
    let rows: Vec<Vec<f64>> = (0..runs[0].samples.len())
        .map(|i| {
            let s0 = &runs[0].samples[i];
            let mut v = vec![s0.t, s0.theta_ref];
            for r in &runs {
                v.push(r.samples[i].theta);
                v.push(r.samples[i].theta_hat);
            }
            v
        })
        .collect();
    write_table(
        &cx.path("fig13_step_tracking.csv"),
        &hdr,
        rows.iter().map(|r| &r[..]),
    )?;
    fig13_svg(cx, &runs)?;
    Ok(runs)
}

fn fig13_svg(cx: &Context<'_>, runs: &[Fig13Run]) -> Result<(), ReportError> {
    let series = |g: fn(&Sample) -> f64| -> Vec<Series> {
        runs.iter()
            .map(|r| Series {
                name: r.label.clone(),
                points: r.samples.iter().map(|s| (s.t, g(s))).collect(),
            })
            .collect()
    };
    let mut enc = series(|s| s.theta);
    enc.push(Series {
        name: "theta_ref".into(),
        points: runs[0].samples.iter().map(|s| (s.t, s.theta_ref)).collect(),
    });
    let panel = |title: &str, y_label: &str, series: Vec<Series>| Panel {
        title: title.into(),
        x_label: "t (s)".into(),
        y_label: y_label.into(),
        series,
        ..Default::default()
    };
    plot::draw(
        &cx.path("fig13_step_tracking.svg"),
        "Fig. 13: attitude command tracking, 0 -> -15 -> 0 -> 15 -> 0 deg",
        &[
            panel("a. encoder angle", "theta (deg)", enc),
            panel(
                "b. complementary filter angle",
                "theta_hat (deg)",
                series(|s| s.theta_hat),
            ),
            panel(
                "c. encoder minus filter",
                "theta - theta_hat (deg)",
                series(|s| s.theta - s.theta_hat),
            ),
        ],
    )
    .map_err(ReportError::Plot)
}
