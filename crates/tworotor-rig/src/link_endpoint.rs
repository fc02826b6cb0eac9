//! Where a rig's serial link runs, and the host's end of it: a serial device (`/dev/ttyACM0`,
//! an emulator's pty symlink, `COM3`) through tokio-serial, or a TCP endpoint (`tcp:HOST:PORT`:
//! the firmware emulator's link on every platform, or a rig behind a serial-to-network bridge).
//!
//! Both kinds give the reader thread the same [`Port`]: bytes both ways, and a read that gives up
//! after [`READ_TIMEOUT`] with `ErrorKind::TimedOut`, so `serial.rs` has one receive loop.

use std::fmt;
use std::io::{self, Read, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// How long a read waits for bytes before it returns `TimedOut` (the reader thread then checks
/// whether it should stop or the device is gone).
pub const READ_TIMEOUT: Duration = Duration::from_millis(20);
/// How long connecting to a TCP endpoint may take (a missing listener is refused at once).
pub const CONNECT_TIMEOUT: Duration = Duration::from_millis(500);

/// A link's endpoint, as `--rig serial:ENDPOINT`, `calibrate --device` and
/// `firmware-emulator --link` name it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Endpoint {
    /// A serial device: a path on Unix, a port name such as `COM3` on Windows.
    Serial(PathBuf),
    /// A TCP endpoint `HOST:PORT`.
    Tcp { host: String, port: u16 },
}

impl Endpoint {
    /// `tcp:HOST:PORT` is a TCP endpoint (an IPv6 host in brackets: `tcp:[::1]:5555`); anything
    /// else is a serial device. The error names what is wrong with a TCP endpoint.
    pub fn parse(s: &str) -> Result<Endpoint, String> {
        let Some(rest) = s.strip_prefix("tcp:") else {
            if s.is_empty() {
                return Err("the link endpoint is empty: expected a serial device (/dev/ttyACM0, COM3) or tcp:HOST:PORT".into());
            }
            return Ok(Endpoint::Serial(PathBuf::from(s)));
        };
        let bad = |why: &str| format!("link endpoint '{s}': {why} (expected tcp:HOST:PORT)");
        let (host, port) = rest.rsplit_once(':').ok_or_else(|| bad("no port"))?;
        let host = host
            .strip_prefix('[')
            .and_then(|h| h.strip_suffix(']'))
            .unwrap_or(host);
        if host.is_empty() {
            return Err(bad("no host"));
        }
        let port = port
            .parse::<u16>()
            .map_err(|_| bad("the port must be a number in [0, 65535]"))?;
        Ok(Endpoint::Tcp {
            host: host.to_string(),
            port,
        })
    }

    /// Opens the host's end: the serial device at `baud`, or a TCP connection.
    pub fn connect(&self, baud: u32) -> Result<Box<dyn Port>, String> {
        match self {
            Endpoint::Serial(path) => open_serial(path, baud),
            Endpoint::Tcp { host, port } => connect_tcp(host, *port)
                .map(|s| Box::new(TcpPort(s)) as Box<dyn Port>)
                .map_err(|e| format!("cannot connect to {self}: {e}")),
        }
    }

    /// Whether the device has gone away although its port gave no error yet. Only a Unix device
    /// node can tell (a pulled USB adapter or an emulator's removed link); a COM port or a TCP
    /// peer that goes shows up as a failing read instead.
    pub fn vanished(&self) -> bool {
        match self {
            #[cfg(unix)]
            Endpoint::Serial(path) => std::fs::metadata(path).is_err(),
            _ => false,
        }
    }
}

impl From<PathBuf> for Endpoint {
    fn from(p: PathBuf) -> Endpoint {
        Endpoint::Serial(p)
    }
}

impl From<&Path> for Endpoint {
    fn from(p: &Path) -> Endpoint {
        Endpoint::Serial(p.to_path_buf())
    }
}

impl fmt::Display for Endpoint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Endpoint::Serial(p) => write!(f, "{}", p.display()),
            Endpoint::Tcp { host, port } if host.contains(':') => write!(f, "tcp:[{host}]:{port}"),
            Endpoint::Tcp { host, port } => write!(f, "tcp:{host}:{port}"),
        }
    }
}

/// The host's end of an open link. A read that finds nothing within [`READ_TIMEOUT`] fails with
/// `ErrorKind::TimedOut`; `Ok(0)` is the other end hanging up.
pub trait Port: Read + Write + Send + fmt::Debug {
    /// A second handle on the same link, so that one thread reads while another writes.
    fn try_clone_port(&self) -> io::Result<Box<dyn Port>>;
}

impl Port for Box<dyn tokio_serial::SerialPort> {
    fn try_clone_port(&self) -> io::Result<Box<dyn Port>> {
        Ok(Box::new(self.try_clone().map_err(io::Error::from)?))
    }
}

fn open_serial(path: &Path, baud: u32) -> Result<Box<dyn Port>, String> {
    tokio_serial::new(path.to_string_lossy(), baud)
        .timeout(READ_TIMEOUT)
        .open()
        .map(|p| Box::new(p) as Box<dyn Port>)
        .map_err(|e| format!("cannot open {}: {e}", path.display()))
}

fn connect_tcp(host: &str, port: u16) -> io::Result<TcpStream> {
    let mut last = io::Error::new(io::ErrorKind::NotFound, "the host name has no address");
    for addr in (host, port).to_socket_addrs()? {
        match TcpStream::connect_timeout(&addr, CONNECT_TIMEOUT) {
            Ok(s) => {
                // A frame is a few dozen bytes, sent once per period: Nagle's delay would
                // hold each one back for the previous one's ACK.
                s.set_nodelay(true)?;
                s.set_read_timeout(Some(READ_TIMEOUT))?;
                return Ok(s);
            }
            Err(e) => last = e,
        }
    }
    Err(last)
}

/// A TCP link as a [`Port`].
#[derive(Debug)]
struct TcpPort(TcpStream);

impl Read for TcpPort {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        match self.0.read(buf) {
            // A read timeout is EAGAIN on Unix and WSAETIMEDOUT on Windows: one kind for the
            // reader, as a serial port's timeout is.
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                Err(io::Error::new(io::ErrorKind::TimedOut, e))
            }
            r => r,
        }
    }
}

impl Write for TcpPort {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.0.write(buf)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.0.flush()
    }
}

impl Port for TcpPort {
    fn try_clone_port(&self) -> io::Result<Box<dyn Port>> {
        Ok(Box::new(TcpPort(self.0.try_clone()?)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_parse_and_errors_name_the_problem() {
        let tcp = |h: &str, port| Endpoint::Tcp {
            host: h.into(),
            port,
        };
        assert_eq!(
            Endpoint::parse("tcp:127.0.0.1:5555"),
            Ok(tcp("127.0.0.1", 5555))
        );
        assert_eq!(Endpoint::parse("tcp:[::1]:7"), Ok(tcp("::1", 7)));
        assert_eq!(Endpoint::parse("tcp:rig.local:0"), Ok(tcp("rig.local", 0)));
        assert_eq!(
            Endpoint::parse("COM3"),
            Ok(Endpoint::Serial(PathBuf::from("COM3")))
        );
        assert_eq!(
            Endpoint::parse("/dev/ttyACM0"),
            Ok(Endpoint::Serial(PathBuf::from("/dev/ttyACM0")))
        );
        for (s, why) in [
            ("tcp:127.0.0.1", "no port"),
            ("tcp:127.0.0.1:99999", "[0, 65535]"),
            ("tcp::5555", "no host"),
            ("tcp:[]:5555", "no host"),
            ("", "empty"),
        ] {
            let e = Endpoint::parse(s).expect_err(s);
            assert!(e.contains(why), "{s}: {e}");
        }
        // Display gives back what parses to the same endpoint.
        for s in ["tcp:127.0.0.1:5555", "tcp:[::1]:7", "COM3"] {
            let e = Endpoint::parse(s).expect("parses");
            assert_eq!(e.to_string(), s);
        }
    }

    #[test]
    fn a_tcp_port_reads_bytes_times_out_and_sees_the_hang_up() {
        let l = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
        let port = l.local_addr().expect("addr").port();
        let mut p = Endpoint::parse(&format!("tcp:127.0.0.1:{port}"))
            .expect("parse")
            .connect(115_200)
            .expect("connect");
        let (mut peer, _) = l.accept().expect("accept");
        let mut buf = [0u8; 8];
        let e = p.read(&mut buf).expect_err("nothing sent yet");
        assert_eq!(e.kind(), io::ErrorKind::TimedOut, "{e}");
        peer.write_all(&[1, 2, 3]).expect("send");
        let mut w = p.try_clone_port().expect("clone");
        w.write_all(&[9]).expect("write through the clone");
        let mut one = [0u8; 1];
        peer.read_exact(&mut one).expect("peer reads");
        assert_eq!(one, [9]);
        assert_eq!(p.read(&mut buf).expect("bytes"), 3);
        assert_eq!(&buf[..3], &[1, 2, 3]);
        drop(peer);
        assert_eq!(p.read(&mut buf).expect("hang-up"), 0);
    }

    #[test]
    fn a_refused_tcp_endpoint_is_named() {
        // A port that was just free: nothing listens there.
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .expect("free port")
            .port();
        let e = Endpoint::Tcp {
            host: "127.0.0.1".into(),
            port,
        }
        .connect(115_200)
        .expect_err("refused");
        assert!(e.contains(&format!("tcp:127.0.0.1:{port}")), "{e}");
    }
}
