//! `tworotor identify --log RUN [--log RUN ...] [--validate RUN ...] --out rig-model.toml
//! [--json] [--report DIR]`: the output-error fit of the rig model (`oe_fit`) to closed-loop
//! flights, read from the run CSV (`simulate --out`, `tworotor-client sequence --out`), the
//! server's recording (`serve --record`: the .mcap itself, or its `log export --csv`; only the
//! armed stretches are flights), and the report of `--report`.

use super::CliError;
use super::common::print_json;
use clap::Args;
use serde_json::json;
use std::path::{Path, PathBuf};
use tworotor_core::controller::{Gains, Structure};
use tworotor_core::flight::Flight;
use tworotor_core::oe_fit::{self, FitOptions, Identification, ParamStatus};

/// The options of the flight-log mode of `identify`.
#[derive(Debug, Args, Clone, Default)]
pub struct LogArgs {
    /// A flight log to fit (repeatable): a run CSV (t,theta_ref,theta,...,y_g,u,u_R,u_L), a
    /// `log export --csv` or an .mcap recording of `serve --record`.
    #[arg(long = "log", value_name = "RUN")]
    pub log: Vec<PathBuf>,
    /// A flight log held out (repeatable): a term is kept only if it lowers the error here.
    #[arg(long = "validate", value_name = "RUN", requires = "log")]
    pub validate: Vec<PathBuf>,
    /// Write the identified model here (rig-model.toml).
    #[arg(long, requires = "log")]
    pub out: Option<PathBuf>,
    /// Write the report (CSV, SVG and report.md) into this directory.
    #[arg(long, requires = "log")]
    pub report: Option<PathBuf>,
    /// Start model (its J, l, PWM range and saturation are kept); default Table 2.
    #[arg(long, value_name = "FILE", requires = "log")]
    pub start: Option<PathBuf>,
    /// Window length (s): each window is simulated from its own fitted angle and rate.
    #[arg(long, default_value_t = 5.0, requires = "log")]
    pub window: f64,
    /// Largest input delay tried (periods).
    #[arg(long, default_value_t = 3, requires = "log")]
    pub max_delay: u32,
    /// Keep a term only if |estimate| >= this many standard errors.
    #[arg(long, default_value_t = 2.0, requires = "log")]
    pub significance: f64,
    /// Effects to try, comma-separated (default all: viscous,pendulum,imbalance,coulomb,
    /// thrust_quadratic,thrust_cubic,dead_band,delay,gyro_bias); "none" fits the linear part.
    #[arg(long, requires = "log")]
    pub effects: Option<String>,
    /// Gains kd,kp,ki the flights were flown with, for the report's predicted steps: one for
    /// all, or one per flight in the order of --log then --validate; default the paper's.
    #[arg(long = "gains", value_name = "KD,KP,KI", requires = "report")]
    pub gains: Vec<String>,
    /// Controller structure the flights were flown with (report): pi-d or i-pd.
    #[arg(long, default_value = "pi-d", requires = "report")]
    pub structure: String,
}

/// The flights of one log file.
fn read_flights(path: &Path) -> Result<Vec<Flight>, CliError> {
    let bad = |e: &dyn std::fmt::Display| CliError::Identify(e.to_string());
    if path.extension().is_some_and(|e| e == "mcap") {
        let name = path.display().to_string();
        let (samples, _complete) = tworotor_server::record::read(path).map_err(CliError::File)?;
        let armed_code = tworotor_server::pb::SafetyState::Armed as i32;
        let all = Flight {
            name: name.clone(),
            t: samples.iter().map(|s| s.t_s).collect(),
            theta_ref: samples.iter().map(|s| s.theta_ref_deg).collect(),
            theta: samples.iter().map(|s| s.theta_deg).collect(),
            y_g: samples.iter().map(|s| s.y_g_dps).collect(),
            u_r: samples.iter().map(|s| s.u_r).collect(),
            u_l: samples.iter().map(|s| s.u_l).collect(),
            lines: (1..=samples.len()).collect(),
        };
        // A period with an unhealthy link is not a sample of the plant.
        let armed: Vec<bool> = samples
            .iter()
            .map(|s| s.safety == armed_code && s.rig_healthy)
            .collect();
        return all.armed_segments(&armed).map_err(|e| bad(&e));
    }
    let log = tworotor_io::flight::read(path).map_err(|e| bad(&e))?;
    log.flights().map_err(|e| bad(&e))
}

fn read_all(paths: &[PathBuf]) -> Result<Vec<Flight>, CliError> {
    let mut out = Vec::new();
    for p in paths {
        out.extend(read_flights(p)?);
    }
    Ok(out)
}

fn options(a: &LogArgs) -> Result<FitOptions, CliError> {
    let mut o = FitOptions {
        window_s: a.window,
        max_delay: a.max_delay,
        significance: a.significance,
        spread: tworotor_io::threads::spread,
        ..FitOptions::default()
    };
    if let Some(p) = &a.start {
        o.start = tworotor_io::rig_model::read(p).map_err(|e| CliError::File(e.to_string()))?;
    }
    if let Some(e) = &a.effects {
        o.effects = if e.trim() == "none" {
            Vec::new()
        } else {
            e.split(',').map(|s| s.trim().to_string()).collect()
        };
    }
    Ok(o)
}

/// Runs `identify --log ...`.
pub fn run(a: &LogArgs, json_out: bool) -> Result<(), CliError> {
    let opts = options(a)?;
    let gains: Vec<Gains> = a
        .gains
        .iter()
        .map(|g| Gains::parse_list(g))
        .collect::<Result<_, _>>()?;
    let structure = Structure::parse(&a.structure)?;
    let fit = read_all(&a.log)?;
    let held = read_all(&a.validate)?;
    let n_flights = fit.len() + held.len();
    if gains.len() > 1 && gains.len() != n_flights {
        return Err(CliError::Usage(format!(
            "--gains: {} given for {n_flights} flights: give one for all or one per flight",
            gains.len()
        )));
    }
    let id = oe_fit::identify(&fit, &held, &opts).map_err(|e| match e {
        oe_fit::FitError::Options(_) | oe_fit::FitError::Config(_) => {
            CliError::Usage(e.to_string())
        }
        e => CliError::Identify(e.to_string()),
    })?;
    if let Some(out) = &a.out {
        tworotor_io::rig_model::write(out, &id.model).map_err(|e| CliError::File(e.to_string()))?;
    }
    if let Some(dir) = &a.report {
        let flights: Vec<&Flight> = fit.iter().chain(&held).collect();
        let per: Vec<Gains> = (0..n_flights)
            .map(|i| {
                gains
                    .get(i)
                    .or(gains.first())
                    .copied()
                    .unwrap_or(Gains::PAPER_HARDWARE)
            })
            .collect();
        tworotor_report::identify::write(dir, &id, &flights, &per, structure, &opts.start)
            .map_err(CliError::from)?;
    }
    if json_out {
        print_json(&json!({
            "model": id.model,
            "out": a.out.as_ref().map(|p| p.display().to_string()),
            "parameters": id.estimates,
            "correlations": id.correlations,
            "flights": id.flights,
            "starts": id.starts,
            "delays": id.delays,
            "log": id.log,
            "ts": id.ts,
            "window_s": id.window_s,
            "windows": id.windows,
            "simulations": id.simulations,
        }));
    } else {
        print_text(&id, a.out.as_deref());
    }
    Ok(())
}

fn print_text(id: &Identification, out: Option<&Path>) {
    say!(
        "{} flights, {} windows of {} s at Ts = {} s",
        id.flights.len(),
        id.windows,
        id.window_s,
        id.ts
    );
    say!(
        "{:<17} {:>14} {:>11}  {:<10} {}",
        "parameter",
        "value",
        "std err",
        "unit",
        ""
    );
    for e in &id.estimates {
        let se = e.se.map_or(String::new(), |s| format!("{s:.3e}"));
        let what = match e.status {
            ParamStatus::Identified => "identified".to_string(),
            ParamStatus::Dropped => format!("dropped: {}", e.reason),
            ParamStatus::NotIdentifiable => format!("not identifiable: {}", e.reason),
            ParamStatus::Given => format!("given: {}", e.reason),
        };
        say!(
            "{:<17} {:>14.6} {:>11}  {:<10} {what}",
            e.name,
            e.value,
            se,
            e.unit
        );
    }
    if !id.correlations.is_empty() {
        say!("correlations (|r| >= 0.5):");
        for c in &id.correlations {
            say!("  {} ~ {}: {:+.3}", c.a, c.b, c.r);
        }
    }
    say!(
        "{:<28} {:>8} {:>6} {:>10} {:>10} {:>12}",
        "flight",
        "role",
        "rows",
        "rms deg",
        "explained",
        "start rms"
    );
    for f in &id.flights {
        say!(
            "{:<28} {:>8} {:>6} {:>10.4} {:>9.3}% {:>12.4}",
            f.name,
            format!("{:?}", f.role).to_lowercase(),
            f.n,
            f.rms,
            f.explained_pct,
            f.rms_start
        );
    }
    for l in &id.log {
        say!("- {l}");
    }
    if let Some(p) = out {
        say!("wrote {}", p.display());
    }
}
