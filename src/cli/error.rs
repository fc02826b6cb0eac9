//! [`CliError`]: a failed command as a typed variant, and its exit code from one table (2 for
//! bad usage, 1 for a failed job; `tests/cli.rs` lists them).

use tworotor_core::ConfigError;
use tworotor_io::csv::CsvError;

/// A failed command.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    #[error("{0}")]
    Config(#[from] ConfigError),
    #[error("{0}")]
    Csv(#[from] CsvError),
    #[error("{0}")]
    Report(#[from] tworotor_report::ReportError),
    #[error("{0}")]
    Usage(String),
    /// A record that cannot be identified (the message names the file and, where there is
    /// one, the line).
    #[error("{0}")]
    Identify(String),
    /// The rig's link (serial device or emulator) failed.
    #[error("{0}")]
    Link(String),
    /// A file could not be read or written (the message names it).
    #[error("{0}")]
    File(String),
    /// The service could not start (bind, rig), run or shut down.
    #[error("{0}")]
    Serve(String),
    /// A co-simulation failed: an FMU or SSP that cannot be loaded, an FMU call that failed, the
    /// CSV that cannot be written. (Its bad arguments are `Usage`.)
    #[error("{0}")]
    Cosim(#[from] tworotor_fmi::FmiError),
}

impl CliError {
    /// The process exit code: 2 for bad usage (arguments, option values: a `ConfigError` comes
    /// from the options), 1 for a job that failed.
    pub fn exit_code(&self) -> i32 {
        match self {
            CliError::Usage(_) | CliError::Config(_) => 2,
            CliError::Cosim(_)
            | CliError::Csv(_)
            | CliError::Report(_)
            | CliError::Identify(_)
            | CliError::Link(_)
            | CliError::File(_)
            | CliError::Serve(_) => 1,
        }
    }
}

impl From<tworotor_fmi::CosimError> for CliError {
    /// A co-simulation's bad argument is usage; what an FMU or a file reports fails the job.
    fn from(e: tworotor_fmi::CosimError) -> Self {
        match e {
            tworotor_fmi::CosimError::Fmi(e) => CliError::Cosim(e),
            e => CliError::Usage(e.to_string()),
        }
    }
}
