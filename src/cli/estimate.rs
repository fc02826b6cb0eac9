//! `tworotor estimate`: an estimator over a sensor log, scored against its encoder column.

use super::CliError;
use super::common::{FilterArgs, print_json};
use clap::Args;
use serde_json::json;
use std::path::PathBuf;
use tworotor_core::estimator::run_log;
use tworotor_core::metrics::{performance_index, rms};
use tworotor_io::csv;

#[derive(Debug, Args)]
pub struct EstimateArgs {
    /// Input CSV with header t,theta,y_a,y_g.
    #[arg(long)]
    input: PathBuf,
    #[command(flatten)]
    filter: FilterArgs,
    /// Sample period (s); default: the mean step of the t column.
    #[arg(long)]
    ts: Option<f64>,
    /// Write t,theta,y_a,y_g,theta_hat,bias_hat here.
    #[arg(long)]
    output: Option<PathBuf>,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(a: &EstimateArgs) -> Result<(), CliError> {
    let cfg = a.filter.config()?;
    let log = csv::read_sensor_log(&a.input)?;
    let ts = match a.ts {
        Some(t) => t,
        None => log.mean_period().ok_or_else(|| {
            CliError::Usage(format!(
                "{}: one sample is not enough to infer Ts; give --ts",
                a.input.display()
            ))
        })?,
    };
    // A Ts inferred from the file that the filter refuses is the file's problem, not usage.
    let mut f = cfg.build(ts).map_err(|e| match a.ts {
        Some(_) => CliError::Config(e),
        None => CliError::File(format!(
            "{}: its mean sample period {ts} s: {e}",
            a.input.display()
        )),
    })?;
    let est = run_log(&mut f, &log.y_a, &log.y_g);
    let th: Vec<f64> = est.iter().map(|e| e.theta).collect();
    let p = performance_index(&th, &log.theta);
    let r = rms(&th, &log.theta);
    if let Some(out) = &a.output {
        let rows: Vec<[f64; 6]> = (0..log.len())
            .map(|i| {
                [
                    log.t[i],
                    log.theta[i],
                    log.y_a[i],
                    log.y_g[i],
                    th[i],
                    est[i].bias,
                ]
            })
            .collect();
        csv::write_table(
            out,
            &["t", "theta", "y_a", "y_g", "theta_hat", "bias_hat"],
            rows.iter().map(|r| &r[..]),
        )?;
    }
    if a.json {
        print_json(&json!({
            "P": p, "rms": r, "n": log.len(), "filter": cfg.kind.name(), "ts": ts,
            "params": cfg.params, "q_bias": cfg.params.q_bias(),
        }));
    } else {
        say!(
            "{}: n = {}, P = {p:.3} deg^2, rms = {r:.4} deg",
            cfg.kind.name(),
            log.len()
        );
    }
    Ok(())
}
