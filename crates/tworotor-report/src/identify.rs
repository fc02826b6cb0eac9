//! `tworotor identify --log ... --report DIR`: for every flight, fitted and held out, the
//! measured angle against the identified model and against the start model (Table 2 by
//! default), window by window as the fit sees them, with the residuals; the same flight
//! predicted in closed loop by each model (its reference, its gains); the step metrics each
//! model predicts beside the measured ones; and `report.md` with the parameter and flight
//! tables. One function per figure or table, over one context; [`write`] lists them.

use super::ReportError;
use super::plot::{self, Panel, Series};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use tworotor_core::controller::{Gains, Structure};
use tworotor_core::flight::Flight;
use tworotor_core::metrics::StepMetrics;
use tworotor_core::oe_fit::{FlightRole, Identification, Trace};
use tworotor_core::predict;
use tworotor_core::rig_model::RigModel;
use tworotor_core::sim::Sample;
use tworotor_io::csv::write_table;

/// One flight's closed-loop predictions.
#[derive(Debug, Clone)]
pub struct Prediction {
    /// The flight's name.
    pub name: String,
    /// Fitted or held out.
    pub role: FlightRole,
    /// The identified model's run.
    pub identified: Vec<Sample>,
    /// The start model's run.
    pub start: Vec<Sample>,
    /// RMS of each against the measured angle (deg).
    pub rms: [f64; 2],
    /// Measured step metrics.
    pub measured_steps: Vec<StepMetrics>,
    /// Step metrics of each prediction.
    pub predicted_steps: [Vec<StepMetrics>; 2],
}

/// Everything the report's parts read.
struct Ctx<'a> {
    dir: PathBuf,
    id: &'a Identification,
    start: &'a RigModel,
    predictions: Vec<Prediction>,
}

/// Flies every flight's reference on the identified and the start model (flight `i` with
/// `gains[i]`).
pub fn predictions(
    id: &Identification,
    flights: &[&Flight],
    gains: &[Gains],
    structure: Structure,
    start: &RigModel,
) -> Result<Vec<Prediction>, ReportError> {
    let mut out = Vec::new();
    for (i, (f, tr)) in flights.iter().zip(&id.traces).enumerate() {
        let g = gains.get(i).copied().unwrap_or(Gains::PAPER_HARDWARE);
        let a = predict::fly(&id.model, f, g, structure)?;
        let b = predict::fly(start, f, g, structure)?;
        out.push(Prediction {
            name: f.name.clone(),
            role: tr.role,
            rms: [predict::rms_against(f, &a), predict::rms_against(f, &b)],
            measured_steps: predict::measured_steps(f),
            predicted_steps: [
                predict::predicted_steps(f, &a),
                predict::predicted_steps(f, &b),
            ],
            identified: a,
            start: b,
        });
    }
    Ok(out)
}

/// Writes the report into `dir` (created). `flights` are the fitted then the held-out flights
/// in the order of `id.traces`.
pub fn write(
    dir: &Path,
    id: &Identification,
    flights: &[&Flight],
    gains: &[Gains],
    structure: Structure,
    start: &RigModel,
) -> Result<(), ReportError> {
    std::fs::create_dir_all(dir).map_err(|source| ReportError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let ctx = Ctx {
        dir: dir.to_path_buf(),
        id,
        start,
        predictions: predictions(id, flights, gains, structure, start)?,
    };
    parameters_csv(&ctx)?;
    for (k, tr) in id.traces.iter().enumerate() {
        window_fit(&ctx, k, tr)?;
        closed_loop(&ctx, k, tr)?;
    }
    steps_csv(&ctx)?;
    report_md(&ctx)
}

fn file(ctx: &Ctx<'_>, name: &str) -> PathBuf {
    ctx.dir.join(name)
}

fn parameters_csv(ctx: &Ctx<'_>) -> Result<(), ReportError> {
    let mut s = String::from("name,value,se,unit,status,reason\n");
    for e in &ctx.id.estimates {
        let _ = writeln!(
            s,
            "{},{},{},{},{:?},\"{}\"",
            e.name,
            e.value,
            e.se.map_or(String::new(), |v| v.to_string()),
            e.unit,
            e.status,
            e.reason.replace('"', "'")
        );
    }
    let p = file(ctx, "parameters.csv");
    std::fs::write(&p, s).map_err(|source| ReportError::Io { path: p, source })
}

/// theta_K.csv/svg: the windowed fit of flight K and its residuals.
fn window_fit(ctx: &Ctx<'_>, k: usize, tr: &Trace) -> Result<(), ReportError> {
    let rows: Vec<[f64; 4]> = (0..tr.t.len())
        .map(|i| [tr.t[i], tr.theta[i], tr.fitted[i], tr.start[i]])
        .collect();
    write_table(
        &file(ctx, &format!("theta_{k}.csv")),
        &["t", "theta", "identified", "start"],
        rows.iter().map(|r| &r[..]),
    )?;
    let pts =
        |v: &[f64]| -> Vec<(f64, f64)> { tr.t.iter().copied().zip(v.iter().copied()).collect() };
    let res = |v: &[f64]| -> Vec<(f64, f64)> {
        tr.t.iter()
            .zip(v.iter().zip(&tr.theta))
            .map(|(t, (s, m))| (*t, s - m))
            .collect()
    };
    let lim = tr
        .fitted
        .iter()
        .zip(&tr.theta)
        .map(|(s, m)| (s - m).abs())
        .fold(0.0, f64::max)
        .max(0.05)
        * 4.0;
    plot::draw(
        &file(ctx, &format!("theta_{k}.svg")),
        &format!(
            "{} ({:?}): each {} s window from its fitted start",
            tr.name, tr.role, ctx.id.window_s
        ),
        &[
            Panel {
                title: "encoder angle".into(),
                x_label: "t (s)".into(),
                y_label: "theta (deg)".into(),
                series: vec![
                    Series {
                        name: "measured".into(),
                        points: pts(&tr.theta),
                    },
                    Series {
                        name: "identified model".into(),
                        points: pts(&tr.fitted),
                    },
                    Series {
                        name: format!("start model ({})", ctx.start.source),
                        points: pts(&tr.start),
                    },
                ],
                y_range: Some(span(&tr.theta)),
                ..Default::default()
            },
            Panel {
                title: "residual, simulated - measured".into(),
                x_label: "t (s)".into(),
                y_label: "deg".into(),
                series: vec![
                    Series {
                        name: "identified model".into(),
                        points: res(&tr.fitted),
                    },
                    Series {
                        name: "start model".into(),
                        points: res(&tr.start),
                    },
                ],
                y_range: Some((-lim, lim)),
                ..Default::default()
            },
        ],
    )
    .map_err(ReportError::Plot)
}

fn span(v: &[f64]) -> (f64, f64) {
    let (lo, hi) = v
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    let pad = ((hi - lo) * 0.25).max(1.0);
    (lo - pad, hi + pad)
}

/// prediction_K.csv/svg: flight K's reference flown in closed loop on each model.
fn closed_loop(ctx: &Ctx<'_>, k: usize, tr: &Trace) -> Result<(), ReportError> {
    let p = &ctx.predictions[k];
    let n = tr.t.len().min(p.identified.len()).min(p.start.len());
    let rows: Vec<[f64; 4]> = (0..n)
        .map(|i| {
            [
                tr.t[i],
                tr.theta[i],
                p.identified[i].theta,
                p.start[i].theta,
            ]
        })
        .collect();
    write_table(
        &file(ctx, &format!("prediction_{k}.csv")),
        &["t", "theta", "identified", "start"],
        rows.iter().map(|r| &r[..]),
    )?;
    let col = |c: usize| -> Vec<(f64, f64)> { rows.iter().map(|r| (r[0], r[c])).collect() };
    plot::draw(
        &file(ctx, &format!("prediction_{k}.svg")),
        &format!(
            "{} ({:?}): the flight predicted in closed loop",
            tr.name, tr.role
        ),
        &[Panel {
            title: format!(
                "RMS against the measured angle: identified {:.3} deg, start model {:.3} deg",
                p.rms[0], p.rms[1]
            ),
            x_label: "t (s)".into(),
            y_label: "theta (deg)".into(),
            series: vec![
                Series {
                    name: "measured".into(),
                    points: col(1),
                },
                Series {
                    name: "identified model".into(),
                    points: col(2),
                },
                Series {
                    name: "start model".into(),
                    points: col(3),
                },
            ],
            ..Default::default()
        }],
    )
    .map_err(ReportError::Plot)
}

fn steps_csv(ctx: &Ctx<'_>) -> Result<(), ReportError> {
    let mut s = String::from(
        "flight,t_step,from,to,overshoot_measured,overshoot_identified,overshoot_start,settling_measured,settling_identified,settling_start\n",
    );
    let st = |m: Option<&StepMetrics>| {
        m.and_then(|m| m.settling_time)
            .map_or(String::new(), |v| v.to_string())
    };
    let os = |m: Option<&StepMetrics>| m.map_or(String::new(), |m| m.overshoot_pct.to_string());
    for p in &ctx.predictions {
        for (i, m) in p.measured_steps.iter().enumerate() {
            let (a, b) = (p.predicted_steps[0].get(i), p.predicted_steps[1].get(i));
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{},{},{},{}",
                p.name,
                m.t_step,
                m.from,
                m.to,
                m.overshoot_pct,
                os(a),
                os(b),
                st(Some(m)),
                st(a),
                st(b)
            );
        }
    }
    let p = file(ctx, "steps.csv");
    std::fs::write(&p, s).map_err(|source| ReportError::Io { path: p, source })
}

fn report_md(ctx: &Ctx<'_>) -> Result<(), ReportError> {
    let id = ctx.id;
    let mut md = String::new();
    let _ = writeln!(md, "# Rig identification\n");
    let _ = writeln!(
        md,
        "{} flights at Ts = {} s, cut into {} windows of {} s; each window is simulated from its own fitted angle and rate (output error). Start model: {}.\n",
        id.flights.len(),
        id.ts,
        id.windows,
        id.window_s,
        ctx.start.source
    );
    let _ = writeln!(
        md,
        "## Parameters\n\n| parameter | value | std err | unit | status | why |\n|---|---|---|---|---|---|"
    );
    for e in &id.estimates {
        let _ = writeln!(
            md,
            "| {} | {:.6} | {} | {} | {:?} | {} |",
            e.name,
            e.value,
            e.se.map_or("".into(), |s| format!("{s:.3e}")),
            e.unit,
            e.status,
            e.reason
        );
    }
    if !id.correlations.is_empty() {
        let _ = writeln!(
            md,
            "\nCorrelations of the estimates (|r| >= 0.5): {}.\n",
            id.correlations
                .iter()
                .map(|c| format!("{} ~ {} {:+.3}", c.a, c.b, c.r))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let _ = writeln!(
        md,
        "\n## Flights\n\nRMS of simulated minus measured theta. *Windows*: the fit's criterion (theta_K.svg). *Closed loop*: the flight's reference flown on the model with its gains (prediction_K.svg).\n\n| flight | role | rows | windows: identified | explained | windows: start | closed loop: identified | closed loop: start |\n|---|---|---|---|---|---|---|---|"
    );
    for (f, p) in id.flights.iter().zip(&ctx.predictions) {
        let _ = writeln!(
            md,
            "| {} | {:?} | {} | {:.4} deg | {:.3} % | {:.4} deg | {:.3} deg | {:.3} deg |",
            f.name, f.role, f.n, f.rms, f.explained_pct, f.rms_start, p.rms[0], p.rms[1]
        );
    }
    let _ = writeln!(
        md,
        "\n## Steps: measured and predicted\n\n| flight | step | overshoot measured | identified | start | settling measured | identified | start |\n|---|---|---|---|---|---|---|---|"
    );
    let pct =
        |m: Option<&StepMetrics>| m.map_or("-".into(), |m| format!("{:.1} %", m.overshoot_pct));
    let set = |m: Option<&StepMetrics>| {
        m.and_then(|m| m.settling_time)
            .map_or("-".into(), |t| format!("{t:.2} s"))
    };
    for p in &ctx.predictions {
        for (i, m) in p.measured_steps.iter().enumerate() {
            let (a, b) = (p.predicted_steps[0].get(i), p.predicted_steps[1].get(i));
            let _ = writeln!(
                md,
                "| {} | {:+.1} -> {:+.1} at {:.2} s | {} | {} | {} | {} | {} | {} |",
                p.name,
                m.from,
                m.to,
                m.t_step,
                pct(Some(m)),
                pct(a),
                pct(b),
                set(Some(m)),
                set(a),
                set(b)
            );
        }
    }
    let _ = writeln!(md, "\n## Procedure\n");
    for l in &id.log {
        let _ = writeln!(md, "- {l}");
    }
    let p = file(ctx, "report.md");
    std::fs::write(&p, md).map_err(|source| ReportError::Io { path: p, source })
}
