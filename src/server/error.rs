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
