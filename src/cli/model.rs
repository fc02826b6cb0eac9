//! `--model FILE` (a `rig-model.toml`): the one option `simulate`, `design` and `serve` share
//! to run on a rig model instead of Table 2, what `design` prints about the model, and
//! `tworotor model fmu-params`, the model as the plant FMU's start values.

use super::CliError;
use super::common::print_json;
use clap::{Args, Subcommand};
use serde_json::json;
use std::path::PathBuf;
use tworotor_core::model_design::ModelDesign;
use tworotor_core::rig_model::RigModel;

/// The rig model option.
#[derive(Debug, Args, Clone, Default)]
pub struct ModelArg {
    /// Rig model file (rig-model.toml, as `identify --log --out` writes it); default Table 2.
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
}

impl ModelArg {
    /// The model, if the option was given. A file that cannot be read or is not a valid model
    /// fails the job, naming the file and the key.
    pub fn load(&self) -> Result<Option<RigModel>, CliError> {
        self.model
            .as_ref()
            .map(|p| tworotor_io::rig_model::read(p).map_err(|e| CliError::File(e.to_string())))
            .transpose()
    }
}

/// The JSON fields `design --model` adds: the model's source and the nonlinear terms' shift.
pub fn design_extra(file: &std::path::Path, d: &ModelDesign) -> serde_json::Value {
    json!({ "model": file.display().to_string(), "nonlinear": d.nonlinear })
}

/// The text lines `design --model` adds.
pub fn design_text(file: &std::path::Path, d: &ModelDesign) -> Vec<String> {
    let mut out = vec![format!(
        "model      {} (gains for its linear part)",
        file.display()
    )];
    if d.nonlinear.is_empty() {
        out.push("nonlinear  none: the model is linear".into());
    }
    for s in &d.nonlinear {
        out.push(format!(
            "nonlinear  {}: {:.0} deg step overshoots {:.2} % on the model, {:.2} % on its linear part ({:+.2} points)",
            s.structure,
            tworotor_core::model_design::STEP_DEG,
            s.model_pct,
            s.linear_pct,
            s.shift_pts
        ));
    }
    out
}

/// `tworotor model ...`.
#[derive(Debug, Subcommand)]
pub enum ModelCmd {
    /// Print the model as the plant FMU's parameters: one `plant.NAME=VALUE` per line, as
    /// `tworotor cosim --set` takes them (or a JSON object of start values for fmpy's
    /// `simulate_fmu(start_values=...)` with --json).
    FmuParams(FmuParamsArgs),
}

/// Arguments of `model fmu-params`.
#[derive(Debug, Args)]
pub struct FmuParamsArgs {
    /// The rig model file.
    pub model: PathBuf,
    /// Instance name to prefix (`plant.a=...`); empty for bare names.
    #[arg(long, default_value = "plant")]
    pub instance: String,
    /// Print one JSON object {name: value} instead.
    #[arg(long)]
    pub json: bool,
}

/// The plant FMU's parameter values for a model, by the FMU's variable names.
pub fn fmu_params(m: &RigModel) -> Vec<(&'static str, f64)> {
    let p = m.rig_params();
    vec![
        ("a", p.a),
        ("b", p.b),
        ("l", p.l),
        ("J", p.j),
        ("u_nom", p.u_nom),
        ("saturation", f64::from(u8::from(p.saturation))),
        ("pwm_min", p.pwm_min),
        ("pwm_max", p.pwm_max),
        ("dead_band", p.dead_band),
        ("viscous", p.viscous),
        ("coulomb", p.coulomb),
        ("pendulum", p.pendulum),
        ("imbalance", p.imbalance),
        ("thrust_quadratic", p.thrust_quadratic),
        ("thrust_cubic", p.thrust_cubic),
        ("delay", f64::from(p.delay)),
        ("gyro_bias", m.gyro_bias),
    ]
}

/// Runs `tworotor model ...`.
pub fn run(cmd: &ModelCmd) -> Result<(), CliError> {
    match cmd {
        ModelCmd::FmuParams(a) => {
            let m = ModelArg {
                model: Some(a.model.clone()),
            }
            .load()?
            .unwrap_or_default();
            let params = fmu_params(&m);
            if a.json {
                let o: serde_json::Map<String, serde_json::Value> = params
                    .iter()
                    .map(|(k, v)| {
                        let v = match *k {
                            "saturation" => json!(*v != 0.0),
                            "delay" => json!(*v as u64),
                            _ => json!(v),
                        };
                        (k.to_string(), v)
                    })
                    .collect();
                print_json(&serde_json::Value::Object(o));
            } else {
                let pre = if a.instance.is_empty() {
                    String::new()
                } else {
                    format!("{}.", a.instance)
                };
                for (k, v) in params {
                    let v = match k {
                        "saturation" => (v != 0.0).to_string(),
                        "delay" => format!("{}", v as u64),
                        _ => format!("{v:?}"),
                    };
                    say!("{pre}{k}={v}");
                }
            }
            Ok(())
        }
    }
}
