//! The `tworotor` command line: one file per subcommand, each holding its arguments and a short
//! `run` that calls the library crates; this file is the table of subcommands and `main`.
//!
//! Every error is one line on stderr naming the problem, and a non-zero exit decided by one
//! [`CliError::exit_code`] from the error's type (`error.rs`): 2 for bad usage, 1 for a failed
//! job.

use clap::{Parser, Subcommand};

/// Prints a line to stdout; a closed pipe (`| head`) is not an error worth a panic.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout().lock(), $($arg)*);
    }};
}

// After `say!`, which they use.
mod calibrate;
mod common;
mod cosim;
mod dataset;
mod design;
mod error;
mod estimate;
mod firmware_emulator;
mod identify;
mod identify_logs;
mod log_export;
mod model;
mod reproduce;
mod serve;
mod serve_access;
mod sidecar;
mod signals;
mod simulate;
mod user;

pub use error::CliError;

#[derive(Debug, Parser)]
#[command(
    name = "tworotor",
    version,
    about = "Attitude estimation and control of the two-rotor 1-DOF rig (Suh et al. 2005)"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Design PID gains by characteristic ratio assignment and analyse the loop.
    #[command(allow_negative_numbers = true)]
    Design(design::DesignArgs),
    /// Run an estimator over a sensor log (CSV t,theta,y_a,y_g) and score it against theta.
    #[command(allow_negative_numbers = true)]
    Estimate(estimate::EstimateArgs),
    /// Write a synthetic sensor log.
    #[command(allow_negative_numbers = true)]
    Dataset(dataset::DatasetArgs),
    /// Simulate the closed loop (plant, sensors, estimator, controller at Ts).
    #[command(allow_negative_numbers = true)]
    Simulate(simulate::SimulateArgs),
    /// Fit the motor model's a and b to a thrust test (--input CSV t_s,pwm_r,pwm_l,theta_deg,
    /// y_g_dps[,thrust_r,thrust_l]) with J and l known; or, with --log, the whole rig model to
    /// closed-loop flights (output error), written as rig-model.toml.
    #[command(allow_negative_numbers = true)]
    Identify(identify::IdentifyArgs),
    /// Rig model files: `model fmu-params FILE` prints the plant FMU's parameters for one.
    #[command(subcommand)]
    Model(model::ModelCmd),
    /// Regenerate the paper's figures and tables with report.md into a directory.
    Reproduce(reproduce::ReproduceArgs),
    /// Run the gRPC control service on a rig (default: the built-in simulated rig).
    Serve(serve::ServeArgs),
    /// Co-simulate FMUs with the native master: --controller C.fmu --plant P.fmu, or SYSTEM.ssp.
    #[command(allow_negative_numbers = true)]
    Cosim(cosim::CosimArgs),
    /// Recorded logs.
    #[command(subcommand)]
    Log(LogCommand),
    /// Emulate the rig's MCU firmware on a pseudo-terminal or a TCP port
    /// (docs/hardware-protocol.md), with the core's plant behind it and fault injection.
    FirmwareEmulator(firmware_emulator::EmulatorArgs),
    /// Standstill calibration of the hardware rig over its serial link.
    Calibrate(calibrate::CalibrateArgs),
    /// The USB cable of an emulated RP2040 (run by firmware/rp2040/sim).
    #[command(hide = true)]
    RigSidecar(sidecar::SidecarArgs),
    /// The users file of `serve --users`: add (prints a new token once), remove, list.
    #[command(subcommand)]
    User(user::UserCmd),
}

#[derive(Debug, Subcommand)]
enum LogCommand {
    /// Convert an MCAP recording to CSV and its audit trail to JSON Lines (a file cut short by
    /// a crash is read up to its last flushed chunk).
    Export(log_export::ExportArgs),
}

/// Runs the CLI on the process arguments and returns the exit code.
pub fn main() -> i32 {
    // FMU log messages and warnings go to stderr through tracing (RUST_LOG to change the level).
    let _ = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
                // The audit trail and users-file reloads are info lines worth seeing.
                tracing_subscriber::EnvFilter::new("warn,tworotor::audit=info,tworotor::users=info")
            }),
        )
        .with_writer(std::io::stderr)
        // Colour only for a terminal: the audit lines often go to a file or a journal.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) if !e.use_stderr() => {
            // --help and --version
            let _ = e.print();
            return 0;
        }
        Err(e) => {
            // One line: clap's first line ("error: ...") without the usage block.
            let text = e.to_string();
            let first = text.lines().next().unwrap_or("bad arguments");
            eprintln!("tworotor: {first} (see --help)");
            return 2;
        }
    };
    let r = match &cli.cmd {
        Command::Design(a) => design::run(a),
        Command::Estimate(a) => estimate::run(a),
        Command::Dataset(a) => dataset::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Identify(a) => identify::run(a),
        Command::Model(c) => model::run(c),
        Command::Reproduce(a) => reproduce::run(a),
        Command::Serve(a) => serve::run(a),
        Command::Cosim(a) => cosim::run(a),
        Command::Log(LogCommand::Export(a)) => log_export::run(a),
        Command::FirmwareEmulator(a) => firmware_emulator::run(a),
        Command::Calibrate(a) => calibrate::run(a),
        Command::RigSidecar(a) => sidecar::run(a),
        Command::User(c) => user::run(c),
    };
    match r {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("tworotor: error: {e}");
            e.exit_code()
        }
    }
}
