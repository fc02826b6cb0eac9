//! The flags of `serve` that decide who may connect and how much: the users file and the
//! connection limits (see the server's `limits` for why each exists).

use clap::Args;
use std::path::PathBuf;
use std::time::Duration;
use tworotor_server::limits::ConnLimits;

/// Flattened into `serve`'s arguments.
#[derive(Debug, Args)]
pub struct AccessArgs {
    /// Users file: names, roles (observer, operator, admin) and token hashes or client
    /// certificate subjects (`tworotor user add` writes it). Re-read on SIGHUP and when it
    /// changes; a bad file is refused and the users in force stay.
    #[arg(long, conflicts_with = "token_file")]
    pub users: Option<PathBuf>,
    /// Connections open at once (capped further to the open-file limit less 64); at the cap the
    /// oldest connection that has not sent its HTTP/2 preface is closed for a new one.
    #[arg(long, default_value_t = ConnLimits::default().max_connections)]
    pub max_connections: usize,
    /// A connection that has not finished its TLS handshake and sent its HTTP/2 preface within
    /// this long is closed (ms).
    #[arg(long, default_value_t = ConnLimits::default().handshake_timeout.as_millis() as u64)]
    pub handshake_timeout_ms: u64,
    /// Concurrent calls (HTTP/2 streams) per connection.
    #[arg(long, default_value_t = ConnLimits::default().max_streams_per_connection)]
    pub max_streams_per_connection: u32,
}

impl AccessArgs {
    /// The connection limits these flags give.
    pub fn limits(&self) -> ConnLimits {
        ConnLimits {
            max_connections: self.max_connections,
            handshake_timeout: Duration::from_millis(self.handshake_timeout_ms),
            max_streams_per_connection: self.max_streams_per_connection,
        }
    }
}
