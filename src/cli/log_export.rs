//! `tworotor log export`: an MCAP recording of `serve --record` to CSV (the samples) and JSON
//! Lines (the audit trail).

use super::CliError;
use clap::Args;
use std::path::PathBuf;

#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("out").required(true).multiple(true).args(["csv", "audit"])))]
pub struct ExportArgs {
    /// The .mcap recording.
    input: PathBuf,
    /// Write the samples as CSV here.
    #[arg(long = "csv")]
    csv: Option<PathBuf>,
    /// Write the audit trail (who called what, with what result) as JSON Lines here.
    #[arg(long = "audit")]
    audit: Option<PathBuf>,
}

pub fn run(a: &ExportArgs) -> Result<(), CliError> {
    use tworotor_server::record;
    let cut = |complete: bool| {
        if complete {
            ""
        } else {
            " (the recording was cut short; read up to its last flushed chunk)"
        }
    };
    if let Some(csv) = &a.csv {
        let (n, complete) = record::export_csv(&a.input, csv).map_err(CliError::File)?;
        eprintln!("wrote {n} samples to {}{}", csv.display(), cut(complete));
    }
    if let Some(out) = &a.audit {
        let (n, complete) = record::export_audit(&a.input, out).map_err(CliError::File)?;
        eprintln!(
            "wrote {n} audit records to {}{}",
            out.display(),
            cut(complete)
        );
    }
    Ok(())
}
