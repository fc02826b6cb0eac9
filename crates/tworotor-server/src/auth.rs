//! Bearer-token authentication: the interceptor every service sits behind when the server has a
//! token (`serve --token-file`).

use super::error::ServerError;
use std::sync::Arc;
use tonic::{Request, Status};

/// Compares two byte strings in time that depends only on their lengths.
pub fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// Checks a request's bearer token against `token`.
fn check(token: &str, req: &Request<()>) -> Result<(), ServerError> {
    let got = req
        .metadata()
        .get("authorization")
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    let presented = got.strip_prefix("Bearer ").unwrap_or("");
    if constant_time_eq(presented.as_bytes(), token.as_bytes()) {
        Ok(())
    } else if got.is_empty() {
        Err(ServerError::Unauthenticated(
            "missing authorization metadata: send 'authorization: Bearer <token>'".into(),
        ))
    } else {
        Err(ServerError::Unauthenticated("invalid bearer token".into()))
    }
}

/// The interceptor: lets every request through without a token, else only those bearing it.
pub fn interceptor(
    token: Option<Arc<String>>,
) -> impl Fn(Request<()>) -> Result<Request<()>, Status> + Clone {
    move |req: Request<()>| match &token {
        None => Ok(req),
        Some(t) => check(t, &req).map(|()| req).map_err(Status::from),
    }
}
