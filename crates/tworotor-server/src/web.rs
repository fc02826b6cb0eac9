//! The web console on the gRPC port: the page built from `web/` (embedded in the binary, so
//! `serve` needs no Node.js) answers GET requests, and gRPC-Web (tonic-web) carries the page's
//! calls to the same services, behind the same interceptors, TLS and listen rules as gRPC.
//!
//! Architecture Invariant: the page is one more client, not a trusted one. Nothing here checks
//! or bypasses the token or the lease; every call the page makes reaches the services through
//! `auth` and their own lease checks. No CORS headers are ever sent: only a page served from
//! this origin can call the API from a browser.

use bytes::Bytes;
use http::{HeaderValue, Method, Request, Response, StatusCode, header};
use std::future::Future;
use std::pin::Pin;
use std::task::{Context, Poll};
use tonic::body::Body;

/// The page may load its own script and style, talk to its own origin, and nothing else; no
/// inline script, no framing, no form posts elsewhere.
pub const CSP: &str = "default-src 'none'; script-src 'self'; style-src 'self'; \
    img-src 'self' data: blob:; connect-src 'self'; base-uri 'none'; form-action 'none'; \
    frame-ancestors 'none'";

/// One embedded file of `web/dist` (Vite writes fixed names, see web/vite.config.ts).
struct Asset {
    path: &'static str,
    mime: &'static str,
    body: &'static [u8],
}

macro_rules! dist {
    ($f:literal) => {
        include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/../../web/dist/", $f))
    };
}

const ASSETS: &[Asset] = &[
    Asset {
        path: "/",
        mime: "text/html; charset=utf-8",
        body: dist!("index.html"),
    },
    Asset {
        path: "/assets/console.js",
        mime: "text/javascript; charset=utf-8",
        body: dist!("assets/console.js"),
    },
    Asset {
        path: "/assets/console-heartbeat.js",
        mime: "text/javascript; charset=utf-8",
        body: dist!("assets/console-heartbeat.js"),
    },
    Asset {
        path: "/assets/console.css",
        mime: "text/css; charset=utf-8",
        body: dist!("assets/console.css"),
    },
];

fn asset(path: &str) -> Option<&'static Asset> {
    let path = if path == "/index.html" { "/" } else { path };
    ASSETS.iter().find(|a| a.path == path)
}

/// Answers a GET or HEAD request: an embedded file, or 404. gRPC and gRPC-Web are always POST.
fn page(method: &Method, path: &str) -> Response<Body> {
    let (status, mime, bytes): (_, _, &'static [u8]) = match asset(path) {
        Some(a) => (StatusCode::OK, a.mime, a.body),
        None => (
            StatusCode::NOT_FOUND,
            "text/plain; charset=utf-8",
            b"not found: the console is at /\n",
        ),
    };
    let len = bytes.len();
    let body = if method == Method::HEAD {
        Body::empty()
    } else {
        Body::new(http_body_util::Full::new(Bytes::from_static(bytes)))
    };
    let mut r = Response::new(body);
    *r.status_mut() = status;
    let h = r.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(mime));
    h.insert(header::CONTENT_LENGTH, HeaderValue::from(len));
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CSP),
    );
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    h.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    h.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    r
}

/// The tower layer that puts the page in front of the gRPC routes (outermost, before
/// tonic-web's translation layer).
#[derive(Debug, Clone, Copy, Default)]
pub struct ConsoleLayer;

impl<S> tower_layer::Layer<S> for ConsoleLayer {
    type Service = Console<S>;
    fn layer(&self, inner: S) -> Console<S> {
        Console { inner }
    }
}

/// See [`ConsoleLayer`].
#[derive(Debug, Clone)]
pub struct Console<S> {
    inner: S,
}

type BoxFuture<T, E> = Pin<Box<dyn Future<Output = Result<T, E>> + Send>>;

impl<S, B> tower_service::Service<Request<B>> for Console<S>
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
        if req.method() == Method::GET || req.method() == Method::HEAD {
            let r = page(req.method(), req.uri().path());
            return Box::pin(std::future::ready(Ok(r)));
        }
        Box::pin(self.inner.call(req))
    }
}

/// The server builder with HTTP/1.1 accepted (gRPC-Web from a browser speaks it), the page and
/// the gRPC-Web translation layered in front of every service.
pub fn builder(
    b: tonic::transport::Server,
) -> tonic::transport::Server<
    tower_layer::Stack<
        tonic_web::GrpcWebLayer,
        tower_layer::Stack<ConsoleLayer, tower_layer::Identity>,
    >,
> {
    b.accept_http1(true)
        .layer(ConsoleLayer)
        .layer(tonic_web::GrpcWebLayer::new())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_embedded_file_is_served_with_the_policy() {
        for a in ASSETS {
            let r = page(&Method::GET, a.path);
            assert_eq!(r.status(), StatusCode::OK, "{}", a.path);
            assert!(!a.body.is_empty(), "{} is empty", a.path);
            assert_eq!(r.headers()[header::CONTENT_SECURITY_POLICY], CSP);
            assert_eq!(
                r.headers()[header::CONTENT_LENGTH],
                a.body.len().to_string()
            );
        }
        assert_eq!(page(&Method::GET, "/nope").status(), StatusCode::NOT_FOUND);
        assert_eq!(
            page(&Method::GET, "/index.html").headers()[header::CONTENT_LENGTH],
            ASSETS[0].body.len().to_string()
        );
    }

    #[test]
    fn the_page_loads_only_what_the_policy_allows() {
        let html = std::str::from_utf8(ASSETS[0].body).unwrap_or("");
        assert!(html.contains("src=\"/assets/console.js\""), "{html}");
        assert!(html.contains("href=\"/assets/console.css\""), "{html}");
        // No inline script: the policy would block it.
        assert!(!html.contains("<script>"), "{html}");
        assert!(!CSP.contains('*'));
    }
}
