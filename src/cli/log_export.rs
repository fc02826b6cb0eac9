//! `tworotor log export`: an MCAP recording of `serve --record` to CSV.

use super::CliError;
use clap::Args;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct ExportArgs {
    /// The .mcap recording.
    input: PathBuf,
    /// Write CSV here.
    #[arg(long = "csv")]
    csv: PathBuf,
}

pub fn run(a: &ExportArgs) -> Result<(), CliError> {
    let (n, complete) =
        tworotor_server::record::export_csv(&a.input, &a.csv).map_err(CliError::File)?;
    eprintln!(
        "wrote {n} samples to {}{}",
        a.csv.display(),
        if complete {
            ""
        } else {
            " (the recording was cut short; read up to its last flushed chunk)"
        }
    );
    Ok(())
}
