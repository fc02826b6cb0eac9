//! What `tworotor serve` is told ([`ServeOptions`]) and the checks of those options, made once
//! before anything starts.

use super::error::ServerError;
use super::limits::ConnLimits;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;
use tworotor_rig::RigSpec;

/// The default stall limit (`--max-stall-periods`): 25 wall-clock periods of Ts / time scale
/// (0.61 s at the paper's Ts = 0.0243 s and time scale 1).
pub const MAX_STALL_PERIODS: u32 = 25;

/// TLS material.
#[derive(Debug, Clone)]
pub struct TlsFiles {
    pub cert: PathBuf,
    pub key: PathBuf,
    pub client_ca: Option<PathBuf>,
}

/// Everything `serve` needs.
#[derive(Debug, Clone)]
pub struct ServeOptions {
    pub listen: SocketAddr,
    pub rig: RigSpec,
    pub ts: f64,
    pub time_scale: f64,
    pub lease_timeout: Duration,
    /// A driving rig disarms when a period starts more than this many periods (N x Ts of
    /// wall-clock time) late.
    pub max_stall_periods: u32,
    pub envelope_deg: f64,
    /// The single bearer token (`--token-file`): one admin.
    pub token: Option<String>,
    /// The users file (`--users`): names, roles and credentials; re-read on SIGHUP.
    pub users: Option<PathBuf>,
    pub tls: Option<TlsFiles>,
    /// Connection caps and timeouts.
    pub limits: ConnLimits,
    pub insecure: bool,
    pub record: Option<PathBuf>,
    pub seed: u64,
    /// The rig model DesignGains designs for when a request brings none (`serve --model`);
    /// None: Table 2.
    pub model: Option<tworotor_core::rig_model::RigModel>,
}

impl Default for ServeOptions {
    fn default() -> Self {
        ServeOptions {
            listen: SocketAddr::from(([127, 0, 0, 1], 50051)),
            rig: RigSpec::Sim,
            ts: tworotor_core::TS_PAPER,
            time_scale: 1.0,
            lease_timeout: Duration::from_millis(300),
            max_stall_periods: MAX_STALL_PERIODS,
            envelope_deg: 30.0,
            token: None,
            users: None,
            tls: None,
            limits: ConnLimits::default(),
            insecure: false,
            record: None,
            seed: 1,
            model: None,
        }
    }
}

impl ServeOptions {
    /// Checks every option; the error names the flag and its range.
    pub fn validate(&self) -> Result<(), ServerError> {
        let bad = |m: String| Err(ServerError::Startup(m));
        if !(self.time_scale.is_finite() && self.time_scale > 0.0 && self.time_scale <= 1000.0) {
            return bad(format!(
                "--time-scale {}: must be in (0, 1000]",
                self.time_scale
            ));
        }
        if !(self.ts.is_finite() && (0.001..=1.0).contains(&self.ts)) {
            return bad(format!(
                "--ts {}: must be in [0.001, 1] s (up to 1 kHz)",
                self.ts
            ));
        }
        if !(self.envelope_deg.is_finite() && self.envelope_deg > 0.0 && self.envelope_deg <= 90.0)
        {
            return bad(format!(
                "--envelope {}: must be in (0, 90] deg",
                self.envelope_deg
            ));
        }
        if self.lease_timeout < Duration::from_millis(20)
            || self.lease_timeout > Duration::from_secs(60)
        {
            return bad(format!(
                "--lease-timeout-ms {}: must be in [20, 60000]",
                self.lease_timeout.as_millis()
            ));
        }
        if !(1..=10_000).contains(&self.max_stall_periods) {
            return bad(format!(
                "--max-stall-periods {}: must be in [1, 10000]",
                self.max_stall_periods
            ));
        }
        if self.token.is_some() && self.users.is_some() {
            return bad(
                "--token-file and --users: give one (the token file is one admin; a users file can hold an admin too, see `tworotor user add`)".into(),
            );
        }
        self.limits.validate().map_err(ServerError::Startup)?;
        let protected = (self.token.is_some() || self.users.is_some()) && self.tls.is_some();
        if !(self.listen.ip().is_loopback() || protected || self.insecure) {
            return bad(format!(
                "refusing to listen on {} without both credentials (--users or --token-file) and TLS (--tls-cert/--tls-key); pass --insecure to override",
                self.listen
            ));
        }
        Ok(())
    }

    /// Loop periods per wall-clock second.
    pub fn loop_rate_hz(&self) -> f64 {
        self.time_scale / self.ts
    }
}
