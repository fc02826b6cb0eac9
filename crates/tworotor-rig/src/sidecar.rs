//! The USB cable of an emulated RP2040 (`tworotor rig-sidecar`, which firmware/rp2040/sim runs):
//! the pseudo-terminal that the host opens as the Pico's USB serial port, relayed to the harness
//! as lines on stdin and stdout, so that `tworotor calibrate` and `serve --rig serial:LINK` open
//! the emulated board as they open a real one. (The rig's physics runs inside the harness:
//! crates/tworotor-plant-wasm.)
//!
//! Lines: `ready SLAVE` once the link exists; `rx HEX` with what the host wrote; `tx HEX` from
//! the harness with what the device sent. It ends when stdin closes (the harness is gone) and
//! removes its link.

use super::pty::Pty;
use std::io::{BufRead, Write};
use std::path::Path;
use std::sync::Arc;

/// Parses one `tx HEX` line from the harness into the bytes; the error names what is wrong.
pub fn parse_tx(line: &str) -> Result<Vec<u8>, String> {
    let mut w = line.split_whitespace();
    if w.next() != Some("tx") {
        return Err(format!("'{line}': expected 'tx HEX'"));
    }
    let hex = w.next().unwrap_or("");
    if w.next().is_some() {
        return Err(format!("'{line}': tx takes one hex string"));
    }
    hex_decode(hex).ok_or_else(|| format!("'{line}': tx needs an even number of hex digits"))
}

fn hex_decode(s: &str) -> Option<Vec<u8>> {
    if s.is_empty() || s.len() % 2 != 0 {
        return None;
    }
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(s.get(i..i + 2)?, 16).ok())
        .collect()
}

fn hex_encode(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

/// Runs the relay until stdin closes.
pub fn run(link: &Path) -> Result<(), String> {
    let pty = Arc::new(Pty::open().map_err(|e| format!("rig sidecar: {e}"))?);
    pty.link_as(link).map_err(|e| format!("rig sidecar: {e}"))?;
    say(&format!("ready {}", pty.slave_path.display()))?;
    // The host's bytes, as they come: a thread of its own, so the harness's bytes never wait on
    // the host's.
    let reader = pty.clone();
    std::thread::Builder::new()
        .name("sidecar-pty".into())
        .spawn(move || {
            let mut buf = [0u8; 512];
            loop {
                match reader.read(&mut buf, 100) {
                    Ok(0) => {}
                    Ok(n) => {
                        if say(&format!("rx {}", hex_encode(&buf[..n]))).is_err() {
                            return;
                        }
                    }
                    Err(e) => {
                        eprintln!("rig sidecar: reading the link: {e}");
                        return;
                    }
                }
            }
        })
        .map_err(|e| format!("rig sidecar: {e}"))?;
    let result = relay(&pty);
    // Only our own symlink: `link_as` refused to start on anything else.
    if std::fs::read_link(link).is_ok_and(|p| p == pty.slave_path) {
        let _ = std::fs::remove_file(link);
    }
    result
}

fn relay(pty: &Pty) -> Result<(), String> {
    for (n, line) in std::io::stdin().lock().lines().enumerate() {
        let line = line.map_err(|e| format!("rig sidecar: stdin: {e}"))?;
        let bytes = parse_tx(&line).map_err(|e| format!("rig sidecar: line {}: {e}", n + 1))?;
        // A host that does not read loses what does not fit in the tty, as a USB host that
        // stops polling would; the firmware's next frames still go.
        pty.write_frame(&bytes)
            .map_err(|e| format!("rig sidecar: writing the link: {e}"))?;
    }
    Ok(())
}

/// One line to the harness (stdout is shared with the pty reader: one locked write per line).
fn say(line: &str) -> Result<(), String> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "{line}")
        .and_then(|()| out.flush())
        .map_err(|e| format!("rig sidecar: stdout: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tx_lines_parse_and_errors_name_the_problem() {
        assert_eq!(parse_tx("tx 00ff10"), Ok(vec![0, 255, 16]));
        for (bad, says) in [
            ("tx 0f0", "even number of hex digits"),
            ("tx zz", "even number of hex digits"),
            ("tx", "even number of hex digits"),
            ("tx 00 11", "one hex string"),
            ("step 1500 1500", "expected 'tx HEX'"),
        ] {
            let e = parse_tx(bad).expect_err(bad);
            assert!(e.contains(says), "{bad}: {e}");
        }
        assert_eq!(hex_encode(&[0, 0xab, 7]), "00ab07");
    }
}
