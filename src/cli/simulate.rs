//! `tworotor simulate`: the closed loop of the core (`SimOptions`, which the Python module's
//! `simulate` builds too), its run CSV and step metrics.

use super::CliError;
use super::common::{FilterArgs, SensorArgs, print_json};
use clap::Args;
use std::path::PathBuf;
use tworotor_core::TS_PAPER;
use tworotor_core::controller::{Gains, Structure};
use tworotor_core::sim::{RunSummary, SimOptions, simulate};

#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// Scenario: paper-steps, step:X or handshake.
    #[arg(long, default_value = "paper-steps")]
    scenario: String,
    #[command(flatten)]
    filter: FilterArgs,
    /// Gains kd,kp,ki (D on the gyro, P, I); default the paper's hardware gains 0.86,0.38,0.3.
    #[arg(long, value_name = "KD,KP,KI")]
    gains: Option<String>,
    /// Controller structure: pi-d (the paper's Fig. 4) or i-pd.
    #[arg(long, default_value = "pi-d")]
    structure: String,
    /// Switch on the plant's nonlinear effects (saturation, dead band, friction, pendulum).
    #[arg(long, conflicts_with = "model")]
    nonlinear: bool,
    #[command(flatten)]
    model: super::model::ModelArg,
    #[command(flatten)]
    sensors: SensorArgs,
    /// Controller period (s).
    #[arg(long, default_value_t = TS_PAPER)]
    ts: f64,
    /// Duration (s); default the scenario's.
    #[arg(long)]
    duration: Option<f64>,
    /// Noise seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output CSV (t,theta_ref,theta,theta_hat,y_a,y_g,u,u_R,u_L).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the step metrics as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(a: &SimulateArgs) -> Result<(), CliError> {
    let opts = SimOptions {
        scenario: a.scenario.clone(),
        filter: a.filter.config()?,
        gains: a
            .gains
            .as_deref()
            .map(Gains::parse_list)
            .transpose()?
            .unwrap_or_default(),
        structure: Structure::parse(&a.structure)?,
        nonlinear: a.nonlinear,
        model: a.model.load()?,
        sensors: a.sensors.params(),
        ts: a.ts,
        duration: a.duration,
        seed: a.seed,
    };
    let cfg = opts.config()?;
    let s = simulate(&cfg)?;
    if let Some(out) = &a.out {
        tworotor_io::csv::write_run(out, &s)?;
    }
    let summary = RunSummary::of(&cfg, &s);
    if a.json {
        print_json(&summary);
        return Ok(());
    }
    say!(
        "{} samples at Ts = {} s, max |u| = {:.3}",
        summary.n,
        a.ts,
        summary.max_abs_u
    );
    for m in &summary.steps {
        say!(
            "step {:+.1} -> {:+.1} at {:.2} s: overshoot {:.2} %, settling {} s, ess {:.3}",
            m.from,
            m.to,
            m.t_step,
            m.overshoot_pct,
            m.settling_time.map_or("-".into(), |t| format!("{t:.3}")),
            m.steady_state_error
        );
    }
    Ok(())
}
