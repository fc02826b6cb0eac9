//! Accepting connections under the limits of `limits`: each accepted socket takes a slot (at
//! most the cap); TLS, when configured, is done here with the handshake bounded in time; a
//! connection that has not sent [`PREFACE_LEN`] bytes of HTTP (the HTTP/2 preface) by the
//! handshake deadline is closed; and when the cap is reached, the oldest connection that has not
//! spoken yet is closed to make room, so that an idle-connection flood can never keep a real
//! client (an e-stop) out. A connection is refused at the door only when every slot is held by
//! a connection that has spoken.
//!
//! The stream of [`Conn`]s goes to tonic as its incoming connections; tonic puts each
//! connection's [`Peer`] into every request's extensions, where `auth` reads it.

use super::limits::{ConnLimits, PREFACE_LEN};
use super::x509;
use std::collections::VecDeque;
use std::future::Future;
use std::io;
use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{mpsc, oneshot};
use tokio::time::{Instant, Sleep};
use tokio_rustls::TlsAcceptor;
use tokio_stream::wrappers::ReceiverStream;

/// What a call knows of its connection (through the request's extensions).
#[derive(Debug, Clone, Default)]
pub struct Peer {
    pub addr: Option<SocketAddr>,
    /// The verified client certificate's subject (RFC 4514), with mutual TLS.
    pub cert_subject: Option<String>,
}

/// The socket, with or without TLS.
enum Io {
    Plain(TcpStream),
    Tls(Box<tokio_rustls::server::TlsStream<TcpStream>>),
}

macro_rules! delegate {
    ($self:ident, $s:ident => $e:expr) => {
        match &mut *$self {
            Io::Plain($s) => {
                let $s = Pin::new($s);
                $e
            }
            Io::Tls($s) => {
                let $s = Pin::new($s.as_mut());
                $e
            }
        }
    };
}

impl AsyncRead for Io {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        delegate!(self, s => s.poll_read(cx, buf))
    }
}

impl AsyncWrite for Io {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        delegate!(self, s => s.poll_write(cx, buf))
    }
    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        delegate!(self, s => s.poll_flush(cx))
    }
    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        delegate!(self, s => s.poll_shutdown(cx))
    }
    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        delegate!(self, s => s.poll_write_vectored(cx, bufs))
    }
    fn is_write_vectored(&self) -> bool {
        match self {
            Io::Plain(s) => s.is_write_vectored(),
            Io::Tls(s) => s.is_write_vectored(),
        }
    }
}

/// The slots: how many connections are open, and those that have not spoken yet, oldest
/// first, each with the switch that closes it.
#[derive(Debug)]
struct Table {
    open: usize,
    quiet: VecDeque<(u64, oneshot::Sender<()>)>,
    next_id: u64,
    /// Connections closed to make room, and refused at the door (for the warnings).
    evicted: u64,
    refused: u64,
}

#[derive(Debug)]
struct Slots {
    cap: usize,
    table: Mutex<Table>,
}

impl Slots {
    /// A slot for a new connection, closing the oldest quiet one if the cap is reached; `None`
    /// when every slot is held by a connection that has spoken.
    fn admit(self: &Arc<Self>) -> Option<(Slot, oneshot::Receiver<()>)> {
        let mut t = self.table.lock().ok()?;
        if t.open >= self.cap {
            match t.quiet.pop_front() {
                // Its count goes when it closes, a moment later.
                Some((_, close)) => {
                    let _ = close.send(());
                    t.evicted += 1;
                }
                None => {
                    t.refused += 1;
                    return None;
                }
            }
        }
        t.open += 1;
        t.next_id += 1;
        let id = t.next_id;
        let (tx, rx) = oneshot::channel();
        t.quiet.push_back((id, tx));
        Some((
            Slot {
                id,
                slots: self.clone(),
            },
            rx,
        ))
    }

    fn spoke(&self, id: u64) {
        if let Ok(mut t) = self.table.lock() {
            t.quiet.retain(|(i, _)| *i != id);
        }
    }

    fn counts(&self) -> (usize, u64, u64) {
        self.table
            .lock()
            .map_or((0, 0, 0), |t| (t.open, t.evicted, t.refused))
    }
}

/// A connection's slot, given back when the connection closes.
#[derive(Debug)]
struct Slot {
    id: u64,
    slots: Arc<Slots>,
}

impl Drop for Slot {
    fn drop(&mut self) {
        if let Ok(mut t) = self.slots.table.lock() {
            t.open = t.open.saturating_sub(1);
            let id = self.id;
            t.quiet.retain(|(i, _)| *i != id);
        }
    }
}

/// A connection that has not spoken yet: its deadline, the switch that closes it to make
/// room, and the bytes it has sent.
struct Quiet {
    deadline: Pin<Box<Sleep>>,
    close: oneshot::Receiver<()>,
    got: usize,
}

/// An accepted connection, as tonic serves it.
pub struct Conn {
    io: Io,
    peer: Peer,
    quiet: Option<Quiet>,
    slot: Slot,
}

impl std::fmt::Debug for Conn {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Conn")
            .field("peer", &self.peer)
            .field("quiet", &self.quiet.is_some())
            .finish()
    }
}

impl tonic::transport::server::Connected for Conn {
    type ConnectInfo = Peer;
    fn connect_info(&self) -> Peer {
        self.peer.clone()
    }
}

impl AsyncRead for Conn {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let this = &mut *self;
        if let Some(q) = &mut this.quiet {
            // Both register this task's waker, so a quiet connection is closed on time even
            // though it never sends a byte.
            if Pin::new(&mut q.close).poll(cx).is_ready() {
                return Poll::Ready(Err(io::Error::new(
                    io::ErrorKind::ConnectionAborted,
                    "closed to make room: the connection cap was reached and it had not spoken",
                )));
            }
            if q.deadline.as_mut().poll(cx).is_ready() {
                return Poll::Ready(Err(io::Error::new(
                    io::ErrorKind::TimedOut,
                    "no HTTP/2 preface within the handshake timeout",
                )));
            }
        }
        let before = buf.filled().len();
        let r = Pin::new(&mut this.io).poll_read(cx, buf);
        if let (Poll::Ready(Ok(())), Some(q)) = (&r, &mut this.quiet) {
            q.got += buf.filled().len() - before;
            if q.got >= PREFACE_LEN {
                this.slot.slots.spoke(this.slot.id);
                this.quiet = None;
            }
        }
        r
    }
}

impl AsyncWrite for Conn {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.io).poll_write(cx, buf)
    }
    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.io).poll_flush(cx)
    }
    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.io).poll_shutdown(cx)
    }
    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.io).poll_write_vectored(cx, bufs)
    }
    fn is_write_vectored(&self) -> bool {
        self.io.is_write_vectored()
    }
}

/// Rate-limited warnings: at most one per [`WARN_EVERY`].
const WARN_EVERY: Duration = Duration::from_secs(5);

#[derive(Debug, Default)]
struct Warn {
    last: Option<Instant>,
}

impl Warn {
    fn due(&mut self) -> bool {
        let now = Instant::now();
        if self.last.is_some_and(|l| now - l < WARN_EVERY) {
            return false;
        }
        self.last = Some(now);
        true
    }
}

/// The incoming connections of `listener` under `limits` with at most `cap` open; the accept
/// task ends when the stream is dropped (the server stopped).
pub fn incoming(
    listener: TcpListener,
    tls: Option<TlsAcceptor>,
    limits: ConnLimits,
    cap: usize,
) -> ReceiverStream<io::Result<Conn>> {
    let (tx, rx) = mpsc::channel(64);
    let slots = Arc::new(Slots {
        cap,
        table: Mutex::new(Table {
            open: 0,
            quiet: VecDeque::new(),
            next_id: 0,
            evicted: 0,
            refused: 0,
        }),
    });
    tokio::spawn(accept_loop(listener, tls, limits, slots, tx));
    ReceiverStream::new(rx)
}

async fn accept_loop(
    listener: TcpListener,
    tls: Option<TlsAcceptor>,
    limits: ConnLimits,
    slots: Arc<Slots>,
    tx: mpsc::Sender<io::Result<Conn>>,
) {
    let mut accept_warn = Warn::default();
    let mut cap_warn = Warn::default();
    let mut seen_evicted = 0;
    loop {
        let accepted = tokio::select! {
            r = listener.accept() => r,
            _ = tx.closed() => return,
        };
        let (tcp, addr) = match accepted {
            Ok(a) => a,
            Err(e) => {
                // Out of descriptors (EMFILE) or a connection reset before accept: wait a
                // moment and go on; the listener stays.
                if accept_warn.due() {
                    tracing::warn!(target: "tworotor::limits", "accept failed: {e}");
                }
                tokio::select! {
                    _ = tokio::time::sleep(Duration::from_millis(20)) => {}
                    _ = tx.closed() => return,
                }
                continue;
            }
        };
        // The server accepts on its own listener, so tonic's builder settings do not reach
        // these sockets: TCP_NODELAY is set here, or a small reply (an e-stop's) can wait
        // behind a PING ACK for the client's delayed ACK (~40 ms).
        let _ = tcp.set_nodelay(true);
        let Some((slot, close)) = slots.admit() else {
            drop(tcp);
            if cap_warn.due() {
                let (open, _, refused) = slots.counts();
                tracing::warn!(
                    target: "tworotor::limits",
                    "connection refused: {open} connections open, every one past its handshake (--max-connections {}); {refused} refused so far",
                    slots.cap
                );
            }
            continue;
        };
        let (open, evicted, _) = slots.counts();
        if evicted > seen_evicted && cap_warn.due() {
            seen_evicted = evicted;
            tracing::warn!(
                target: "tworotor::limits",
                "connection cap reached ({open} open): closing the oldest connections that have not spoken ({evicted} so far)"
            );
        }
        tokio::spawn(handshake(
            tcp,
            addr,
            tls.clone(),
            limits.handshake_timeout,
            slot,
            close,
            tx.clone(),
        ));
    }
}

/// TLS (when configured) within the deadline, then the connection goes to tonic, still
/// quiet until its preface arrives.
async fn handshake(
    tcp: TcpStream,
    addr: SocketAddr,
    tls: Option<TlsAcceptor>,
    timeout: Duration,
    slot: Slot,
    mut close: oneshot::Receiver<()>,
    tx: mpsc::Sender<io::Result<Conn>>,
) {
    let deadline = Instant::now() + timeout;
    let (io, cert_subject) = match tls {
        None => (Io::Plain(tcp), None),
        Some(acceptor) => {
            let r = tokio::select! {
                r = tokio::time::timeout_at(deadline, acceptor.accept(tcp)) => r,
                _ = &mut close => return,
            };
            let s = match r {
                Ok(Ok(s)) => s,
                Ok(Err(e)) => {
                    tracing::debug!(target: "tworotor::limits", %addr, "TLS handshake failed: {e}");
                    return;
                }
                Err(_) => {
                    tracing::debug!(target: "tworotor::limits", %addr, "no TLS handshake within the handshake timeout");
                    return;
                }
            };
            let subject = s
                .get_ref()
                .1
                .peer_certificates()
                .and_then(|c| c.first())
                .map(|c| x509::subject(c));
            let subject = match subject {
                Some(Ok(s)) => Some(s),
                Some(Err(e)) => {
                    tracing::warn!(target: "tworotor::limits", %addr, "the client certificate's subject does not read: {e}");
                    None
                }
                None => None,
            };
            (Io::Tls(Box::new(s)), subject)
        }
    };
    let conn = Conn {
        io,
        peer: Peer {
            addr: Some(addr),
            cert_subject,
        },
        quiet: Some(Quiet {
            deadline: Box::pin(tokio::time::sleep_until(deadline)),
            close,
            got: 0,
        }),
        slot,
    };
    let _ = tx.send(Ok(conn)).await;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn slots(cap: usize) -> Arc<Slots> {
        Arc::new(Slots {
            cap,
            table: Mutex::new(Table {
                open: 0,
                quiet: VecDeque::new(),
                next_id: 0,
                evicted: 0,
                refused: 0,
            }),
        })
    }

    #[test]
    fn at_the_cap_the_oldest_quiet_connection_makes_room() {
        let s = slots(2);
        let (a, mut a_close) = s.admit().expect("a");
        let (b, mut b_close) = s.admit().expect("b");
        s.spoke(b.id);
        // Full: c closes a (the oldest quiet one), not b (which has spoken).
        let (c, _c_close) = s.admit().expect("c");
        assert_eq!(a_close.try_recv(), Ok(()));
        assert!(b_close.try_recv().is_err());
        drop(a);
        assert_eq!(s.counts().0, 2);
        s.spoke(c.id);
        // Full of connections that have spoken: refused.
        assert!(s.admit().is_none());
        assert_eq!(s.counts(), (2, 1, 1));
        drop(b);
        let (_d, _) = s.admit().expect("room again");
        drop(c);
        assert_eq!(s.counts().0, 1);
    }
}
