//! What the two compiled-firmware tests (firmware_qemu, firmware_rp2040) share: the paper's flight
//! over a firmware, its comparison with the simulated rig's, and a raw host on the link for what
//! the server never sends (corrupt frames, a long watchdog).

use crate::support::*;
use std::io::{Read, Write};
use std::path::Path;
use std::time::{Duration, Instant};
use tworotor_rig::wire::{self, Deframer, Frame, HostMsg, McuMsg};
use tworotor_server::pb;

/// A `tworotor serve` process (a 1 s lease) on the firmware at `link`, calibrated by `cal`,
/// armed by a client that keeps heartbeating (the returned `Heartbeat`, every 40 ms): what the
/// SIGKILL checks kill. Arming is retried for up to 15 s while the estimator settles.
pub async fn serve_armed(link: &Path, cal: &Path) -> (ServeChild, Heartbeat) {
    let (server, addr) = serve_process(&[
        "--lease-timeout-ms".to_string(),
        "1000".into(),
        "--rig".into(),
        format!("serial:{}", link.display()),
        "--calibration".into(),
        cal.display().to_string(),
    ]);
    let ch = connect(&format!("http://{addr}")).await;
    let mut session = pb::session_client::SessionClient::new(ch.clone());
    let lease = session
        .acquire_control(pb::AcquireControlRequest {
            client_name: "kill-test".into(),
            takeover: false,
        })
        .await
        .expect("lease")
        .into_inner()
        .lease_id;
    let hb = Heartbeat::spawn(ch, lease.clone(), Duration::from_millis(40));
    let t_end = Instant::now() + Duration::from_secs(15);
    loop {
        match session.arm(with_lease(pb::Empty {}, &lease)).await {
            Ok(_) => return (server, hb),
            Err(e) => {
                assert!(Instant::now() < t_end, "never armed: {e:?}");
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
        }
    }
}

/// Runs the paper's sequence and returns the per-step summaries.
pub async fn fly_paper(srv: &Srv, lease: &str) -> Vec<pb::StepSummary> {
    arm(srv, lease).await;
    let mut s = srv
        .attitude()
        .run_sequence(with_lease(
            pb::SequenceRequest {
                paper: true,
                steps: vec![],
                progress_rate_hz: 5.0,
            },
            lease,
        ))
        .await
        .expect("run_sequence")
        .into_inner();
    let mut out = Vec::new();
    while let Some(p) = within(Duration::from_secs(60), "sequence progress", s.message())
        .await
        .expect("progress")
    {
        if let Some(x) = p.summary {
            out.push(x);
        }
        if p.done {
            break;
        }
    }
    out
}

/// A raw host on the link, for what the server never sends (corrupt frames).
pub struct RawHost {
    f: std::fs::File,
    d: Deframer,
}

impl RawHost {
    pub fn open(link: &Path) -> RawHost {
        let f = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(link)
            .expect("open link");
        // SAFETY: a termios call on a descriptor we own; the struct is plain data.
        unsafe {
            use std::os::fd::AsRawFd;
            let mut t: libc::termios = std::mem::zeroed();
            assert_eq!(libc::tcgetattr(f.as_raw_fd(), &mut t), 0);
            libc::cfmakeraw(&mut t);
            t.c_cc[libc::VMIN] = 0;
            t.c_cc[libc::VTIME] = 1;
            assert_eq!(libc::tcsetattr(f.as_raw_fd(), libc::TCSANOW, &t), 0);
        }
        RawHost {
            f,
            d: Deframer::new(),
        }
    }

    pub fn send(&mut self, bytes: &[u8]) {
        self.f.write_all(bytes).expect("write link");
    }

    pub fn frames(&mut self, d: Duration) -> Vec<Frame<McuMsg>> {
        let t_end = Instant::now() + d;
        let mut out = Vec::new();
        let mut buf = [0u8; 256];
        while Instant::now() < t_end {
            let n = self.f.read(&mut buf).unwrap_or(0);
            self.d.push::<McuMsg>(&buf[..n], |r| {
                if let Ok(f) = r {
                    out.push(f);
                }
            });
        }
        out
    }

    /// The sensor frame acking `ack`, as soon as it arrives (within `d`).
    pub fn reply(&mut self, ack: u16, d: Duration) -> wire::SensorFrame {
        let t_end = Instant::now() + d;
        let mut buf = [0u8; 256];
        let mut got = None;
        while got.is_none() {
            assert!(
                Instant::now() < t_end,
                "no sensor frame acking {ack} within {d:?}"
            );
            let n = self.f.read(&mut buf).unwrap_or(0);
            self.d.push::<McuMsg>(&buf[..n], |r| {
                if let Ok(Frame {
                    msg: McuMsg::Sensor(s),
                    ..
                }) = r
                    && s.ack == ack
                {
                    got = Some(s);
                }
            });
        }
        got.expect("loop ends with a frame")
    }

    /// Says Hello until the firmware answers (QEMU notices a newly opened pty within ~1 s); returns
    /// the firmware's name from its Hello.
    pub fn hello(&mut self) -> String {
        let t_end = Instant::now() + Duration::from_secs(10);
        loop {
            self.send(&[0, 0]);
            self.send(&wire::encode(0, &HostMsg::Hello { version: 1 }));
            let answer = self
                .frames(Duration::from_millis(300))
                .into_iter()
                .find_map(|f| match f.msg {
                    McuMsg::Hello { firmware, .. } => Some(firmware.to_string()),
                    McuMsg::Sensor(_) => None,
                });
            if let Some(name) = answer {
                return name;
            }
            assert!(Instant::now() < t_end, "the firmware never answered Hello");
        }
    }
}

pub fn sensor(f: &[Frame<McuMsg>]) -> wire::SensorFrame {
    match f.last().map(|f| &f.msg) {
        Some(McuMsg::Sensor(s)) => *s,
        other => panic!("no sensor frame: {other:?}"),
    }
}

/// The flight over a firmware against the simulated rig's in the same run, step by step after the
/// settle step (0, -15, 0, 15, 0 deg): overshoot within 12 percentage points, steady-state error
/// within 2 deg (docs/firmware.md says why). The same plant and sensor model, estimator and
/// controller: only the noise draws differ (the firmware's or the sidecar's against the host's
/// generator, and where in its stream the rig is when the sequence starts). The accelerometer's
/// noise is 1.85 deg rms per sample; over the peak of a 15 deg step it moves the overshoot by a
/// few percentage points (the QEMU runs here differed by 0 to 7.0 points). The steady-state error
/// is one sample, the step's last, of an angle that still wanders under that noise: the QEMU runs
/// differed from the simulated rig's by 0.1 to 0.45 deg, the RP2040 runs by 0 to 1.06 deg (four
/// runs, 16 steps; about 0.55 deg rms), so 2 deg is 3.6 of those rms per step.
pub fn assert_flight_like_sim(board: &str, fw: &[pb::StepSummary], base: &[pb::StepSummary]) {
    assert_eq!(fw.len(), 5, "{fw:?}");
    assert_eq!(base.len(), 5, "{base:?}");
    for (f, b) in fw.iter().zip(base) {
        eprintln!(
            "{board} step {} {}->{} deg: overshoot {:.1} % (sim {:.1} %), settling {:.2} s (sim {:.2} s), steady-state error {:.2} deg (sim {:.2})",
            f.step,
            f.from_deg,
            f.to_deg,
            f.overshoot_pct,
            b.overshoot_pct,
            f.settling_time_s,
            b.settling_time_s,
            f.steady_state_error_deg,
            b.steady_state_error_deg
        );
    }
    for (f, b) in fw.iter().zip(base).skip(1) {
        assert_eq!((f.from_deg, f.to_deg), (b.from_deg, b.to_deg));
        assert!(
            (f.overshoot_pct - b.overshoot_pct).abs() < 12.0,
            "{board}: overshoot {} vs {}",
            f.overshoot_pct,
            b.overshoot_pct
        );
        assert!(
            (f.steady_state_error_deg - b.steady_state_error_deg).abs() < 2.0,
            "{board}: steady-state error {} vs {}",
            f.steady_state_error_deg,
            b.steady_state_error_deg
        );
    }
}
