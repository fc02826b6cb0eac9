//! Authentication and authorization of every call: one tower layer in front of all services
//! (inside the gRPC-Web translation, so the console's calls pass it too). For each call it
//! identifies the caller by bearer token or TLS client certificate (`users`), checks the role
//! the method needs (`roles`, before any handler or lease check), writes the audit record of
//! every call that changes something (`audit`), hands the handler the [`Caller`] in the
//! request's extensions, and ends the call, stream or not, the moment a reload removes or
//! changes the caller's user. Health is open; everything else needs a user when authentication
//! is on.
//!
//! Credentials are checked as soon as a call arrives; only a failure's answer is held back
//! (`throttle`: per peer address, after a burst), and an address whose queue of held answers
//! is full is refused unchecked. So a valid caller is not slowed by someone else's guesses.

use super::audit::{self, Audit, AuditRecord};
use super::bearer;
use super::conn::Peer;
use super::error::{self, ServerError};
use super::roles::{self, Role};
use super::throttle::Throttle;
use super::users::{Directory, User, Users};
use bytes::Bytes;
use http_body_util::BodyExt;
use serde_json::{Value, json};
use std::future::Future;
use std::net::{IpAddr, SocketAddr};
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::time::{Duration, Instant};
use tokio::sync::watch;
use tonic::body::Body;

/// The largest request body of an audited call (read whole to be recorded): a 1,000-step
/// sequence is about 20 kB.
const MAX_AUDITED_BODY: usize = 1 << 20;

/// How the caller was identified.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Credential {
    /// No authentication configured: a loopback server without --users or --token-file.
    None,
    Token,
    Certificate,
}

impl Credential {
    pub fn name(self) -> &'static str {
        match self {
            Credential::None => "none",
            Credential::Token => "token",
            Credential::Certificate => "certificate",
        }
    }
}

/// Who is calling, as `auth` established it (in every request's extensions).
#[derive(Debug, Clone)]
pub struct Caller {
    /// The authenticated user name; empty without authentication.
    pub name: String,
    pub role: Role,
    pub credential: Credential,
    pub peer: Option<SocketAddr>,
    /// The user's entry and the users in force, to notice its removal.
    user: Option<User>,
    users: Option<watch::Receiver<Arc<Users>>>,
}

impl Caller {
    /// Every caller of a server without authentication: admin, unnamed.
    fn anonymous(peer: Option<SocketAddr>) -> Caller {
        Caller {
            name: String::new(),
            role: Role::Admin,
            credential: Credential::None,
            peer,
            user: None,
            users: None,
        }
    }

    /// The caller of a request that passed `auth`. (A request that did not, which `start`
    /// never serves, would get the least power.)
    pub fn of<T>(req: &tonic::Request<T>) -> Caller {
        req.extensions().get::<Caller>().cloned().unwrap_or(Caller {
            role: Role::Observer,
            ..Caller::anonymous(None)
        })
    }

    /// The name the lease holder is shown by: the authenticated name; the name the client
    /// chose only when nobody is authenticated.
    pub fn holder_name(&self, client_name: &str) -> String {
        if self.credential == Credential::None {
            client_name.to_string()
        } else {
            self.name.clone()
        }
    }

    /// Whether the caller's user is still one of `users`, unchanged (always, without
    /// authentication).
    pub fn still_in(&self, users: &Users) -> bool {
        self.user.as_ref().is_none_or(|u| users.contains(u))
    }

    /// Resolves when a reload removes or changes the caller's user (never without
    /// authentication), with the refusal that ends its calls.
    pub fn revoked(&self) -> impl Future<Output = ServerError> + Send + 'static {
        let user = self.user.clone();
        let users = self.users.clone();
        async move {
            let (Some(user), Some(mut users)) = (user, users) else {
                return std::future::pending().await;
            };
            loop {
                if !users.borrow_and_update().contains(&user) {
                    return ServerError::Unauthenticated(format!(
                        "user '{}' was removed from the users file (or its role or credential changed): its calls and lease ended",
                        user.name
                    ));
                }
                if users.changed().await.is_err() {
                    return std::future::pending().await;
                }
            }
        }
    }
}

/// What the layer shares between calls.
#[derive(Debug)]
pub struct CallGate {
    pub dir: Arc<Directory>,
    throttle: Throttle,
    audit: Audit,
    /// Calls refused unchecked by the throttle since the last warning, and when that was.
    throttled: Mutex<(u64, Option<Instant>)>,
}

impl CallGate {
    pub fn new(dir: Arc<Directory>, audit: Audit) -> CallGate {
        CallGate {
            dir,
            throttle: Throttle::default(),
            audit,
            throttled: Mutex::new((0, None)),
        }
    }

    /// Identifies the caller: a bearer token if one is sent, else the client certificate.
    fn authenticate(&self, headers: &http::HeaderMap, peer: &Peer) -> Result<Caller, ServerError> {
        if !self.dir.enabled() {
            return Ok(Caller::anonymous(peer.addr));
        }
        let users = self.dir.current();
        let (user, credential) = match headers.get("authorization") {
            Some(v) => {
                let token = bearer::token(v)?;
                let u = users
                    .by_token(token)
                    .ok_or_else(|| ServerError::Unauthenticated("invalid bearer token".into()))?;
                (u.clone(), Credential::Token)
            }
            None => match &peer.cert_subject {
                Some(s) => {
                    let u = users.by_subject(s).ok_or_else(|| {
                        ServerError::Unauthenticated(format!(
                            "no user has the client certificate subject '{s}' (and no bearer token was sent)"
                        ))
                    })?;
                    (u.clone(), Credential::Certificate)
                }
                None => {
                    return Err(ServerError::Unauthenticated(format!(
                        "missing authorization metadata: {}",
                        bearer::HOW
                    )));
                }
            },
        };
        Ok(Caller {
            name: user.name.clone(),
            role: user.role,
            credential,
            peer: peer.addr,
            user: Some(user),
            users: Some(self.dir.watch()),
        })
    }

    /// Counts a call the throttle refused unchecked; warns at most every 5 s.
    fn note_throttled(&self, ip: IpAddr) {
        if let Ok(mut t) = self.throttled.lock() {
            t.0 += 1;
            let now = Instant::now();
            if t.1.is_none_or(|l| now - l >= Duration::from_secs(5)) {
                tracing::warn!(
                    target: "tworotor::audit",
                    "{} calls refused unchecked after too many failed authentications (latest from {ip})",
                    t.0
                );
                *t = (0, Some(now));
            }
        }
    }

    fn record(
        &self,
        path: &str,
        who: Option<&Caller>,
        credential: Credential,
        peer: &Peer,
        request: Value,
        result: (tonic::Code, String),
    ) {
        self.audit.write(AuditRecord {
            wall_time_unix_ns: super::control_loop::wall_ns(),
            user: who.map(|c| c.name.clone()).unwrap_or_default(),
            role: who.map(|c| c.role.name().to_string()).unwrap_or_default(),
            credential: credential.name().into(),
            peer: peer.addr.map(|a| a.to_string()).unwrap_or_default(),
            method: path.into(),
            request,
            result: audit::code_name(result.0).into(),
            message: result.1,
        });
    }

    /// One call, from its arrival to its response.
    async fn handle<S>(
        self: Arc<Self>,
        req: http::Request<Body>,
        mut inner: S,
    ) -> Result<http::Response<Body>, S::Error>
    where
        S: tower_service::Service<http::Request<Body>, Response = http::Response<Body>>,
    {
        let path = req.uri().path().to_string();
        if roles::is_open(&path) {
            return inner.call(req).await;
        }
        let peer = req.extensions().get::<Peer>().cloned().unwrap_or_default();
        let ip = peer.addr.map_or(IpAddr::from([0, 0, 0, 0]), |a| a.ip());
        if let Err(behind) = self.throttle.admit(ip, Instant::now()) {
            self.note_throttled(ip);
            return Ok(error::response(ServerError::Throttled(format!(
                "too many failed authentications from {ip}: try again in {:.0} s",
                behind.as_secs_f64().ceil()
            ))));
        }
        let rule = roles::rule(&path);
        let attempted = if req.headers().contains_key("authorization") {
            Credential::Token
        } else if peer.cert_subject.is_some() {
            Credential::Certificate
        } else {
            Credential::None
        };
        let caller = match self.authenticate(req.headers(), &peer) {
            Ok(c) => c,
            Err(e) => {
                let hold = self.throttle.failed(ip, Instant::now());
                let st = (tonic::Code::Unauthenticated, e.to_string());
                self.record(&path, None, attempted, &peer, json!({}), st);
                tokio::time::sleep(hold).await;
                return Ok(error::response(e));
            }
        };
        let audited = rule.is_some_and(|r| r.audited);
        let (mut req, fields) = if audited {
            match buffer(req, &path).await {
                Ok(r) => r,
                Err(e) => return Ok(error::response(e)),
            }
        } else {
            (req, Value::Null)
        };
        if let Some(rule) = rule {
            let need = roles::need(rule, &fields);
            if let Err(e) = roles::check(&path, need, caller.role, &caller.name) {
                if audited {
                    let st = (tonic::Code::PermissionDenied, e.to_string());
                    self.record(&path, Some(&caller), caller.credential, &peer, fields, st);
                }
                return Ok(error::response(e));
            }
        }
        req.extensions_mut().insert(caller.clone());
        let resp = tokio::select! {
            r = inner.call(req) => r?,
            e = caller.revoked() => {
                if audited {
                    let st = (tonic::Code::Unauthenticated, e.to_string());
                    self.record(&path, Some(&caller), caller.credential, &peer, fields, st);
                }
                return Ok(error::response(e));
            }
        };
        if audited {
            let st = error::outcome(resp.headers()).unwrap_or((tonic::Code::Ok, String::new()));
            self.record(&path, Some(&caller), caller.credential, &peer, fields, st);
        }
        if !self.dir.enabled() {
            return Ok(resp);
        }
        let revoked = Box::pin(caller.revoked());
        Ok(resp.map(|b| {
            Body::new(Revocable {
                inner: b,
                revoked,
                ended: false,
            })
        }))
    }
}

/// Reads an audited call's request whole, for its fields; hands the handler the same bytes.
async fn buffer(
    req: http::Request<Body>,
    path: &str,
) -> Result<(http::Request<Body>, Value), ServerError> {
    let (parts, body) = req.into_parts();
    let bytes = http_body_util::Limited::new(body, MAX_AUDITED_BODY)
        .collect()
        .await
        .map_err(|e| {
            ServerError::InvalidArgument(format!(
                "the request could not be read (at most {MAX_AUDITED_BODY} bytes): {e}"
            ))
        })?
        .to_bytes();
    let fields = match audit::unframe(&bytes) {
        Some(m) => audit::request_fields(path, m),
        None => json!({ "undecodable": "not one uncompressed gRPC message" }),
    };
    let body = Body::new(http_body_util::Full::new(bytes));
    Ok((http::Request::from_parts(parts, body), fields))
}

/// A response body that ends with the revocation's status the moment the caller's user goes.
struct Revocable {
    inner: Body,
    revoked: Pin<Box<dyn Future<Output = ServerError> + Send>>,
    ended: bool,
}

impl http_body::Body for Revocable {
    type Data = Bytes;
    type Error = tonic::Status;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<http_body::Frame<Bytes>, Self::Error>>> {
        let this = &mut *self;
        if this.ended {
            return Poll::Ready(None);
        }
        if let Poll::Ready(e) = this.revoked.as_mut().poll(cx) {
            this.ended = true;
            return Poll::Ready(Some(Ok(http_body::Frame::trailers(error::trailers(e)))));
        }
        let r = Pin::new(&mut this.inner).poll_frame(cx);
        if let Poll::Ready(None) = r {
            this.ended = true;
        }
        r
    }

    fn is_end_stream(&self) -> bool {
        self.ended || self.inner.is_end_stream()
    }

    fn size_hint(&self) -> http_body::SizeHint {
        self.inner.size_hint()
    }
}

/// The layer (see the module's doc).
#[derive(Debug, Clone)]
pub struct AuthLayer {
    pub gate: Arc<CallGate>,
}

impl<S> tower_layer::Layer<S> for AuthLayer {
    type Service = AuthService<S>;
    fn layer(&self, inner: S) -> AuthService<S> {
        AuthService {
            inner,
            gate: self.gate.clone(),
        }
    }
}

/// See [`AuthLayer`].
#[derive(Debug, Clone)]
pub struct AuthService<S> {
    inner: S,
    gate: Arc<CallGate>,
}

type BoxFuture<T, E> = Pin<Box<dyn Future<Output = Result<T, E>> + Send>>;

impl<S> tower_service::Service<http::Request<Body>> for AuthService<S>
where
    S: tower_service::Service<http::Request<Body>, Response = http::Response<Body>>
        + Clone
        + Send
        + 'static,
    S::Future: Send + 'static,
    S::Error: Send + 'static,
{
    type Response = http::Response<Body>;
    type Error = S::Error;
    type Future = BoxFuture<http::Response<Body>, S::Error>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), S::Error>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, req: http::Request<Body>) -> Self::Future {
        // The service that was polled ready handles this call; a clone takes its place.
        let clone = self.inner.clone();
        let inner = std::mem::replace(&mut self.inner, clone);
        Box::pin(self.gate.clone().handle(req, inner))
    }
}
