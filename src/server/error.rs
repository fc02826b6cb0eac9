//! The server's refusals and the one place that turns them into gRPC statuses.
//!
//! Architecture Invariant: this is the only file of the server that builds a `tonic::Status`;
//! every handler, stream and interceptor returns a [`ServerError`] and converts it here.

use super::control_loop::LoopError;
use tonic::Status;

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
    Startup(String),
}

impl From<ServerError> for Status {
    fn from(e: ServerError) -> Status {
        match e {
            ServerError::InvalidArgument(m) => Status::invalid_argument(m),
            ServerError::FailedPrecondition(m) => Status::failed_precondition(m),
            ServerError::PermissionDenied(m) => Status::permission_denied(m),
            ServerError::Unauthenticated(m) => Status::unauthenticated(m),
            ServerError::Unavailable(m) => Status::unavailable(m),
            ServerError::Aborted(m) => Status::aborted(m),
            ServerError::Startup(m) => Status::internal(m),
        }
    }
}

impl From<LoopError> for ServerError {
    fn from(e: LoopError) -> Self {
        match e {
            LoopError::Precondition(m) => ServerError::FailedPrecondition(m),
            LoopError::Invalid(m) => ServerError::InvalidArgument(m),
            LoopError::Unavailable(m) => ServerError::Unavailable(m),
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
            for e in std::fs::read_dir(dir).expect("src/server").flatten() {
                let p = e.path();
                if p.is_dir() {
                    walk(&p, out);
                } else if p.extension().is_some_and(|x| x == "rs") {
                    out.push(p);
                }
            }
        }
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src/server");
        let mut files = Vec::new();
        walk(&root, &mut files);
        assert!(files.len() > 10, "{files:?}");
        let builders = [
            "Status::new(",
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
