//! The server's refusals and the one place that turns them into gRPC statuses.
//!
//! Architecture Invariant: this is the only file of the server that builds a `tonic::Status`;
//! every handler, stream and interceptor returns a [`ServerError`] and converts it here.

use super::control_loop::{Cut, LoopError};
use tonic::Status;

/// The binary trailer of a [`ServerError::LeaseHeld`] refusal: the holder's name (UTF-8).
pub const LEASE_HOLDER_KEY: &str = "tworotor-lease-holder-bin";

/// A refused request; each maps to one gRPC status code.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ServerError {
    #[error("{0}")]
    InvalidArgument(String),
    #[error("{0}")]
    FailedPrecondition(String),
    #[error("{0}")]
    PermissionDenied(String),
    #[error("{0}")]
    Unauthenticated(String),
    #[error("{0}")]
    Unavailable(String),
    #[error("{0}")]
    Aborted(String),
    #[error("{0}")]
    Cancelled(String),
    /// Too many failed authentications from the caller's address (RESOURCE_EXHAUSTED).
    #[error("{0}")]
    Throttled(String),
    /// A call of a service or method the server does not have (named).
    #[error("{0}")]
    Unimplemented(String),
    /// The control lease is held by another live client (named): FAILED_PRECONDITION, with
    /// the holder also in the [`LEASE_HOLDER_KEY`] trailer so that a client can say how to take
    /// it in its own words without reading this message.
    #[error(
        "another client holds the control lease ('{0}'); acquire it with takeover = true to take it"
    )]
    LeaseHeld(String),
    #[error("{0}")]
    Startup(String),
}

impl From<ServerError> for Status {
    fn from(e: ServerError) -> Status {
        let text = e.to_string();
        match e {
            ServerError::InvalidArgument(m) => Status::invalid_argument(m),
            ServerError::FailedPrecondition(m) => Status::failed_precondition(m),
            ServerError::PermissionDenied(m) => Status::permission_denied(m),
            ServerError::Unauthenticated(m) => Status::unauthenticated(m),
            ServerError::Unavailable(m) => Status::unavailable(m),
            ServerError::Aborted(m) => Status::aborted(m),
            ServerError::Cancelled(m) => Status::cancelled(m),
            ServerError::Throttled(m) => Status::resource_exhausted(m),
            ServerError::Unimplemented(m) => Status::unimplemented(m),
            ServerError::LeaseHeld(who) => {
                let mut md = tonic::metadata::MetadataMap::new();
                md.insert_bin(
                    LEASE_HOLDER_KEY,
                    tonic::metadata::MetadataValue::from_bytes(who.as_bytes()),
                );
                Status::with_metadata(tonic::Code::FailedPrecondition, text, md)
            }
            ServerError::Startup(m) => Status::internal(m),
        }
    }
}

/// A refusal as a whole HTTP response (a trailers-only gRPC reply), for the layers in front of
/// the services (`auth`).
pub fn response(e: ServerError) -> http::Response<tonic::body::Body> {
    Status::from(e).into_http()
}

/// A refusal as the trailers that end a response already under way (a stream cut by `auth`).
pub fn trailers(e: ServerError) -> http::HeaderMap {
    let mut h = http::HeaderMap::new();
    // Only a message that cannot be a header value fails here, and ours are text.
    let _ = Status::from(e).add_header(&mut h);
    h
}

/// The outcome a response's headers carry: `None` for a reply under way (the handler answered
/// OK or started its stream), else the code and message of a trailers-only refusal.
pub fn outcome(headers: &http::HeaderMap) -> Option<(tonic::Code, String)> {
    Status::from_header_map(headers).map(|s| (s.code(), s.message().to_string()))
}

impl From<LoopError> for ServerError {
    fn from(e: LoopError) -> Self {
        match e {
            LoopError::Precondition(m) | LoopError::Failed(m) => ServerError::FailedPrecondition(m),
            LoopError::Invalid(m) => ServerError::InvalidArgument(m),
            LoopError::Unavailable(m) => ServerError::Unavailable(m),
        }
    }
}

impl ServerError {
    /// How a sequence stream cut at `step` ends: ABORTED (stopped by something else: an
    /// e-stop, a safety rule, a disarm, the lease), CANCELLED (by its client), UNAVAILABLE (the
    /// server is shutting down); the message names the cause.
    pub fn sequence_cut(step: u32, why: Cut) -> Self {
        match why {
            Cut::Aborted(c) => {
                ServerError::Aborted(format!("the sequence was aborted at step {step}: {c}"))
            }
            Cut::Cancelled(c) => {
                ServerError::Cancelled(format!("the sequence was cancelled at step {step}: {c}"))
            }
            Cut::Unavailable(c) => {
                ServerError::Unavailable(format!("the sequence was cut at step {step}: {c}"))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    /// The invariant of this file: no other server source builds a `Status` (they convert a
    /// `ServerError`).
    #[test]
    fn only_error_rs_builds_a_status() {
        fn walk(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
            for e in std::fs::read_dir(dir).expect("src").flatten() {
                let p = e.path();
                if p.is_dir() {
                    walk(&p, out);
                } else if p.extension().is_some_and(|x| x == "rs") {
                    out.push(p);
                }
            }
        }
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
        let mut files = Vec::new();
        walk(&root, &mut files);
        assert!(files.len() > 10, "{files:?}");
        let builders = [
            "Status::new(",
            "Status::with_metadata(",
            "Status::with_details(",
            "Status::invalid_argument(",
            "Status::failed_precondition(",
            "Status::permission_denied(",
            "Status::unauthenticated(",
            "Status::unavailable(",
            "Status::aborted(",
            "Status::internal(",
            "Status::unknown(",
            "Status::not_found(",
            "Status::cancelled(",
            "Status::deadline_exceeded(",
            "Status::resource_exhausted(",
            "Status::unimplemented(",
        ];
        for f in files.iter().filter(|f| !f.ends_with("error.rs")) {
            let text = std::fs::read_to_string(f).expect("read");
            for b in builders {
                assert!(!text.contains(b), "{} builds a Status ({b})", f.display());
            }
        }
    }
}
