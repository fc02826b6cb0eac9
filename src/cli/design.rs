//! `tworotor design`: CRA gains for alpha_1 (or `--tau`), or the analysis of given gains.

use super::CliError;
use super::common::print_json;
use clap::Args;
use serde_json::json;
use tworotor_core::controller::Gains;
use tworotor_core::cra::{self, Mode};
use tworotor_core::plant::RigParams;

#[derive(Debug, Args)]
pub struct DesignArgs {
    /// First characteristic ratio alpha_1 (the paper chose 2.6).
    #[arg(long, default_value_t = 2.6)]
    alpha1: f64,
    /// Impose this generalized time constant tau (s) instead of alpha_3.
    #[arg(long)]
    tau: Option<f64>,
    /// Analyse these gains kd,kp,ki instead of designing.
    #[arg(long, value_name = "KD,KP,KI")]
    analyze: Option<String>,
    #[command(flatten)]
    model: super::model::ModelArg,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(a: &DesignArgs) -> Result<(), CliError> {
    let rig_model = a.model.load()?;
    let rig = rig_model
        .as_ref()
        .map_or_else(RigParams::default, |m| m.linear_part().rig_params());
    let mut model_lines = Vec::new();
    let (analysis, extra) = if let Some(g) = &a.analyze {
        (cra::analyze(&rig, &Gains::parse_list(g)?), json!({}))
    } else if let (Some(m), Some(file)) = (&rig_model, &a.model.model) {
        let mode = a.tau.map_or(Mode::Ratios, Mode::Tau);
        let md = tworotor_core::model_design::design(m, a.alpha1, mode)?;
        let d = &md.design;
        let mut extra = json!({ "alpha1": d.alpha1, "mode": d.mode, "targets": d.targets });
        if let (Some(o), Some(e)) = (
            extra.as_object_mut(),
            super::model::design_extra(file, &md).as_object(),
        ) {
            o.extend(e.clone());
        }
        model_lines = super::model::design_text(file, &md);
        (md.design.analysis, extra)
    } else {
        let mode = a.tau.map_or(Mode::Ratios, Mode::Tau);
        let d = cra::design(&rig, a.alpha1, mode)?;
        let extra = json!({ "alpha1": d.alpha1, "mode": d.mode, "targets": d.targets });
        (d.analysis, extra)
    };
    if a.json {
        // The Python module's `design`/`analyze` dicts are the same `AnalysisSummary`.
        let mut v = serde_json::to_value(cra::AnalysisSummary::from(&analysis)).unwrap_or_default();
        if let (Some(o), Some(e)) = (v.as_object_mut(), extra.as_object()) {
            o.extend(e.clone());
        }
        print_json(&v);
    } else {
        print_text(&analysis);
        for l in model_lines {
            say!("{l}");
        }
    }
    Ok(())
}

fn print_text(analysis: &cra::Analysis) {
    let g = &analysis.gains;
    say!(
        "gains      kd = {:.6}  kp = {:.6}  ki = {:.6}",
        g.kd,
        g.kp,
        g.ki
    );
    say!("tau        {:.6} s", analysis.tau);
    let al: Vec<String> = analysis.alphas.iter().map(|x| format!("{x:.4}")).collect();
    say!("alphas     {}", al.join(", "));
    for p in &analysis.poles {
        say!("pole       {:+.5} {:+.5}j", p[0], p[1]);
    }
    say!("stable     {}", analysis.stable);
    for (s, m) in analysis.predicted() {
        if let Some(m) = m {
            say!(
                "{:10} overshoot {:.2} %, settling {} s",
                s.name(),
                m.overshoot_pct,
                m.settling_time.map_or("-".into(), |t| format!("{t:.3}"))
            );
        }
    }
}
