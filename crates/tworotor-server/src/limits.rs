//! The limits that keep a connection flood from locking the operator out, and the
//! file-descriptor budget they fit in. `conn` enforces the connection limits, `lib` hands the
//! HTTP/2 ones to tonic.
//!
//! Why these: every accepted socket costs a descriptor, and a process that runs out of them can
//! accept nothing, the e-stop's connection included. So the soft limit is raised to the hard
//! one at start (as Go's runtime does), connections are capped below it, a connection that
//! has not sent its HTTP/2 preface (or finished its TLS handshake) within the handshake timeout
//! is closed, and when the cap is reached the oldest connection that has not spoken yet makes
//! room for the new one.

use std::time::Duration;

/// Descriptors kept free below the open-file limit for everything that is not a connection
/// (the recording, the rig's device, the runtime's own, a users-file reload).
pub const FD_RESERVE: u64 = 64;

/// HTTP/2 pings to an idle connection, and how long its answer may take before the connection
/// is closed: a peer that vanished without a FIN does not hold a slot forever.
pub const KEEPALIVE_INTERVAL: Duration = Duration::from_secs(20);
pub const KEEPALIVE_TIMEOUT: Duration = Duration::from_secs(10);

/// The bytes a connection must send within the handshake timeout: the length of the HTTP/2
/// client preface (an HTTP/1.1 request line and headers for gRPC-Web are longer).
pub const PREFACE_LEN: usize = 24;

/// The connection limits (`serve --max-connections`, `--handshake-timeout-ms`,
/// `--max-streams-per-connection`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConnLimits {
    /// Connections open at once (further capped to the open-file limit less [`FD_RESERVE`]).
    pub max_connections: usize,
    /// Time from accept to the TLS handshake done and the HTTP/2 preface received.
    pub handshake_timeout: Duration,
    /// Concurrent HTTP/2 streams (calls) per connection.
    pub max_streams_per_connection: u32,
}

impl Default for ConnLimits {
    fn default() -> Self {
        ConnLimits {
            max_connections: 512,
            handshake_timeout: Duration::from_secs(3),
            max_streams_per_connection: 128,
        }
    }
}

impl ConnLimits {
    /// Checks each limit; the error names the flag and its range.
    pub fn validate(&self) -> Result<(), String> {
        if !(1..=100_000).contains(&self.max_connections) {
            return Err(format!(
                "--max-connections {}: must be in [1, 100000]",
                self.max_connections
            ));
        }
        let ms = self.handshake_timeout.as_millis();
        if !(100..=60_000).contains(&ms) {
            return Err(format!(
                "--handshake-timeout-ms {ms}: must be in [100, 60000]"
            ));
        }
        if !(1..=10_000).contains(&self.max_streams_per_connection) {
            return Err(format!(
                "--max-streams-per-connection {}: must be in [1, 10000]",
                self.max_streams_per_connection
            ));
        }
        Ok(())
    }

    /// The connection cap under an open-file limit of `nofile`.
    pub fn cap(&self, nofile: u64) -> usize {
        let budget = nofile.saturating_sub(FD_RESERVE).max(1);
        self.max_connections
            .min(usize::try_from(budget).unwrap_or(usize::MAX))
    }
}

/// The process's open-file limits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NoFile {
    /// The soft limit found at start.
    pub was: u64,
    /// The soft limit now (the hard limit, if raising it worked).
    pub now: u64,
    pub hard: u64,
}

/// Raises the soft open-file limit to the hard one.
#[cfg(unix)]
pub fn raise_nofile() -> Result<NoFile, String> {
    let mut l = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes one rlimit into the valid, initialized struct we pass.
    if unsafe { libc::getrlimit(libc::RLIMIT_NOFILE, &mut l) } != 0 {
        return Err(format!(
            "getrlimit(RLIMIT_NOFILE): {}",
            std::io::Error::last_os_error()
        ));
    }
    let was = l.rlim_cur;
    if l.rlim_cur < l.rlim_max {
        let raised = libc::rlimit {
            rlim_cur: l.rlim_max,
            rlim_max: l.rlim_max,
        };
        // SAFETY: setrlimit reads the valid rlimit we pass; raising the soft limit up to the
        // hard one needs no privilege.
        if unsafe { libc::setrlimit(libc::RLIMIT_NOFILE, &raised) } == 0 {
            l.rlim_cur = l.rlim_max;
        }
    }
    Ok(NoFile {
        was,
        now: l.rlim_cur,
        hard: l.rlim_max,
    })
}

/// Windows has no per-process limit that sockets count against (its C runtime's descriptor
/// table is not where they live): the cap is `--max-connections` alone.
#[cfg(not(unix))]
pub fn raise_nofile() -> Result<NoFile, String> {
    Ok(NoFile {
        was: u64::MAX,
        now: u64::MAX,
        hard: u64::MAX,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cap_stays_below_the_open_file_limit() {
        let l = ConnLimits::default();
        assert_eq!(l.cap(1024), 512);
        assert_eq!(l.cap(300), 300 - FD_RESERVE as usize);
        assert_eq!(l.cap(10), 1, "never zero");
        let big = ConnLimits {
            max_connections: 5000,
            ..l
        };
        assert_eq!(big.cap(1024), 960);
        assert_eq!(big.cap(1 << 20), 5000);
    }

    #[test]
    fn limits_outside_their_range_name_the_flag() {
        let bad = [
            (
                ConnLimits {
                    max_connections: 0,
                    ..ConnLimits::default()
                },
                "--max-connections",
            ),
            (
                ConnLimits {
                    handshake_timeout: Duration::from_millis(50),
                    ..ConnLimits::default()
                },
                "--handshake-timeout-ms",
            ),
            (
                ConnLimits {
                    max_streams_per_connection: 0,
                    ..ConnLimits::default()
                },
                "--max-streams-per-connection",
            ),
        ];
        for (l, flag) in bad {
            assert!(l.validate().expect_err(flag).contains(flag));
        }
        assert!(ConnLimits::default().validate().is_ok());
    }
}
