//! `tworotor serve`: the gRPC control service on a rig, until a stop request (`signals`: Ctrl-C,
//! SIGTERM on Unix, Ctrl-Break or the console closing on Windows).

use super::CliError;
use clap::Args;
use std::path::PathBuf;
use std::time::Duration;
use tworotor_core::TS_PAPER;
use tworotor_core::rig_model::RigModel;
use tworotor_core::sensors::SensorParams;
use tworotor_rig::link_endpoint::Endpoint;
use tworotor_rig::serial::SerialConfig;
use tworotor_server::{RigSpec, ServeOptions, TlsFiles};

#[derive(Debug, Args)]
pub struct ServeArgs {
    /// Address to listen on (use port 0 for any free port; the bound address is printed).
    #[arg(long, default_value = "127.0.0.1:50051")]
    listen: std::net::SocketAddr,
    /// Rig: sim (the built-in simulated rig), fmu:PATH (a plant FMU with inputs u_R, u_L and
    /// outputs y_a, y_g, theta) or serial:DEV (the hardware, docs/hardware-protocol.md; DEV is
    /// a serial device such as /dev/ttyACM0 or COM3, or tcp:HOST:PORT).
    #[arg(long, default_value = "sim")]
    rig: String,
    /// Names of the plant FMU's variables, e.g. u_R=motorR,theta=angle (with --rig fmu:PATH).
    #[arg(long)]
    fmu_map: Option<String>,
    /// Calibration file of the hardware rig (TOML, with --rig serial:DEV); Calibrate writes it.
    #[arg(long)]
    calibration: Option<PathBuf>,
    /// Watchdog deadline each PWM frame carries (ms, with --rig serial:DEV); must exceed two
    /// periods and the reply timeout.
    #[arg(long, default_value_t = 100)]
    watchdog_ms: u16,
    /// How long the loop waits for the MCU's answer to a PWM frame (ms, 1 to 10000, with --rig
    /// serial:DEV).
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
    /// File holding the bearer token every call except health must present (one admin; see
    /// --users for several users with roles).
    #[arg(long)]
    token_file: Option<PathBuf>,
    #[command(flatten)]
    access: super::serve_access::AccessArgs,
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
    model: super::model::ModelArg,
}

impl ServeArgs {
    /// The rig `--rig` names (after the options are checked: the link limits need a valid Ts).
    fn rig(&self, ts: f64, model: Option<&RigModel>) -> Result<RigSpec, CliError> {
        let r = self.rig.as_str();
        if r == "sim" {
            Ok(match model {
                None => RigSpec::Sim,
                Some(m) => RigSpec::SimModel {
                    rig: m.rig_params(),
                    sensors: m.sensor_params(SensorParams::default()),
                },
            })
        } else if let Some(path) = r.strip_prefix("fmu:") {
            let map = tworotor_rig::FmuMapping::parse(self.fmu_map.as_deref().unwrap_or(""))
                .map_err(|e| CliError::Usage(format!("--fmu-map: {e}")))?;
            Ok(RigSpec::Fmu(PathBuf::from(path), map))
        } else if let Some(device) = r.strip_prefix("serial:") {
            Ok(RigSpec::Serial {
                device: Endpoint::parse(device)
                    .map_err(|e| CliError::Usage(format!("--rig {r}: {e}")))?,
                calibration: self.calibration.clone(),
                link: SerialConfig::new(ts, self.watchdog_ms, self.reply_timeout_ms)
                    .map_err(CliError::Usage)?,
            })
        } else {
            Err(CliError::Usage(format!(
                "--rig {r}: expected sim, fmu:PATH or serial:DEV"
            )))
        }
    }

    fn token(&self) -> Result<Option<String>, CliError> {
        let Some(p) = &self.token_file else {
            return Ok(None);
        };
        let t = std::fs::read_to_string(p)
            .map_err(|e| CliError::File(format!("--token-file {}: {e}", p.display())))?;
        let t = t.trim().to_string();
        if t.is_empty() {
            return Err(CliError::Usage(format!(
                "--token-file {}: the file is empty",
                p.display()
            )));
        }
        Ok(Some(t))
    }

    /// The checked options; a bad value is usage.
    fn options(&self) -> Result<ServeOptions, CliError> {
        let model = self.model.load()?;
        if let Some(m) = &model {
            m.check_period(self.ts)?;
        }
        let mut opts = ServeOptions {
            listen: self.listen,
            rig: RigSpec::Sim,
            ts: self.ts,
            time_scale: self.time_scale,
            lease_timeout: Duration::from_millis(self.lease_timeout_ms),
            max_stall_periods: self.max_stall_periods,
            envelope_deg: self.envelope,
            token: self.token()?,
            users: self.access.users.clone(),
            limits: self.access.limits(),
            tls: self
                .tls_cert
                .as_ref()
                .zip(self.tls_key.as_ref())
                .map(|(c, k)| TlsFiles {
                    cert: c.clone(),
                    key: k.clone(),
                    client_ca: self.tls_client_ca.clone(),
                }),
            insecure: self.insecure,
            record: self.record.clone(),
            seed: self.seed,
            model,
        };
        opts.validate()
            .map_err(|e| CliError::Usage(e.to_string()))?;
        opts.rig = self.rig(opts.ts, opts.model.as_ref())?;
        Ok(opts)
    }
}

pub fn run(a: &ServeArgs) -> Result<(), CliError> {
    let opts = a.options()?;
    // What fails from here on (bind, rig, shutdown) fails the job.
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
        .map_err(|e| CliError::Serve(format!("cannot start the async runtime: {e}")))?;
    rt.block_on(serve(opts, &a.rig))
}

async fn serve(opts: ServeOptions, rig: &str) -> Result<(), CliError> {
    let running = tworotor_server::start(opts)
        .await
        .map_err(|e| CliError::Serve(e.to_string()))?;
    say!("tworotor serve: listening on {} (rig {rig})", running.addr);
    if let Some(p) = &running.recording {
        say!("tworotor serve: recording to {}", p.display());
    }
    let n = running.nofile;
    say!(
        "tworotor serve: at most {} connections (open files: soft limit {} raised to {}, hard {})",
        running.connection_cap,
        n.was,
        n.now,
        n.hard
    );
    let why = super::signals::stop_requested()
        .await
        .map_err(CliError::Serve)?;
    eprintln!("tworotor serve: stopping on {why} (motors safe, streams closed, recording flushed)");
    running
        .shutdown(Duration::from_secs(2))
        .await
        .map_err(CliError::Serve)
}
