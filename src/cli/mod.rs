//! The `tworotor` command line: `design`, `estimate`, `dataset`, `simulate`, `identify` and the
//! service, report and co-simulation commands.
//!
//! Every error is one line on stderr naming the problem, and a non-zero exit decided by one
//! [`CliError::exit_code`] from the error's type: 2 for bad usage (arguments and option values,
//! [`ConfigError`] included), 1 for a failed job (a rig link, a file, binding or shutting down
//! the service, an FMU that fails to load or to run).

use clap::{Args, Parser, Subcommand};
use serde_json::json;
use std::path::PathBuf;
use tworotor_core::control::LawConfig;
use tworotor_core::controller::{ControllerConfig, Gains, Limits, Structure};
use tworotor_core::cra::{self, Mode};
use tworotor_core::estimator::{FilterConfig, FilterKind, FilterParams, run_log};
use tworotor_core::ident::{self, IdentConfig, Method};
use tworotor_core::metrics::{performance_index, rms};
use tworotor_core::plant::RigParams;
use tworotor_core::scenario::{HandMotion, Scenario};
use tworotor_core::sensors::SensorParams;
use tworotor_core::sim::{SimConfig, scenario_metrics, simulate};
use tworotor_core::{ConfigError, TS_PAPER};
use tworotor_io::csv::{self, CsvError};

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

#[derive(Debug, Parser)]
#[command(
    name = "tworotor",
    version,
    about = "Attitude estimation and control of the two-rotor 1-DOF rig (Suh et al. 2005)"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Debug, Subcommand)]
enum Cmd {
    /// Design PID gains by characteristic ratio assignment and analyse the loop.
    #[command(allow_negative_numbers = true)]
    Design(DesignArgs),
    /// Run an estimator over a sensor log (CSV t,theta,y_a,y_g) and score it against theta.
    #[command(allow_negative_numbers = true)]
    Estimate(EstimateArgs),
    /// Write a synthetic sensor log.
    #[command(allow_negative_numbers = true)]
    Dataset(DatasetArgs),
    /// Simulate the closed loop (plant, sensors, estimator, controller at Ts).
    #[command(allow_negative_numbers = true)]
    Simulate(SimulateArgs),
    /// Fit the motor model's a and b to a thrust test (--input CSV t_s,pwm_r,pwm_l,theta_deg,
    /// y_g_dps[,thrust_r,thrust_l]) with J and l known; or, with --log, the whole rig model to
    /// closed-loop flights (output error), written as rig-model.toml.
    #[command(allow_negative_numbers = true)]
    Identify(IdentifyArgs),
    /// Rig model files: `model fmu-params FILE` prints the plant FMU's parameters for one.
    #[command(subcommand)]
    Model(model::ModelCmd),
    /// Regenerate the paper's figures and tables with report.md into a directory.
    Reproduce(ReproduceArgs),
    /// Run the gRPC control service on a rig (default: the built-in simulated rig).
    Serve(ServeArgs),
    /// Co-simulate FMUs with the native master: --controller C.fmu --plant P.fmu, or SYSTEM.ssp.
    #[command(allow_negative_numbers = true)]
    Cosim(CosimArgs),
    /// Recorded logs.
    #[command(subcommand)]
    Log(LogCmd),
    /// Emulate the rig's MCU firmware on a pseudo-terminal (docs/hardware-protocol.md), with
    /// the core's plant behind it and fault injection.
    FirmwareEmulator(hw::EmulatorArgs),
    /// Standstill calibration of the hardware rig over its serial link.
    Calibrate(hw::CalibrateArgs),
}

#[derive(Debug, Subcommand)]
enum LogCmd {
    /// Convert an MCAP recording to CSV (a file cut short by a crash is read up to its last
    /// flushed chunk).
    Export(ExportArgs),
}

#[derive(Debug, Args)]
struct ExportArgs {
    /// The .mcap recording.
    input: PathBuf,
    /// Write CSV here.
    #[arg(long = "csv")]
    csv: PathBuf,
}

#[derive(Debug, Args)]
struct CosimArgs {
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

#[derive(Debug, Args)]
struct ServeArgs {
    /// Address to listen on (use port 0 for any free port; the bound address is printed).
    #[arg(long, default_value = "127.0.0.1:50051")]
    listen: std::net::SocketAddr,
    /// Rig: sim (the built-in simulated rig), fmu:PATH (a plant FMU with inputs u_R, u_L and
    /// outputs y_a, y_g, theta) or serial:DEV (the hardware, docs/hardware-protocol.md).
    #[arg(long, default_value = "sim")]
    rig: String,
    /// Names of the plant FMU's variables, e.g. u_R=motorR,theta=angle (with --rig fmu:PATH).
    #[arg(long)]
    fmu_map: Option<String>,
    /// Calibration file of the hardware rig (TOML, with --rig serial:DEV); Calibrate writes it.
    #[arg(long)]
    calibration: Option<PathBuf>,
    /// Watchdog deadline each PWM frame carries (ms, with --rig serial:DEV).
    #[arg(long, default_value_t = 100)]
    watchdog_ms: u16,
    /// How long the loop waits for the MCU's answer to a PWM frame (ms, with --rig serial:DEV).
    #[arg(long, default_value_t = 50)]
    reply_timeout_ms: u64,
    /// Control period (s), 0.001 to 1.
    #[arg(long, default_value_t = TS_PAPER)]
    ts: f64,
    /// Run rig time this many times faster than wall-clock (simulated rig).
    #[arg(long, default_value_t = 1.0)]
    time_scale: f64,
    /// Lease timeout (ms): without a heartbeat for this long the rig disarms.
    #[arg(long, default_value_t = 300)]
    lease_timeout_ms: u64,
    /// Stall limit N: a period that starts more than N periods late while the rig is armed or
    /// in motor test disarms it, with the cause latched. A period is Ts / time-scale of
    /// wall-clock time (the unit `late_periods` counts in too).
    #[arg(long, default_value_t = tworotor_server::options::MAX_STALL_PERIODS)]
    max_stall_periods: u32,
    /// Attitude envelope (deg).
    #[arg(long, default_value_t = 30.0)]
    envelope: f64,
    /// File holding the bearer token every call except health must present.
    #[arg(long)]
    token_file: Option<PathBuf>,
    /// TLS certificate (PEM).
    #[arg(long, requires = "tls_key")]
    tls_cert: Option<PathBuf>,
    /// TLS private key (PEM).
    #[arg(long, requires = "tls_cert")]
    tls_key: Option<PathBuf>,
    /// CA (PEM) that client certificates must chain to (mutual TLS).
    #[arg(long, requires = "tls_cert")]
    tls_client_ca: Option<PathBuf>,
    /// Allow a non-loopback listen address without token and TLS.
    #[arg(long)]
    insecure: bool,
    /// Record every loop sample to DIR (MCAP).
    #[arg(long)]
    record: Option<PathBuf>,
    /// Noise seed of the simulated rig.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Rig model (rig-model.toml): the simulated rig flies it (with --rig sim), and DesignGains
    /// designs for it unless a request brings its own.
    #[command(flatten)]
    model: model::ModelArg,
}

#[derive(Debug, Args)]
struct ReproduceArgs {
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

#[derive(Debug, Args)]
struct DesignArgs {
    /// First characteristic ratio alpha_1 (the paper chose 2.6).
    #[arg(long, default_value_t = 2.6)]
    alpha1: f64,
    /// Impose this generalized time constant tau (s) instead of alpha_3.
    #[arg(long)]
    tau: Option<f64>,
    /// Analyse these gains b2,b1,b0 instead of designing.
    #[arg(long, value_name = "B2,B1,B0")]
    analyze: Option<String>,
    #[command(flatten)]
    model: model::ModelArg,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args, Clone)]
struct FilterArgs {
    /// Estimator: cf (complementary), kf (Kalman), ikf (indirect Kalman), bkf (bias Kalman).
    #[arg(long, default_value = "cf")]
    filter: String,
    /// Complementary filter corner a_c (rad/s).
    #[arg(long = "a-c")]
    a_c: Option<f64>,
    /// Kalman filter process noise Q ((deg/s^2)^2 s).
    #[arg(long)]
    q: Option<f64>,
    /// Accelerometer noise variance R_a (deg^2).
    #[arg(long = "r-a")]
    r_a: Option<f64>,
    /// Gyro noise variance R_g ((deg/s)^2).
    #[arg(long = "r-g")]
    r_g: Option<f64>,
    /// Bias random-walk intensity of the bias filter ((deg/s)^2/s).
    #[arg(long = "q-bias")]
    q_bias: Option<f64>,
}

impl FilterArgs {
    fn config(&self) -> Result<FilterConfig, ConfigError> {
        let d = FilterParams::default();
        let cfg = FilterConfig {
            kind: FilterKind::parse(&self.filter)?,
            params: FilterParams {
                a_c: self.a_c.unwrap_or(d.a_c),
                q: self.q.unwrap_or(d.q),
                r_a: self.r_a.unwrap_or(d.r_a),
                r_g: self.r_g.unwrap_or(d.r_g),
                q_bias: self.q_bias,
                bias_p0: d.bias_p0,
            },
        };
        cfg.validate()?;
        Ok(cfg)
    }
}

#[derive(Debug, Args)]
struct EstimateArgs {
    /// Input CSV with header t,theta,y_a,y_g.
    #[arg(long)]
    input: PathBuf,
    #[command(flatten)]
    filter: FilterArgs,
    /// Sample period (s); default: the mean step of the t column.
    #[arg(long)]
    ts: Option<f64>,
    /// Write t,theta,y_a,y_g,theta_hat,bias_hat here.
    #[arg(long)]
    output: Option<PathBuf>,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args, Clone)]
struct SensorArgs {
    /// Constant gyro bias (deg/s).
    #[arg(long, default_value_t = 0.0)]
    gyro_bias: f64,
    /// Gyro bias random-walk intensity ((deg/s)^2/s).
    #[arg(long, default_value_t = 0.0)]
    gyro_bias_rw: f64,
    /// Accelerometer lever arm from the pivot (m).
    #[arg(long, default_value_t = 0.0)]
    lever_arm: f64,
    /// Switch off sensor noise.
    #[arg(long)]
    no_noise: bool,
}

impl SensorArgs {
    fn params(&self) -> SensorParams {
        SensorParams {
            noise: !self.no_noise,
            gyro_bias: self.gyro_bias,
            gyro_bias_rw: self.gyro_bias_rw,
            lever_arm: self.lever_arm,
            ..Default::default()
        }
    }
}

#[derive(Debug, Args)]
struct DatasetArgs {
    /// Scenario: handshake (rotors off, bar moved by hand).
    #[arg(long, default_value = "handshake")]
    scenario: String,
    /// Noise and motion seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Duration (s).
    #[arg(long, default_value_t = 30.0)]
    duration: f64,
    /// RMS angle of the hand motion (deg).
    #[arg(long, default_value_t = 20.0)]
    rms: f64,
    /// Sample period (s).
    #[arg(long, default_value_t = TS_PAPER)]
    ts: f64,
    #[command(flatten)]
    sensors: SensorArgs,
    /// Output CSV (t,theta,y_a,y_g).
    #[arg(long)]
    out: PathBuf,
}

#[derive(Debug, Args)]
struct IdentifyArgs {
    /// Thrust-test CSV: t_s,pwm_r,pwm_l,theta_deg,y_g_dps, optionally thrust_r,thrust_l (a load
    /// cell; then the fit uses the thrust instead of the angle).
    #[arg(long, required_unless_present = "log", conflicts_with = "log")]
    input: Option<PathBuf>,
    /// Bar moment of inertia J (kg m^2); default Table 2's.
    #[arg(long = "j")]
    j: Option<f64>,
    /// Rotor-to-pivot distance l (m); default Table 2's.
    #[arg(long = "l")]
    l: Option<f64>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    logs: identify_logs::LogArgs,
}

#[derive(Debug, Args)]
struct SimulateArgs {
    /// Scenario: paper-steps, step:X or handshake.
    #[arg(long, default_value = "paper-steps")]
    scenario: String,
    #[command(flatten)]
    filter: FilterArgs,
    /// Gains b2,b1,b0 (D on gyro, P, I); default the paper's hardware gains 0.86,0.38,0.3.
    #[arg(long, value_name = "B2,B1,B0")]
    gains: Option<String>,
    /// Controller structure: pi-d (the paper's Fig. 4) or i-pd.
    #[arg(long, default_value = "pi-d")]
    structure: String,
    /// Switch on the plant's nonlinear effects (saturation, dead band, friction, pendulum).
    #[arg(long, conflicts_with = "model")]
    nonlinear: bool,
    #[command(flatten)]
    model: model::ModelArg,
    #[command(flatten)]
    sensors: SensorArgs,
    /// Controller period (s).
    #[arg(long, default_value_t = TS_PAPER)]
    ts: f64,
    /// Duration (s); default the scenario's.
    #[arg(long)]
    duration: Option<f64>,
    /// Noise seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output CSV (t,theta_ref,theta,theta_hat,y_a,y_g,u,u_R,u_L).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the step metrics as JSON.
    #[arg(long)]
    json: bool,
}

/// Prints a line to stdout; a closed pipe (`| head`) is not an error worth a panic.
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout().lock(), $($arg)*);
    }};
}

// After `say!`, which they use.
mod hw;
mod identify_logs;
mod model;

fn print_json(v: &serde_json::Value) {
    say!("{}", serde_json::to_string_pretty(v).unwrap_or_default());
}

/// The `design --json` object of an analysis (the Python module's `design`/`analyze` dicts are
/// the same [`cra::AnalysisSummary`]).
fn design_json(d: &cra::Analysis) -> serde_json::Value {
    serde_json::to_value(cra::AnalysisSummary::from(d)).unwrap_or_default()
}

fn run_design(a: &DesignArgs) -> Result<(), CliError> {
    let rig_model = a.model.load()?;
    let rig = rig_model
        .as_ref()
        .map_or_else(RigParams::default, |m| m.linear_part().rig_params());
    let mut model_lines = Vec::new();
    let (analysis, extra) = if let Some(g) = &a.analyze {
        (cra::analyze(&rig, &Gains::parse_list(g)?), json!({}))
    } else if let (Some(m), Some(file)) = (&rig_model, &a.model.model) {
        let mode = a.tau.map_or(Mode::Ratios, Mode::Tau);
        let md = tworotor_core::model_design::design(m, a.alpha1, mode)?;
        let d = &md.design;
        let mut extra = json!({ "alpha1": d.alpha1, "mode": d.mode, "targets": d.targets });
        if let (Some(o), Some(e)) = (
            extra.as_object_mut(),
            model::design_extra(file, &md).as_object(),
        ) {
            o.extend(e.clone());
        }
        model_lines = model::design_text(file, &md);
        (md.design.analysis, extra)
    } else {
        let mode = a.tau.map_or(Mode::Ratios, Mode::Tau);
        let d = cra::design(&rig, a.alpha1, mode)?;
        let extra = json!({ "alpha1": d.alpha1, "mode": d.mode, "targets": d.targets });
        (d.analysis, extra)
    };
    let mut v = design_json(&analysis);
    if let (Some(o), Some(e)) = (v.as_object_mut(), extra.as_object()) {
        o.extend(e.clone());
    }
    if a.json {
        print_json(&v);
    } else {
        let g = &analysis.gains;
        say!(
            "gains      b2 = {:.6}  b1 = {:.6}  b0 = {:.6}",
            g.kd,
            g.kp,
            g.ki
        );
        say!("tau        {:.6} s", analysis.tau);
        let al: Vec<String> = analysis.alphas.iter().map(|x| format!("{x:.4}")).collect();
        say!("alphas     {}", al.join(", "));
        for p in &analysis.poles {
            say!("pole       {:+.5} {:+.5}j", p[0], p[1]);
        }
        say!("stable     {}", analysis.stable);
        for (name, m) in [("fig4", &analysis.fig4), ("i-pd", &analysis.ipd)] {
            if let Some(m) = m {
                say!(
                    "{name:10} overshoot {:.2} %, settling {} s",
                    m.overshoot_pct,
                    m.settling_time.map_or("-".into(), |t| format!("{t:.3}"))
                );
            }
        }
        for l in model_lines {
            say!("{l}");
        }
    }
    Ok(())
}

fn run_estimate(a: &EstimateArgs) -> Result<(), CliError> {
    let cfg = a.filter.config()?;
    let log = csv::read_sensor_log(&a.input)?;
    let ts = match a.ts {
        Some(t) => t,
        None => log.mean_period().ok_or_else(|| {
            CliError::Usage(format!(
                "{}: one sample is not enough to infer Ts; give --ts",
                a.input.display()
            ))
        })?,
    };
    // A Ts inferred from the file that the filter refuses is the file's problem, not usage.
    let mut f = cfg.build(ts).map_err(|e| match a.ts {
        Some(_) => CliError::Config(e),
        None => CliError::File(format!(
            "{}: its mean sample period {ts} s: {e}",
            a.input.display()
        )),
    })?;
    let est = run_log(&mut f, &log.y_a, &log.y_g);
    let th: Vec<f64> = est.iter().map(|e| e.theta).collect();
    let p = performance_index(&th, &log.theta);
    let r = rms(&th, &log.theta);
    if let Some(out) = &a.output {
        let rows: Vec<[f64; 6]> = (0..log.len())
            .map(|i| {
                [
                    log.t[i],
                    log.theta[i],
                    log.y_a[i],
                    log.y_g[i],
                    th[i],
                    est[i].bias,
                ]
            })
            .collect();
        csv::write_table(
            out,
            &["t", "theta", "y_a", "y_g", "theta_hat", "bias_hat"],
            rows.iter().map(|r| &r[..]),
        )?;
    }
    if a.json {
        print_json(&json!({
            "P": p, "rms": r, "n": log.len(), "filter": cfg.kind.name(), "ts": ts,
            "params": cfg.params, "q_bias": cfg.params.q_bias(),
        }));
    } else {
        say!(
            "{}: n = {}, P = {p:.3} deg^2, rms = {r:.4} deg",
            cfg.kind.name(),
            log.len()
        );
    }
    Ok(())
}

fn run_dataset(a: &DatasetArgs) -> Result<(), CliError> {
    if a.scenario != "handshake" {
        return Err(CliError::Usage(format!(
            "dataset --scenario '{}': only handshake is a dataset (use simulate for closed-loop runs)",
            a.scenario
        )));
    }
    tworotor_core::check(
        "rms",
        a.rms,
        |v| v > 0.0 && v <= 80.0,
        "must be in (0, 80] deg",
    )?;
    let cfg = SimConfig {
        sensors: a.sensors.params(),
        law: LawConfig {
            ts: a.ts,
            ..Default::default()
        },
        scenario: Scenario::Handshake(HandMotion::new(a.seed, a.rms)),
        duration: Some(a.duration),
        seed: a.seed,
        ..Default::default()
    };
    let s = simulate(&cfg)?;
    csv::write_sensor_log(&a.out, &s)?;
    Ok(())
}

fn run_simulate(a: &SimulateArgs) -> Result<(), CliError> {
    let gains = a
        .gains
        .as_deref()
        .map(Gains::parse_list)
        .transpose()?
        .unwrap_or_default();
    let mut rig = RigParams::default();
    if a.nonlinear {
        rig = rig.with_nonlinear_effects();
    }
    let mut sensors = a.sensors.params();
    let mut u_nom = Limits::default().u_nom;
    if let Some(m) = a.model.load()? {
        m.check_period(a.ts)?;
        rig = m.rig_params();
        sensors = m.sensor_params(sensors);
        u_nom = m.u_nom;
    }
    let cfg = SimConfig {
        rig,
        sensors,
        law: LawConfig {
            filter: a.filter.config()?,
            controller: ControllerConfig {
                gains,
                structure: Structure::parse(&a.structure)?,
                limits: Limits {
                    u_nom,
                    ..Limits::default()
                },
            },
            ts: a.ts,
        },
        scenario: Scenario::parse(&a.scenario, a.seed)?,
        duration: a.duration,
        seed: a.seed,
    };
    let s = simulate(&cfg)?;
    if let Some(out) = &a.out {
        csv::write_run(out, &s)?;
    }
    let th: Vec<f64> = s.iter().map(|x| x.theta_hat).collect();
    let tr: Vec<f64> = s.iter().map(|x| x.theta).collect();
    let steps = scenario_metrics(&cfg.scenario, &s);
    let max_u = s.iter().map(|x| x.u.abs()).fold(0.0, f64::max);
    if a.json {
        print_json(&json!({
            "n": s.len(), "ts": a.ts, "steps": steps,
            "estimation": { "P": performance_index(&th, &tr), "rms": rms(&th, &tr) },
            "max_abs_u": max_u,
        }));
    } else {
        say!(
            "{} samples at Ts = {} s, max |u| = {max_u:.3}",
            s.len(),
            a.ts
        );
        for m in &steps {
            say!(
                "step {:+.1} -> {:+.1} at {:.2} s: overshoot {:.2} %, settling {} s, ess {:.3}",
                m.from,
                m.to,
                m.t_step,
                m.overshoot_pct,
                m.settling_time.map_or("-".into(), |t| format!("{t:.3}")),
                m.steady_state_error
            );
        }
    }
    Ok(())
}

fn run_identify(a: &IdentifyArgs) -> Result<(), CliError> {
    let Some(input) = &a.input else {
        return identify_logs::run(&a.logs, a.json);
    };
    let d = IdentConfig::default();
    let cfg = IdentConfig {
        j: a.j.unwrap_or(d.j),
        l: a.l.unwrap_or(d.l),
    };
    // Named as the options before the file is read, so the message does not blame the file.
    tworotor_core::positive("--j", cfg.j)?;
    tworotor_core::positive("--l", cfg.l)?;
    let log = tworotor_io::thrust::read_thrust_test(input)?;
    let f = ident::identify(&log.record, &cfg).map_err(|e| {
        let at = e
            .row()
            .and_then(|r| log.lines.get(r))
            .map_or(String::new(), |l| format!(":{l}"));
        CliError::Identify(format!("{}{at}: {e}", input.display()))
    })?;
    if a.json {
        print_json(&json!({
            "input": input.display().to_string(),
            "method": f.method, "a": f.a, "b": f.b, "se_a": f.se_a, "se_b": f.se_b,
            "time_constant_s": f.time_constant, "pole_rad_s": f.pole,
            "residual": { "rms": f.rms, "max": f.max_abs, "unit": f.residual_unit },
            "r2": f.r2, "n": f.n, "residuals": f.residuals, "ts": f.ts, "j": f.j, "l": f.l,
            "initial": f.initial.map(|v| json!({
                "theta_deg": v[0], "omega_dps": v[1], "thrust_difference": v[2],
            })),
            "gyro": f.gyro.map(|g| json!({ "bias_dps": g.bias, "rms_dps": g.rms })),
        }));
        return Ok(());
    }
    let how = match f.method {
        Method::Angle => "fit to the encoder angle",
        Method::Thrust => "fit to the measured thrust",
    };
    say!(
        "{}: {} samples at Ts = {:.6} s, {how} (J = {}, l = {})",
        input.display(),
        f.n,
        f.ts,
        f.j,
        f.l
    );
    say!("a              {:.6} +- {:.2e}", f.a, f.se_a);
    say!("b              {:.6} +- {:.2e}", f.b, f.se_b);
    say!(
        "J/a            {:.6} s (motor pole a/J = {:.4} rad/s)",
        f.time_constant,
        f.pole
    );
    say!(
        "residual       rms {:.4e}, max {:.4e} {}",
        f.rms,
        f.max_abs,
        f.residual_unit
    );
    say!("R^2            {:.8}", f.r2);
    if let Some(g) = f.gyro {
        say!(
            "gyro check     bias {:+.4} deg/s, rms about the fitted rate {:.4} deg/s",
            g.bias,
            g.rms
        );
    }
    Ok(())
}

fn cosim_inputs(s: &str) -> Result<tworotor_fmi::master::Inputs, tworotor_fmi::FmiError> {
    use tworotor_fmi::{FmiError, master::Inputs};
    if s == "paper-steps" || s.starts_with("step:") {
        return Scenario::parse(s, 1)
            .map(Inputs::Scenario)
            .map_err(|e| FmiError::Other(e.to_string()));
    }
    let path = std::path::Path::new(s);
    let text = std::fs::read_to_string(path).map_err(|e| FmiError::File {
        path: path.into(),
        msg: e.to_string(),
    })?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines.next().ok_or_else(|| FmiError::File {
        path: path.into(),
        msg: "empty scenario CSV".into(),
    })?;
    let cols: Vec<String> = header.split(',').map(|c| c.trim().to_string()).collect();
    if cols.first().map(String::as_str) != Some("t") || cols.len() < 2 {
        return Err(FmiError::File {
            path: path.into(),
            msg: format!("header must be t,<input>,...; got {header}"),
        });
    }
    // Cells stay text until every one is known to be a finite number: a table with String or
    // Binary inputs is parsed by the master, cell by cell, as the types of the inputs it drives.
    let mut cells: Vec<(usize, Vec<String>)> = Vec::new();
    for (i, l) in lines {
        let v: Vec<String> = l.split(',').map(|x| x.trim().to_string()).collect();
        if v.len() != cols.len() {
            return Err(FmiError::File {
                path: path.into(),
                msg: format!(
                    "line {}: {} fields, the header has {}",
                    i + 1,
                    v.len(),
                    cols.len()
                ),
            });
        }
        cells.push((i, v));
    }
    let number = |x: &str| x.parse::<f64>().ok().filter(|v| v.is_finite());
    let mut times = Vec::with_capacity(cells.len());
    for (i, v) in &cells {
        times.push(number(&v[0]).ok_or_else(|| FmiError::File {
            path: path.into(),
            msg: format!("line {}: t = '{}' is not a finite number", i + 1, v[0]),
        })?);
    }
    // An integer beyond 2^53 is not exact as f64: such a table stays text too, so that Int64 and
    // UInt64 inputs get their exact values.
    let exact = |x: &str| {
        x.parse::<i128>()
            .map_or(true, |i| i.unsigned_abs() <= 1 << 53)
    };
    if cells
        .iter()
        .all(|(_, v)| v[1..].iter().all(|x| number(x).is_some() && exact(x)))
    {
        let rows = cells
            .iter()
            .map(|(_, v)| v.iter().filter_map(|x| number(x)).collect())
            .collect();
        return Ok(Inputs::Table {
            names: cols[1..].to_vec(),
            rows,
        });
    }
    Ok(Inputs::Text {
        names: cols[1..].to_vec(),
        times,
        rows: cells.into_iter().map(|(_, mut v)| v.split_off(1)).collect(),
    })
}

/// An error of a cosim argument (a bad value, a name the FMUs do not have) is bad usage; what
/// an FMU or a file reports fails the job.
fn cosim_arg(e: tworotor_fmi::FmiError) -> CliError {
    use tworotor_fmi::FmiError;
    match e {
        FmiError::Other(_) | FmiError::UnknownVariable { .. } => CliError::Usage(e.to_string()),
        e => CliError::Cosim(e),
    }
}

fn run_cosim(a: &CosimArgs) -> Result<(), CliError> {
    use tworotor_fmi::{FmiError, Fmu, Instance, master};
    if !(a.stop.is_finite() && a.stop > 0.0 && a.step.is_finite() && a.step > 0.0) {
        return Err(CliError::Usage(format!(
            "--stop {} and --step {} must be positive",
            a.stop, a.step
        )));
    }
    let mut _fmus = Vec::new();
    let mut m = if let Some(sys) = &a.system {
        let s = master::load_ssp(sys)?;
        _fmus = s.fmus;
        s.master
    } else {
        let named: Vec<(String, PathBuf)> = match (&a.controller, &a.plant) {
            (Some(c), Some(p)) => vec![
                ("controller".into(), c.clone()),
                ("plant".into(), p.clone()),
            ],
            _ if !a.fmu.is_empty() => a
                .fmu
                .iter()
                .map(|f| match f.split_once('=') {
                    Some((n, p)) if !n.is_empty() && !n.contains('/') => {
                        (n.to_string(), PathBuf::from(p))
                    }
                    _ => {
                        let p = PathBuf::from(f);
                        let n = p
                            .file_stem()
                            .map(|s| s.to_string_lossy().into_owned())
                            .unwrap_or_else(|| f.clone());
                        (n, p)
                    }
                })
                .collect(),
            _ => {
                return Err(CliError::Usage(
                    "give SYSTEM.ssp, both --controller and --plant, or --fmu [NAME=]PATH".into(),
                ));
            }
        };
        // Unpacking is most of the start-up: every FMU at once.
        let loaded: Vec<Result<std::sync::Arc<Fmu>, FmiError>> = std::thread::scope(|s| {
            let hs: Vec<_> = named
                .iter()
                .map(|(_, p)| s.spawn(|| Fmu::load(p)))
                .collect();
            hs.into_iter()
                .map(|h| {
                    h.join()
                        .unwrap_or_else(|_| Err(FmiError::Other("loading an FMU panicked".into())))
                })
                .collect()
        });
        let mut comps = Vec::new();
        for ((name, _), f) in named.iter().zip(loaded) {
            let f = f?;
            comps.push(Instance::new(&f, name)?);
            _fmus.push(f);
        }
        let mut m = master::Master::new(comps).map_err(cosim_arg)?;
        // --connect replaces the connections by name (it adds to an SSP's own).
        if a.connect.is_empty() {
            m.connect_by_name()?;
        }
        m
    };
    for c in &a.connect {
        let (f, t) = c
            .split_once('=')
            .ok_or_else(|| CliError::Usage(format!("--connect {c}: expected FROM=TO")))?;
        m.connect(f, t).map_err(cosim_arg)?;
    }
    // Without --scenario, paper-steps drives theta_ref where there is one to drive.
    let scenario = match &a.scenario {
        Some(s) => Some(s.as_str()),
        None => {
            let has_ref = m
                .free_inputs(None)
                .iter()
                .any(|(n, _)| n.rsplit('.').next() == Some("theta_ref"))
                || m.driven_signals().any(|s| s == "theta_ref");
            has_ref.then_some("paper-steps")
        }
    };
    let inputs = match scenario {
        Some(s) => cosim_inputs(s).map_err(cosim_arg)?,
        None => master::Inputs::Table {
            names: Vec::new(),
            rows: Vec::new(),
        },
    };
    m.drive_unconnected(&inputs).map_err(|e| {
        cosim_arg(FmiError::Other(format!(
            "--scenario {}: {e}",
            scenario.unwrap_or("")
        )))
    })?;
    m.check_inputs(&inputs).map_err(|msg| FmiError::File {
        path: a.scenario.clone().unwrap_or_default().into(),
        msg,
    })?;
    let mut set = Vec::new();
    for s in &a.set {
        let (lhs, v) = s.split_once('=').ok_or_else(|| {
            CliError::Usage(format!("--set {s}: expected instance.variable=value"))
        })?;
        let (inst, var) = lhs.split_once('.').ok_or_else(|| {
            CliError::Usage(format!("--set {s}: expected instance.variable=value"))
        })?;
        m.component_mut(inst)
            .map_err(cosim_arg)?
            .set_from_str(var, v)
            .map_err(cosim_arg)?;
        set.push(lhs.to_string());
    }
    // One line per undriven input; an instance with many (inputs that are really parameters)
    // gets one line listing them all, not a screenful.
    let mut free: Vec<(String, Vec<(String, String)>)> = Vec::new();
    for (input, start) in m.free_inputs(Some(&inputs)) {
        if set.contains(&input) {
            continue;
        }
        let inst = input.split_once('.').map_or("", |(i, _)| i).to_string();
        match free.iter_mut().find(|(i, _)| *i == inst) {
            Some((_, v)) => v.push((input, start.to_string())),
            None => free.push((inst, vec![(input, start.to_string())])),
        }
    }
    for (inst, v) in free {
        if v.len() <= 3 {
            for (input, start) in v {
                eprintln!(
                    "cosim: warning: input {input} is connected to nothing: it stays at its start value {start}"
                );
            }
        } else {
            let list: Vec<String> = v.iter().map(|(i, s)| format!("{i}={s}")).collect();
            eprintln!(
                "cosim: warning: {} inputs of {inst} are connected to nothing and stay at their start values: {}",
                v.len(),
                list.join(", ")
            );
        }
    }
    for c in m.skipped_outputs() {
        eprintln!("cosim: {c} is a Clock; Clocks are out of scope for this master, not recorded");
    }
    let mut csv =
        master::CsvOut::create_with_text(&a.out, &m.output_names(), &m.text_output_names())?;
    let pb = if a.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new((a.stop / a.step).ceil() as u64)
    };
    let run = m.run_until(
        &inputs,
        0.0,
        a.stop,
        a.step,
        |t, v, x| csv.row_with_text(t, v, x),
        |k| pb.set_position(k),
    );
    pb.finish_and_clear();
    // Every row computed before a failure is kept: the CSV is finished in either case.
    let written = csv.finish();
    match run? {
        master::RunEnd::Completed { .. } => {}
        master::RunEnd::Terminated { instance, time } => {
            eprintln!(
                "cosim: instance '{instance}' ended the simulation at t = {time}; stopped there"
            );
        }
    }
    Ok(written?)
}

fn run_serve(a: &ServeArgs) -> Result<(), CliError> {
    use tworotor_server::{RigSpec, ServeOptions, TlsFiles};
    let rig_model = a.model.load()?;
    if let Some(m) = &rig_model {
        m.check_period(a.ts)?;
    }
    let rig = match a.rig.as_str() {
        "sim" => match &rig_model {
            None => RigSpec::Sim,
            Some(m) => RigSpec::SimModel {
                rig: m.rig_params(),
                sensors: m.sensor_params(tworotor_core::sensors::SensorParams::default()),
            },
        },
        other if other.starts_with("fmu:") => {
            let map = tworotor_rig::FmuMapping::parse(a.fmu_map.as_deref().unwrap_or(""))
                .map_err(|e| CliError::Usage(format!("--fmu-map: {e}")))?;
            RigSpec::Fmu(PathBuf::from(&other[4..]), map)
        }
        other if other.starts_with("serial:") => {
            if a.watchdog_ms == 0 || !(1..=10_000).contains(&a.reply_timeout_ms) {
                return Err(CliError::Usage(format!(
                    "--watchdog-ms {} / --reply-timeout-ms {}: need a watchdog > 0 and a reply timeout in [1, 10000] ms",
                    a.watchdog_ms, a.reply_timeout_ms
                )));
            }
            RigSpec::Serial {
                device: PathBuf::from(&other[7..]),
                calibration: a.calibration.clone(),
                link: tworotor_rig::serial::LinkConfig {
                    watchdog_ms: a.watchdog_ms,
                    reply_timeout: std::time::Duration::from_millis(a.reply_timeout_ms),
                    ..Default::default()
                },
            }
        }
        other => {
            return Err(CliError::Usage(format!(
                "--rig {other}: expected sim, fmu:PATH or serial:DEV"
            )));
        }
    };
    let token = match &a.token_file {
        Some(p) => {
            let t = std::fs::read_to_string(p)
                .map_err(|e| CliError::File(format!("--token-file {}: {e}", p.display())))?;
            let t = t.trim().to_string();
            if t.is_empty() {
                return Err(CliError::Usage(format!(
                    "--token-file {}: the file is empty",
                    p.display()
                )));
            }
            Some(t)
        }
        None => None,
    };
    let opts = ServeOptions {
        listen: a.listen,
        rig,
        ts: a.ts,
        time_scale: a.time_scale,
        lease_timeout: std::time::Duration::from_millis(a.lease_timeout_ms),
        max_stall_periods: a.max_stall_periods,
        envelope_deg: a.envelope,
        token,
        tls: a
            .tls_cert
            .as_ref()
            .zip(a.tls_key.as_ref())
            .map(|(c, k)| TlsFiles {
                cert: c.clone(),
                key: k.clone(),
                client_ca: a.tls_client_ca.clone(),
            }),
        insecure: a.insecure,
        record: a.record.clone(),
        seed: a.seed,
        model: rig_model,
    };
    // Bad option values are usage errors; what fails after (bind, rig, shutdown) fails the job.
    opts.validate()
        .map_err(|e| CliError::Usage(e.to_string()))?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| CliError::Serve(format!("cannot start the async runtime: {e}")))?;
    rt.block_on(async move {
        let running = tworotor_server::start(opts)
            .await
            .map_err(|e| CliError::Serve(e.to_string()))?;
        say!(
            "tworotor serve: listening on {} (rig {})",
            running.addr,
            a.rig
        );
        if let Some(p) = &running.recording {
            say!("tworotor serve: recording to {}", p.display());
        }
        let mut term = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
            .map_err(|e| CliError::Serve(format!("cannot watch SIGTERM: {e}")))?;
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {},
            _ = term.recv() => {},
        }
        eprintln!("tworotor serve: stopping (motors safe, streams closed, recording flushed)");
        running
            .shutdown(std::time::Duration::from_secs(2))
            .await
            .map_err(CliError::Serve)?;
        Ok(())
    })
}

/// Runs the CLI on the process arguments and returns the exit code.
pub fn main() -> i32 {
    // FMU log messages and warnings go to stderr through tracing (RUST_LOG to change the level).
    let _ = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .try_init();
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) if !e.use_stderr() => {
            // --help and --version
            let _ = e.print();
            return 0;
        }
        Err(e) => {
            // One line: clap's first line ("error: ...") without the usage block.
            let text = e.to_string();
            let first = text.lines().next().unwrap_or("bad arguments");
            eprintln!("tworotor: {first} (see --help)");
            return 2;
        }
    };
    let r = match &cli.cmd {
        Cmd::Design(a) => run_design(a),
        Cmd::Estimate(a) => run_estimate(a),
        Cmd::Dataset(a) => run_dataset(a),
        Cmd::Simulate(a) => run_simulate(a),
        Cmd::Identify(a) => run_identify(a),
        Cmd::Model(c) => model::run(c),
        Cmd::Reproduce(a) => tworotor_report::run(&tworotor_report::Options {
            out: a.out.clone(),
            seed: a.seed,
            quiet: a.quiet,
        })
        .map(|s| {
            if !a.quiet {
                eprintln!(
                    "wrote {} (complementary optimum a_c = {:.3}, P = {:.0})",
                    a.out.join("report.md").display(),
                    s.cf_best.0,
                    s.cf_best.1
                );
            }
        })
        .map_err(CliError::from),
        Cmd::Serve(a) => run_serve(a),
        Cmd::FirmwareEmulator(a) => hw::run_emulator(a),
        Cmd::Calibrate(a) => hw::run_calibrate(a),
        Cmd::Cosim(a) => run_cosim(a),
        Cmd::Log(LogCmd::Export(a)) => tworotor_server::record::export_csv(&a.input, &a.csv)
            .map(|(n, complete)| {
                eprintln!(
                    "wrote {n} samples to {}{}",
                    a.csv.display(),
                    if complete {
                        ""
                    } else {
                        " (the recording was cut short; read up to its last flushed chunk)"
                    }
                );
            })
            .map_err(CliError::File),
    };
    match r {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("tworotor: error: {e}");
            e.exit_code()
        }
    }
}
