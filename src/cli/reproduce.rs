//! `tworotor reproduce`: the paper's figures and tables with report.md (`tworotor-report`).

use super::CliError;
use clap::Args;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct ReproduceArgs {
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
    /// Seed of the hand motion and all noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

pub fn run(a: &ReproduceArgs) -> Result<(), CliError> {
    let s = tworotor_report::run(&tworotor_report::Options {
        out: a.out.clone(),
        seed: a.seed,
        quiet: a.quiet,
    })?;
    if !a.quiet {
        eprintln!(
            "wrote {} (complementary optimum a_c = {:.3}, P = {:.0})",
            a.out.join("report.md").display(),
            s.cf_best.0,
            s.cf_best.1
        );
    }
    Ok(())
}
