//! `tworotor firmware-emulator`: the firmware core on a pseudo-terminal or a TCP port with the
//! core's plant behind it and fault injection (`tworotor_rig::emulator`), its events as JSON
//! lines until a stop request (`signals`).

use super::CliError;
use clap::Args;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use tworotor_rig::calib::Calibration;
use tworotor_rig::emulator::{Emulator, EmulatorConfig, Fault};
use tworotor_rig::link_endpoint::Endpoint;

#[derive(Debug, Args)]
pub struct EmulatorArgs {
    /// The link the host opens: PATH, a symlink to the emulator's pseudo-terminal (Unix), or
    /// tcp:HOST:PORT, a TCP listener (every platform; port 0 picks a free one, named in the
    /// first event).
    #[arg(long, value_parser = Endpoint::parse)]
    pub link: Endpoint,
    /// Plant period per PWM frame (s).
    #[arg(long, default_value_t = tworotor_core::TS_PAPER)]
    pub ts: f64,
    /// Noise seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The emulated hardware's true constants (TOML calibration format); default: nominal.
    #[arg(long)]
    pub hardware: Option<PathBuf>,
    /// Fault command file: append lines such as `corrupt 3`, `drop 2`, `lose 1`, `delay 40`,
    /// `silence 500`, `disconnect 300`, `stuck gyro`, `unstick`.
    #[arg(long)]
    pub control: Option<PathBuf>,
    /// Scheduled fault COMMAND@SECONDS (repeatable), e.g. --inject 'silence 500@3.0'.
    #[arg(long = "inject", value_name = "COMMAND@SECONDS")]
    pub inject: Vec<String>,
    /// Stop after this many seconds (default: run until Ctrl-C, SIGTERM on Unix, or Ctrl-Break
    /// or the console closing on Windows).
    #[arg(long)]
    pub duration: Option<f64>,
}

/// Runs the emulator, printing its events as JSON lines on stdout.
pub fn run(a: &EmulatorArgs) -> Result<(), CliError> {
    let usage = CliError::Usage;
    let hardware = match &a.hardware {
        Some(p) => Calibration::load(p).map_err(|e| CliError::File(e.to_string()))?,
        None => Calibration::default(),
    };
    let schedule = a
        .inject
        .iter()
        .map(|s| Fault::parse_scheduled(s))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| usage(format!("--inject: {e}")))?;
    if let Some(d) = a.duration
        && !(d.is_finite() && d > 0.0)
    {
        return Err(usage(format!(
            "--duration {d}: must be a positive number of seconds"
        )));
    }
    let emu = Emulator::start(EmulatorConfig {
        link: a.link.clone(),
        ts: a.ts,
        seed: a.seed,
        hardware,
        schedule,
        control: a.control.clone(),
        ..Default::default()
    })
    .map_err(CliError::Link)?;
    // Events carry the wall clock too, so another process can time them against its own.
    let wall0 = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64() * 1e3)
        - emu.elapsed().as_secs_f64() * 1e3;
    let t_end = a
        .duration
        .map(|d| Instant::now() + Duration::from_secs_f64(d));
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| CliError::Link(format!("cannot start the signal watcher: {e}")))?;
    let stopped = rt.block_on(async {
        let stop = super::signals::stop_requested();
        tokio::pin!(stop);
        let mut shown = 0;
        loop {
            let ev = emu.events();
            for e in &ev[shown..] {
                say!(
                    "{}",
                    serde_json::json!({
                        "t_ms": e.t.as_secs_f64() * 1e3,
                        "unix_ms": wall0 + e.t.as_secs_f64() * 1e3,
                        "event": e.what
                    })
                );
            }
            shown = ev.len();
            if t_end.is_some_and(|t| Instant::now() >= t) {
                return Ok(());
            }
            tokio::select! {
                r = &mut stop => return r.map(|_| ()),
                () = tokio::time::sleep(Duration::from_millis(10)) => {}
            }
        }
    });
    emu.stop();
    stopped.map_err(CliError::Link)?;
    say!("{}", serde_json::json!({"event": "stopped"}));
    Ok(())
}
