//! `tworotor reproduce`: regenerates the paper's figures and tables from the core, writes CSVs,
//! SVG plots and `report.md`, which sets every quantitative claim of the paper beside ours.
//!
//! One job per file: `data` computes (pure functions of the seed, so the same seed gives
//! byte-identical CSVs), `figures` writes one figure or table per function over the shared
//! [`Context`], `markdown` writes report.md one section per function, `plot` draws the SVGs.
//! [`run`] is the list of calls.

mod data;
mod figures;
pub mod identify;
mod markdown;
pub mod plot;

pub use data::{
    Fig12Row, Fig13Run, HANDSHAKE_RMS, HANDSHAKE_S, PAPER_BIAS, ac_grid, argmin, fig12, fig13,
    handshake, p_of, q_grid,
};
pub use figures::{Sweeps, Table3Row};

use std::path::{Path, PathBuf};
use tworotor_core::ConfigError;
use tworotor_core::sim::Sample;
use tworotor_io::csv::CsvError;

/// A reproduction failure.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{0}")]
    Config(#[from] ConfigError),
    #[error("{0}")]
    Csv(#[from] CsvError),
    #[error("{0}")]
    Plot(String),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// Options of a run.
#[derive(Debug, Clone)]
pub struct Options {
    /// Output directory (created).
    pub out: PathBuf,
    /// Seed of the hand motion and all noise.
    pub seed: u64,
    /// No progress bar.
    pub quiet: bool,
}

/// What every figure and table of a run is computed from: the options and the two hand-shake
/// datasets (without and with the gyro bias), made once.
#[derive(Debug)]
pub struct Context<'a> {
    pub opts: &'a Options,
    pub clean: Vec<Sample>,
    pub biased: Vec<Sample>,
}

impl<'a> Context<'a> {
    fn new(opts: &'a Options) -> Result<Self, ReportError> {
        Ok(Context {
            opts,
            clean: handshake(opts.seed, 0.0)?,
            biased: handshake(opts.seed, PAPER_BIAS)?,
        })
    }

    /// A file of the output directory.
    fn path(&self, name: &str) -> PathBuf {
        self.opts.out.join(name)
    }
}

/// Everything the report states, for tests and the summary line.
#[derive(Debug, Clone)]
pub struct Summary {
    pub cf_best: (f64, f64),
    pub kf_best: (f64, f64),
    pub table3: Vec<Table3Row>,
    pub fig12: Vec<Fig12Row>,
}

/// Runs the whole reproduction into `opts.out`.
pub fn run(opts: &Options) -> Result<Summary, ReportError> {
    std::fs::create_dir_all(&opts.out).map_err(io_err(&opts.out))?;
    let cx = Context::new(opts)?;
    let sweeps = figures::sweeps(&cx)?;
    figures::fig6(&cx, &sweeps)?;
    figures::fig8(&cx, &sweeps)?;
    let table3 = figures::table3(&cx, &sweeps)?;
    figures::fig10(&cx)?;
    let fig12 = figures::fig12(&cx)?;
    let runs = figures::fig13(&cx)?;
    let summary = Summary {
        cf_best: sweeps.cf_best(),
        kf_best: sweeps.kf_best(),
        table3,
        fig12,
    };
    let md = markdown::report(&cx, &summary, &sweeps, &runs)?;
    let path = cx.path("report.md");
    std::fs::write(&path, md).map_err(io_err(&path))?;
    Ok(summary)
}

fn io_err(path: &Path) -> impl Fn(std::io::Error) -> ReportError + '_ {
    move |source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    }
}
