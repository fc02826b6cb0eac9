//! A pseudo-terminal pair for the firmware emulator and the emulated RP2040's sidecar: the master
//! is the "MCU" end, the slave is a tty that the host opens as if it were the USB serial device.

use std::ffi::CStr;
use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::path::{Path, PathBuf};

/// An open pty: the master (non-blocking, raw) and one slave descriptor that the emulator keeps
/// open so that the master never sees a hang-up while the host reconnects.
#[derive(Debug)]
pub struct Pty {
    pub master: OwnedFd,
    _slave: OwnedFd,
    /// The slave device (`/dev/pts/N`).
    pub slave_path: PathBuf,
}

fn last_err(what: &str) -> io::Error {
    let e = io::Error::last_os_error();
    io::Error::new(e.kind(), format!("{what}: {e}"))
}

impl Pty {
    /// Opens a new pty pair in raw mode.
    pub fn open() -> io::Result<Pty> {
        // SAFETY: plain libc calls on descriptors this function owns; every return is checked and
        // each descriptor is wrapped in an OwnedFd right after it is created.
        unsafe {
            let m = libc::posix_openpt(libc::O_RDWR | libc::O_NOCTTY | libc::O_CLOEXEC);
            if m < 0 {
                return Err(last_err("posix_openpt"));
            }
            let master = OwnedFd::from_raw_fd(m);
            if libc::grantpt(m) != 0 {
                return Err(last_err("grantpt"));
            }
            if libc::unlockpt(m) != 0 {
                return Err(last_err("unlockpt"));
            }
            let mut name = [0 as libc::c_char; 128];
            if libc::ptsname_r(m, name.as_mut_ptr(), name.len()) != 0 {
                return Err(last_err("ptsname_r"));
            }
            let slave_path = CStr::from_ptr(name.as_ptr());
            let s = libc::open(
                slave_path.as_ptr(),
                libc::O_RDWR | libc::O_NOCTTY | libc::O_CLOEXEC,
            );
            if s < 0 {
                return Err(last_err("open pty slave"));
            }
            let slave = OwnedFd::from_raw_fd(s);
            // Raw mode on the tty (no echo, no line discipline, no CR/LF translation): settings
            // belong to the tty, so the host's descriptor gets them too.
            let mut t: libc::termios = std::mem::zeroed();
            if libc::tcgetattr(s, &mut t) != 0 {
                return Err(last_err("tcgetattr"));
            }
            libc::cfmakeraw(&mut t);
            if libc::tcsetattr(s, libc::TCSANOW, &t) != 0 {
                return Err(last_err("tcsetattr"));
            }
            let fl = libc::fcntl(m, libc::F_GETFL);
            if fl < 0 || libc::fcntl(m, libc::F_SETFL, fl | libc::O_NONBLOCK) != 0 {
                return Err(last_err("fcntl O_NONBLOCK"));
            }
            Ok(Pty {
                master,
                _slave: slave,
                slave_path: PathBuf::from(slave_path.to_string_lossy().into_owned()),
            })
        }
    }

    /// Makes `link` a symlink to the slave, the device path a host opens. An existing symlink is
    /// replaced; anything else at `link` is refused, never overwritten.
    pub fn link_as(&self, link: &Path) -> Result<(), String> {
        if let Ok(m) = std::fs::symlink_metadata(link) {
            if !m.file_type().is_symlink() {
                return Err(format!(
                    "{} exists and is not a symlink; refusing to replace it",
                    link.display()
                ));
            }
            let _ = std::fs::remove_file(link);
        }
        std::os::unix::fs::symlink(&self.slave_path, link)
            .map_err(|e| format!("cannot link {}: {e}", link.display()))
    }

    /// Waits up to `timeout_ms` for the master to be readable; then reads what is there.
    /// `Ok(0)` means nothing arrived in time.
    pub fn read(&self, buf: &mut [u8], timeout_ms: i32) -> io::Result<usize> {
        let fd = self.master.as_raw_fd();
        let mut p = libc::pollfd {
            fd,
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one valid pollfd; `buf` is a valid writable slice of the given length.
        unsafe {
            let r = libc::poll(&mut p, 1, timeout_ms);
            if r < 0 {
                let e = io::Error::last_os_error();
                return if e.kind() == io::ErrorKind::Interrupted {
                    Ok(0)
                } else {
                    Err(e)
                };
            }
            if r == 0 || p.revents & libc::POLLIN == 0 {
                return Ok(0);
            }
            let n = libc::read(fd, buf.as_mut_ptr().cast(), buf.len());
            if n < 0 {
                let e = io::Error::last_os_error();
                return match e.kind() {
                    io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted => Ok(0),
                    _ => Err(e),
                };
            }
            Ok(n as usize)
        }
    }

    /// Writes a whole frame or nothing: when the tty's buffer is full (nobody reads the other
    /// end) the frame is dropped, as a UART with no reader would lose it. Returns whether it went.
    pub fn write_frame(&self, bytes: &[u8]) -> io::Result<bool> {
        let fd = self.master.as_raw_fd();
        let mut off = 0;
        while off < bytes.len() {
            // SAFETY: the pointer and length describe the live `bytes[off..]`.
            let n = unsafe { libc::write(fd, bytes[off..].as_ptr().cast(), bytes.len() - off) };
            if n < 0 {
                let e = io::Error::last_os_error();
                match e.kind() {
                    io::ErrorKind::Interrupted => continue,
                    io::ErrorKind::WouldBlock if off == 0 => return Ok(false),
                    io::ErrorKind::WouldBlock => {
                        std::thread::sleep(std::time::Duration::from_micros(200));
                        continue;
                    }
                    _ => return Err(e),
                }
            }
            off += n as usize;
        }
        Ok(true)
    }
}
