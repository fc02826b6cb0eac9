//! `tworotor rig-sidecar` (hidden): the USB cable of an emulated RP2040, run by
//! firmware/rp2040/sim (see `tworotor_rig::sidecar`); not a command for people.

use super::CliError;
use clap::Args;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct SidecarArgs {
    /// Create this symlink to the pseudo-terminal (the device the host opens).
    #[arg(long)]
    pub link: PathBuf,
}

#[cfg(unix)]
pub fn run(a: &SidecarArgs) -> Result<(), CliError> {
    tworotor_rig::sidecar::run(&a.link).map_err(CliError::Link)
}

/// The emulated RP2040's USB port is a pseudo-terminal, which this platform does not have.
#[cfg(not(unix))]
pub fn run(a: &SidecarArgs) -> Result<(), CliError> {
    Err(CliError::Link(format!(
        "rig-sidecar --link {}: the emulated RP2040's port is a pseudo-terminal, which this platform does not have",
        a.link.display()
    )))
}
