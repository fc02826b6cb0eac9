//! `tworotor calibrate`: standstill calibration straight over the serial link (no server).

use super::CliError;
use clap::Args;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use tworotor_rig::calib::{Calibration, Standstill};
use tworotor_rig::link_endpoint::Endpoint;
use tworotor_rig::serial::{SerialConfig, SerialRig};
use tworotor_rig::{Rig, RigError};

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
    /// Watchdog deadline each PWM frame carries (ms); must exceed two periods and the reply
    /// timeout.
    #[arg(long, default_value_t = 100)]
    pub watchdog_ms: u16,
}

/// Standstill calibration straight over the link (no server): motors off, raw frames averaged.
pub fn run(a: &CalibrateArgs) -> Result<(), CliError> {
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
    let cfg = SerialConfig::new(tworotor_core::TS_PAPER, a.watchdog_ms, a.reply_timeout_ms)
        .map_err(usage)?;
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
