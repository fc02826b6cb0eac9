//! Calls of a service or method the server does not have: answered UNIMPLEMENTED naming what
//! was asked for (tonic's router answers them with an empty message), from the routes that the
//! served descriptors declare ([`super::reflection::Routes`]).

use super::error::ServerError;
use super::reflection::Routes;
use http::{Method, Request, Response, header};
use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll};
use tonic::body::Body;

/// Why the gRPC call to `path` (`/package.Service/Method`) cannot be routed, if it cannot.
pub fn unroutable(routes: &Routes, path: &str) -> Option<ServerError> {
    let name = path.strip_prefix('/').unwrap_or(path);
    if routes.methods.contains(name) {
        return None;
    }
    let why = match name.split_once('/') {
        Some((svc, method)) if routes.services.contains(svc) => {
            format!("unknown method '{method}' of service '{svc}'")
        }
        Some((svc, _)) => format!("unknown service '{svc}'"),
        None => format!("'{path}' is not a gRPC method path (/package.Service/Method)"),
    };
    Some(ServerError::Unimplemented(format!(
        "{why}: server reflection lists what this server has"
    )))
}

/// The tower layer that answers unknown gRPC calls before they reach tonic's router (inside
/// tonic-web's translation, so that gRPC-Web calls get the same answer).
#[derive(Debug, Clone)]
pub struct KnownRoutesLayer {
    routes: Arc<Routes>,
}

impl KnownRoutesLayer {
    pub fn new(routes: Routes) -> Self {
        KnownRoutesLayer {
            routes: Arc::new(routes),
        }
    }
}

impl<S> tower_layer::Layer<S> for KnownRoutesLayer {
    type Service = KnownRoutes<S>;
    fn layer(&self, inner: S) -> KnownRoutes<S> {
        KnownRoutes {
            inner,
            routes: self.routes.clone(),
        }
    }
}

/// See [`KnownRoutesLayer`].
#[derive(Debug, Clone)]
pub struct KnownRoutes<S> {
    inner: S,
    routes: Arc<Routes>,
}

type BoxFuture<T, E> = Pin<Box<dyn Future<Output = Result<T, E>> + Send>>;

impl<S, B> tower_service::Service<Request<B>> for KnownRoutes<S>
where
    S: tower_service::Service<Request<B>, Response = Response<Body>> + Clone + Send + 'static,
    S::Future: Send + 'static,
    S::Error: Send + 'static,
    B: Send + 'static,
{
    type Response = Response<Body>;
    type Error = S::Error;
    type Future = BoxFuture<Response<Body>, S::Error>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), S::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, req: Request<B>) -> Self::Future {
        let grpc = req.method() == Method::POST
            && req
                .headers()
                .get(header::CONTENT_TYPE)
                .and_then(|v| v.to_str().ok())
                .is_some_and(|v| v.starts_with("application/grpc"));
        if grpc && let Some(e) = unroutable(&self.routes, req.uri().path()) {
            let (parts, ()) = tonic::Status::from(e).into_http::<()>().into_parts();
            let r = Response::from_parts(parts, Body::empty());
            return Box::pin(std::future::ready(Ok(r)));
        }
        Box::pin(self.inner.call(req))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[track_caller]
    fn check(path: &str, want: Option<&str>) {
        let mut r = Routes::default();
        r.services.insert("a.S".into());
        r.methods.insert("a.S/M".into());
        let got = unroutable(&r, path).map(|e| e.to_string());
        match (got, want) {
            (None, None) => {}
            (Some(g), Some(w)) => assert!(g.starts_with(w), "{path}: {g}"),
            (g, w) => panic!("{path}: got {g:?}, want {w:?}"),
        }
    }

    #[test]
    fn an_unknown_call_is_named() {
        check("/a.S/M", None);
        check("/a.S/N", Some("unknown method 'N' of service 'a.S'"));
        check("/b.T/M", Some("unknown service 'b.T'"));
        check("/a.S", Some("'/a.S' is not a gRPC method path"));
    }
}
