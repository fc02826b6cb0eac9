//! The firmware emulator's end of the link, its "UART": a pseudo-terminal behind a symlink that
//! the host opens as its serial device (Unix), or a TCP listener that the host connects to with
//! `tcp:HOST:PORT` (every platform; the only kind on Windows, which has no pseudo-terminals).
//!
//! Both behave as a UART does: bytes from the host arrive with a bounded wait, a frame written
//! while nobody reads (no host connected, or its buffer full) is lost whole, and a host that
//! goes and comes back finds the same MCU.

use crate::link_endpoint::Endpoint;
use std::io::{self, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Duration;

/// How long a frame may wait for room in a TCP host's receive window before it is lost.
const WRITE_TIMEOUT: Duration = Duration::from_millis(20);

/// The emulator's open link.
#[derive(Debug)]
pub(crate) enum Uart {
    #[cfg(unix)]
    Pty {
        pty: crate::pty::Pty,
        /// The symlink to the pty's slave, removed when the link closes.
        link: std::path::PathBuf,
    },
    Tcp(TcpUart),
}

impl Uart {
    /// Opens the emulator's end of `ep`: a pty linked from the path, or a listener on the TCP
    /// address (port 0: any free port, which [`Uart::endpoint`] then names).
    pub(crate) fn open(ep: &Endpoint) -> Result<Uart, String> {
        match ep {
            #[cfg(unix)]
            Endpoint::Serial(link) => {
                let pty = crate::pty::Pty::open().map_err(|e| e.to_string())?;
                relink(link, &pty.slave_path)?;
                Ok(Uart::Pty {
                    pty,
                    link: link.clone(),
                })
            }
            #[cfg(not(unix))]
            Endpoint::Serial(link) => Err(format!(
                "--link {}: a device link needs a pseudo-terminal, which this platform does not have; use --link tcp:127.0.0.1:PORT (and serve --rig serial:tcp:127.0.0.1:PORT)",
                link.display()
            )),
            Endpoint::Tcp { host, port } => TcpUart::listen(host, *port).map(Uart::Tcp),
        }
    }

    /// The endpoint the host opens, and that a reconnection after a `disconnect` fault opens
    /// again (a TCP port 0 resolved to the port the listener got).
    pub(crate) fn endpoint(&self) -> Endpoint {
        match self {
            #[cfg(unix)]
            Uart::Pty { link, .. } => Endpoint::Serial(link.clone()),
            Uart::Tcp(t) => Endpoint::Tcp {
                host: t.addr.ip().to_string(),
                port: t.addr.port(),
            },
        }
    }

    /// What the host opens, for the emulator's events ("linked X to /dev/pts/N",
    /// "listening on tcp:127.0.0.1:PORT").
    pub(crate) fn describe(&self) -> String {
        match self {
            #[cfg(unix)]
            Uart::Pty { pty, link } => {
                format!("linked {} to {}", link.display(), pty.slave_path.display())
            }
            Uart::Tcp(_) => format!("listening on {}", self.endpoint()),
        }
    }

    /// Waits up to `timeout_ms` for bytes from the host and reads what is there; `Ok(0)` means
    /// nothing came.
    pub(crate) fn read(&mut self, buf: &mut [u8], timeout_ms: u32) -> io::Result<usize> {
        match self {
            #[cfg(unix)]
            Uart::Pty { pty, .. } => pty.read(buf, timeout_ms.min(i32::MAX as u32) as i32),
            Uart::Tcp(t) => t.read(buf, Duration::from_millis(u64::from(timeout_ms))),
        }
    }

    /// Writes a whole frame or nothing; `Ok(false)`: lost, as on a UART nobody reads.
    pub(crate) fn write_frame(&mut self, bytes: &[u8]) -> io::Result<bool> {
        match self {
            #[cfg(unix)]
            Uart::Pty { pty, .. } => pty.write_frame(bytes),
            Uart::Tcp(t) => t.write_frame(bytes),
        }
    }

    /// A change of host connection since the last call (TCP: "host connected from ...",
    /// "host hung up"), for the emulator's events. A pty cannot tell.
    pub(crate) fn take_note(&mut self) -> Option<String> {
        match self {
            #[cfg(unix)]
            Uart::Pty { .. } => None,
            Uart::Tcp(t) => t.note.take(),
        }
    }
}

#[cfg(unix)]
impl Drop for Uart {
    fn drop(&mut self) {
        // The device disappears with the link, as an unplugged adapter's node does.
        if let Uart::Pty { link, .. } = self
            && std::fs::read_link(link.as_path()).is_ok()
        {
            let _ = std::fs::remove_file(link.as_path());
        }
    }
}

/// Points the symlink `link` at the pty's slave, replacing an older symlink but never a file.
#[cfg(unix)]
fn relink(link: &std::path::Path, slave: &std::path::Path) -> Result<(), String> {
    if let Ok(m) = std::fs::symlink_metadata(link) {
        if !m.file_type().is_symlink() {
            return Err(format!(
                "{} exists and is not a symlink; refusing to replace it",
                link.display()
            ));
        }
        let _ = std::fs::remove_file(link);
    }
    std::os::unix::fs::symlink(slave, link)
        .map_err(|e| format!("cannot link {}: {e}", link.display()))
}

/// A TCP listener with at most one host connected; a new connection replaces the old one, as
/// a host that reopens a serial device takes it over.
#[derive(Debug)]
pub(crate) struct TcpUart {
    listener: TcpListener,
    addr: SocketAddr,
    host: Option<TcpHost>,
    note: Option<String>,
}

/// A connected host: the stream the MCU writes on, and the bytes a reader thread receives (a
/// thread, so that waiting for bytes with a timeout works the same on every platform).
#[derive(Debug)]
struct TcpHost {
    stream: TcpStream,
    peer: SocketAddr,
    rx: mpsc::Receiver<Vec<u8>>,
    /// Received bytes that did not fit the caller's buffer.
    pending: Vec<u8>,
    stop: Arc<AtomicBool>,
}

impl Drop for TcpHost {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        let _ = self.stream.shutdown(Shutdown::Both);
    }
}

impl TcpUart {
    fn listen(host: &str, port: u16) -> Result<TcpUart, String> {
        let ep = Endpoint::Tcp {
            host: host.to_string(),
            port,
        };
        let listener =
            TcpListener::bind((host, port)).map_err(|e| format!("cannot listen on {ep}: {e}"))?;
        let addr = listener
            .local_addr()
            .and_then(|a| listener.set_nonblocking(true).map(|()| a))
            .map_err(|e| format!("cannot listen on {ep}: {e}"))?;
        Ok(TcpUart {
            listener,
            addr,
            host: None,
            note: None,
        })
    }

    /// Takes a waiting connection, if any, in place of the current host.
    fn accept(&mut self) {
        match self.listener.accept() {
            Ok((stream, peer)) => match TcpHost::start(stream, peer) {
                Ok(h) => {
                    self.note = Some(format!("host connected from {peer}"));
                    self.host = Some(h);
                }
                Err(e) => self.note = Some(format!("host connection from {peer} failed: {e}")),
            },
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => {}
            Err(e) => self.note = Some(format!("accept failed: {e}")),
        }
    }

    fn read(&mut self, buf: &mut [u8], timeout: Duration) -> io::Result<usize> {
        self.accept();
        let Some(h) = self.host.as_mut() else {
            std::thread::sleep(timeout);
            return Ok(0);
        };
        if h.pending.is_empty() {
            match h.rx.recv_timeout(timeout) {
                Ok(bytes) => h.pending = bytes,
                Err(mpsc::RecvTimeoutError::Timeout) => return Ok(0),
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    self.note = Some(format!("host {} hung up", h.peer));
                    self.host = None;
                    return Ok(0);
                }
            }
        }
        let n = h.pending.len().min(buf.len());
        buf[..n].copy_from_slice(&h.pending[..n]);
        h.pending.drain(..n);
        Ok(n)
    }

    fn write_frame(&mut self, bytes: &[u8]) -> io::Result<bool> {
        let Some(h) = self.host.as_mut() else {
            return Ok(false);
        };
        let mut off = 0;
        while off < bytes.len() {
            match h.stream.write(&bytes[off..]) {
                Ok(0) => return Ok(false),
                Ok(n) => off += n,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e)
                    if off == 0
                        && matches!(
                            e.kind(),
                            io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut
                        ) =>
                {
                    return Ok(false);
                }
                Err(e) => {
                    // The host went (reset, broken pipe) or a frame is cut: drop the connection,
                    // the host reconnects and says Hello.
                    self.note = Some(format!("host {} lost: {e}", h.peer));
                    self.host = None;
                    return Err(e);
                }
            }
        }
        Ok(true)
    }
}

impl TcpHost {
    fn start(stream: TcpStream, peer: SocketAddr) -> io::Result<TcpHost> {
        // Accepted from a non-blocking listener, a Windows socket is non-blocking too.
        stream.set_nonblocking(false)?;
        stream.set_nodelay(true)?;
        stream.set_write_timeout(Some(WRITE_TIMEOUT))?;
        let mut reader = stream.try_clone()?;
        reader.set_read_timeout(Some(Duration::from_millis(50)))?;
        let (tx, rx) = mpsc::channel();
        let stop = Arc::new(AtomicBool::new(false));
        let st = stop.clone();
        std::thread::Builder::new()
            .name("emulator-tcp-rx".into())
            .spawn(move || {
                let mut buf = [0u8; 512];
                while !st.load(Ordering::SeqCst) {
                    match reader.read(&mut buf) {
                        Ok(0) => break,
                        Ok(n) => {
                            if tx.send(buf[..n].to_vec()).is_err() {
                                break;
                            }
                        }
                        Err(e)
                            if matches!(
                                e.kind(),
                                io::ErrorKind::WouldBlock
                                    | io::ErrorKind::TimedOut
                                    | io::ErrorKind::Interrupted
                            ) => {}
                        Err(_) => break,
                    }
                }
            })?;
        Ok(TcpHost {
            stream,
            peer,
            rx,
            pending: Vec::new(),
            stop,
        })
    }
}
