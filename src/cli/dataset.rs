//! `tworotor dataset`: a synthetic hand-shake sensor log (rotors off, the bar moved by hand).

use super::CliError;
use super::common::SensorArgs;
use clap::Args;
use std::path::PathBuf;
use tworotor_core::TS_PAPER;
use tworotor_core::control::LawConfig;
use tworotor_core::scenario::{HandMotion, Scenario};
use tworotor_core::sim::{SimConfig, simulate};

#[derive(Debug, Args)]
pub struct DatasetArgs {
    /// Scenario: handshake (rotors off, bar moved by hand).
    #[arg(long, default_value = "handshake")]
    scenario: String,
    /// Noise and motion seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Duration (s).
    #[arg(long, default_value_t = 30.0)]
    duration: f64,
    /// RMS angle of the hand motion (deg).
    #[arg(long, default_value_t = 20.0)]
    rms: f64,
    /// Sample period (s).
    #[arg(long, default_value_t = TS_PAPER)]
    ts: f64,
    #[command(flatten)]
    sensors: SensorArgs,
    /// Output CSV (t,theta,y_a,y_g).
    #[arg(long)]
    out: PathBuf,
}

pub fn run(a: &DatasetArgs) -> Result<(), CliError> {
    if a.scenario != "handshake" {
        return Err(CliError::Usage(format!(
            "dataset --scenario '{}': only handshake is a dataset (use simulate for closed-loop runs)",
            a.scenario
        )));
    }
    tworotor_core::check(
        "rms",
        a.rms,
        |v| v > 0.0 && v <= 80.0,
        "must be in (0, 80] deg",
    )?;
    let cfg = SimConfig {
        sensors: a.sensors.params(),
        law: LawConfig {
            ts: a.ts,
            ..Default::default()
        },
        scenario: Scenario::Handshake(HandMotion::new(a.seed, a.rms)),
        duration: Some(a.duration),
        seed: a.seed,
        ..Default::default()
    };
    let s = simulate(&cfg)?;
    tworotor_io::csv::write_sensor_log(&a.out, &s)?;
    Ok(())
}
