//! `tworotor cosim`: a co-simulation by the native master. The arguments become a
//! `tworotor_fmi::CosimPlan` (the Python module's `tworotor.cosim` builds the same), which
//! checks and builds the run; this file adds the CSV, the progress bar and the messages.

use super::CliError;
use clap::Args;
use std::path::PathBuf;
use tworotor_core::TS_PAPER;
use tworotor_fmi::cosim::{self, Reference, System};
use tworotor_fmi::master::{CsvOut, RunEnd};
use tworotor_fmi::{CosimPlan, Fmu};

#[derive(Debug, Args)]
pub struct CosimArgs {
    /// An SSP (SystemStructure.ssd with the FMUs under resources/).
    system: Option<PathBuf>,
    /// The controller FMU (instance name "controller").
    #[arg(long, conflicts_with = "system", requires = "plant")]
    controller: Option<PathBuf>,
    /// The plant FMU (instance name "plant").
    #[arg(long, conflicts_with = "system", requires = "controller")]
    plant: Option<PathBuf>,
    /// Any FMU, as [NAME=]PATH (instance name NAME, default the file stem), repeatable, in
    /// Gauss-Seidel order.
    #[arg(long = "fmu", value_name = "[NAME=]PATH", conflicts_with_all = ["system", "controller", "plant"])]
    fmu: Vec<String>,
    /// Explicit connection FROM=TO (output instance.variable = input instance.variable),
    /// repeatable. With --controller/--plant or --fmu the --connect list replaces the default
    /// (every output to the inputs of the same name): give every connection; with an SSP it adds
    /// to the SSP's own.
    #[arg(long = "connect", value_name = "FROM=TO")]
    connect: Vec<String>,
    /// Set a parameter before the run: instance.variable=value, repeatable.
    #[arg(long = "set", value_name = "INST.VAR=VALUE")]
    set: Vec<String>,
    /// Reference: step:X, paper-steps, or a CSV with column t and input columns [default:
    /// paper-steps when an unconnected theta_ref input is there to drive].
    #[arg(long)]
    scenario: Option<String>,
    /// Stop time (s).
    #[arg(long)]
    stop: f64,
    /// Communication step (s).
    #[arg(long, default_value_t = TS_PAPER)]
    step: f64,
    /// Output CSV: time and <instance>.<variable> for every output.
    #[arg(long)]
    out: PathBuf,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

impl CosimArgs {
    fn plan(&self) -> Result<CosimPlan, CliError> {
        let system = match (&self.system, &self.controller, &self.plant) {
            (Some(s), _, _) => System::Ssp(s.clone()),
            (None, Some(c), Some(p)) => System::Fmus(vec![
                ("controller".into(), c.clone()),
                ("plant".into(), p.clone()),
            ]),
            _ if !self.fmu.is_empty() => {
                System::Fmus(self.fmu.iter().map(|f| System::fmu_arg(f)).collect())
            }
            _ => {
                return Err(CliError::Usage(
                    "give SYSTEM.ssp, both --controller and --plant, or --fmu [NAME=]PATH".into(),
                ));
            }
        };
        Ok(CosimPlan {
            system,
            connect: self.connect.clone(),
            set: self
                .set
                .iter()
                .map(|s| cosim::parse_set(s))
                .collect::<Result<_, _>>()?,
            reference: self.scenario.clone().map(Reference::Named),
            stop: self.stop,
            step: self.step,
        })
    }
}

pub fn run(a: &CosimArgs) -> Result<(), CliError> {
    let mut c = a.plan()?.build(&Fmu::load)?;
    for w in c.warnings() {
        eprintln!("cosim: {w}");
    }
    let m = &c.master;
    let mut csv = CsvOut::create(&a.out, &m.output_names(), &m.text_output_names())?;
    let pb = if a.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(c.steps())
    };
    let run = c.run(|t, v, x| csv.row(t, v, x), |k| pb.set_position(k));
    pb.finish_and_clear();
    // Every row computed before a failure is kept: the CSV is finished in either case.
    let written = csv.finish();
    if let RunEnd::Terminated { instance, time } = run? {
        eprintln!("cosim: instance '{instance}' ended the simulation at t = {time}; stopped there");
    }
    Ok(written?)
}
