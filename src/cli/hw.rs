//! The hardware subcommands: `firmware-emulator` and `calibrate`.

use super::CliError;
use clap::Args;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use tworotor_rig::calib::{Calibration, Standstill};
use tworotor_rig::emulator::{Emulator, EmulatorConfig, Fault};
use tworotor_rig::link_endpoint::Endpoint;
use tworotor_rig::serial::{LinkConfig, SerialRig};
use tworotor_rig::{Rig, RigError};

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
pub fn run_emulator(a: &EmulatorArgs) -> Result<(), CliError> {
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

#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// The rig's link: its serial device (/dev/ttyACM0, COM3), an emulator's link, or
    /// tcp:HOST:PORT.
    #[arg(long, value_parser = Endpoint::parse)]
    pub device: Endpoint,
    /// Calibration file to start from and (with --write) to update.
    #[arg(long)]
    pub calibration: PathBuf,
    /// Averaging time at standstill (s).
    #[arg(long, default_value_t = 2.0)]
    pub seconds: f64,
    /// Write the new offsets back to the calibration file.
    #[arg(long)]
    pub write: bool,
    /// Create the calibration file from the nominal one if it does not exist.
    #[arg(long)]
    pub init: bool,
    /// The bar is held level during the calibration: also set the encoder offset, so that this
    /// position reads theta = 0 (without it, the encoder's offset is kept).
    #[arg(long)]
    pub level: bool,
    /// How long to wait for the MCU's answer to each PWM frame (ms, 1 to 10000; raise it for a
    /// slow link such as the QEMU board on a loaded host).
    #[arg(long, default_value_t = 50)]
    pub reply_timeout_ms: u64,
    /// Watchdog deadline each PWM frame carries (ms); must exceed the reply timeout.
    #[arg(long, default_value_t = 100)]
    pub watchdog_ms: u16,
}

/// Standstill calibration straight over the link (no server): motors off, raw frames averaged.
pub fn run_calibrate(a: &CalibrateArgs) -> Result<(), CliError> {
    let usage = CliError::Usage;
    if !(a.seconds.is_finite() && (0.25..=60.0).contains(&a.seconds)) {
        return Err(usage(format!(
            "--seconds {}: must be in [0.25, 60]",
            a.seconds
        )));
    }
    let old = if a.init && !a.calibration.exists() {
        Calibration::default()
    } else {
        Calibration::load(&a.calibration).map_err(|e| CliError::File(e.to_string()))?
    };
    if !(1..=10_000).contains(&a.reply_timeout_ms) {
        return Err(usage(format!(
            "--reply-timeout-ms {}: must be in [1, 10000]",
            a.reply_timeout_ms
        )));
    }
    let cfg = LinkConfig {
        reply_timeout: Duration::from_millis(a.reply_timeout_ms),
        watchdog_ms: a.watchdog_ms,
        ..LinkConfig::default()
    };
    let link_err = |e: RigError| CliError::Link(e.to_string());
    let mut rig = SerialRig::open(&a.device, old, cfg, Duration::from_secs(3)).map_err(link_err)?;
    let mut run = Standstill::new((a.seconds / cfg.ts).ceil() as usize);
    if a.level {
        run = run.level_encoder();
    }
    let period = Duration::from_secs_f64(cfg.ts);
    let mut next = Instant::now();
    while !run.done() {
        rig.read().map_err(link_err)?;
        run.push(rig.diagnostics().raw);
        rig.command(rig.safe_pwm(), rig.safe_pwm())
            .map_err(link_err)?;
        next += period;
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    let new = run
        .finish(&old)
        .map_err(|e| CliError::Link(e.to_string()))?;
    say!(
        "calibrated from {} frames: gyro offset {:.2} -> {:.2} counts, accelerometer offset x {:.2} -> {:.2}, z {:.2} -> {:.2}, encoder offset {:.2} -> {:.2}",
        run.len(),
        old.gyro.offset,
        new.gyro.offset,
        old.accelerometer.offset_x,
        new.accelerometer.offset_x,
        old.accelerometer.offset_z,
        new.accelerometer.offset_z,
        old.encoder.offset,
        new.encoder.offset
    );
    if a.write {
        new.save(&a.calibration)
            .map_err(|e| CliError::File(e.to_string()))?;
        say!("wrote {}", a.calibration.display());
    }
    Ok(())
}
