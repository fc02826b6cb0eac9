//! The users file from the outside: `tworotor user add` prints the new token once, on its last
//! line, and keeps only its hash; a running `tworotor serve --users` re-reads the file on
//! SIGHUP (a removed user's live stream and lease end at once, the rig disarms, the loop keeps
//! running) and when the file changes; a bad file is refused with a clear error while the old
//! users stay; the audit trail is on stderr.

use crate::support::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};
use tonic::Code;
use tworotor_server::pb;

fn tworotor(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tworotor"))
        .args(args)
        .output()
        .expect("run tworotor")
}

/// `tworotor user add`, checked: the token is alone on stdout's last line.
fn add_user(file: &Path, name: &str, role: &str) -> String {
    let f = file.to_str().expect("utf8 path");
    let out = tworotor(&["user", "add", "--users", f, "--role", role, name]);
    assert!(out.status.success(), "{out:?}");
    let stdout = String::from_utf8(out.stdout).expect("utf8");
    let token = stdout.lines().last().expect("a line").to_string();
    assert_eq!(stdout, format!("{token}\n"), "only the token on stdout");
    token
}

#[test]
fn user_add_prints_the_token_once_and_keeps_only_its_hash() {
    let dir = TempDir::new("user-cli");
    let file = dir.0.join("users.toml");
    let f = file.to_str().expect("utf8");
    let t = add_user(&file, "alice", "operator");
    assert!(t.starts_with("tr1_") && t.len() == 4 + 64, "{t}");
    let t2 = add_user(&file, "bob", "observer");
    assert_ne!(t, t2);
    let text = std::fs::read_to_string(&file).expect("read");
    assert!(!text.contains(&t) && !text.contains(&t2), "{text}");
    assert!(text.contains(&tworotor_server::users::token_hash(&t)));
    let out = tworotor(&["user", "list", "--users", f]);
    let list = String::from_utf8_lossy(&out.stdout);
    assert!(
        list.contains("alice") && list.contains("operator"),
        "{list}"
    );
    assert!(list.contains("bob") && list.contains("observer"), "{list}");
    // Usage errors exit 2, a refused file edit 1, each naming the problem.
    let cases: [(&[&str], i32, &str); 4] = [
        (
            &["user", "add", "--users", f, "--role", "root", "carol"],
            2,
            "unknown role 'root'",
        ),
        (
            &[
                "user",
                "add",
                "--users",
                f,
                "--role",
                "admin",
                "carol smith",
            ],
            2,
            "user name 'carol smith'",
        ),
        (
            &["user", "add", "--users", f, "--role", "admin", "alice"],
            1,
            "a user 'alice' exists already",
        ),
        (
            &["user", "remove", "--users", f, "nobody"],
            1,
            "no user 'nobody'",
        ),
    ];
    for (args, code, msg) in cases {
        let out = tworotor(args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(code), "{args:?}: {err}");
        assert!(err.contains(msg), "{args:?}: {err}");
    }
    let out = tworotor(&["user", "remove", "--users", f, "alice"]);
    assert!(out.status.success(), "{out:?}");
    let out = tworotor(&["user", "list", "--users", f]);
    assert!(!String::from_utf8_lossy(&out.stdout).contains("alice"));
}

/// Rewrites `file` with `text` in place (same inode), padded to the old length with a comment
/// and given back its old modification time: the server's file watch sees no change, so only
/// SIGHUP can make it re-read the file.
fn rewrite_unseen(file: &Path, text: &str) {
    let meta = std::fs::metadata(file).expect("meta");
    let old_len = meta.len() as usize;
    let mut body = text.to_string();
    assert!(body.len() + 3 <= old_len, "the new text must be shorter");
    body.push('#');
    while body.len() < old_len - 1 {
        body.push(' ');
    }
    body.push('\n');
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .truncate(true)
        .open(file)
        .expect("open");
    std::io::Write::write_all(&mut f, body.as_bytes()).expect("write");
    f.set_modified(meta.modified().expect("mtime"))
        .expect("set mtime");
}

/// The `[[user]]` tables of the file except those of `gone`.
fn without(file: &Path, gone: &[&str]) -> String {
    let text = std::fs::read_to_string(file).expect("read");
    text.split("\n[[user]]\n")
        .filter(|block| {
            !gone
                .iter()
                .any(|g| block.contains(&format!("name = \"{g}\"")))
        })
        .collect::<Vec<_>>()
        .join("\n[[user]]\n")
}

fn log_text(p: &PathBuf) -> String {
    std::fs::read_to_string(p).unwrap_or_default()
}

/// Waits (bounded) until the server's stderr contains `what`.
async fn wait_log(p: &PathBuf, what: &str) -> String {
    let t0 = Instant::now();
    loop {
        let t = log_text(p);
        if t.contains(what) {
            return t;
        }
        assert!(t0.elapsed() < Duration::from_secs(5), "no {what:?} in: {t}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sighup_cuts_a_removed_user_mid_stream_and_the_loop_keeps_running() {
    let _serial = shared().await;
    let dir = TempDir::new("sighup");
    let file = dir.0.join("users.toml");
    let ada = add_user(&file, "ada", "admin");
    let oscar = add_user(&file, "oscar", "operator");
    let olga = add_user(&file, "olga", "observer");
    let log = dir.0.join("serve.log");
    let (mut child, addr) = serve_logged(
        &["--users", file.to_str().expect("utf8"), "--time-scale", "5"],
        &log,
    );
    let url = format!("http://{addr}");
    let ch = connect(&url).await;
    let mut session = SessionClient::new(ch.clone());

    // olga watches, ada watches, oscar flies.
    let sub = |token: &str| {
        let mut t = TelemetryClient::new(ch.clone());
        let r = as_user(
            pb::SubscribeRequest {
                rate_hz: 0.0,
                max_lag_ms: None,
            },
            token,
        );
        async move { t.subscribe(r).await.expect("subscribe").into_inner() }
    };
    let mut olga_tel = sub(&olga).await;
    let mut ada_tel = sub(&ada).await;
    next(&mut olga_tel, Duration::from_secs(2)).await;
    let lease = session
        .acquire_control(as_user(
            pb::AcquireControlRequest {
                client_name: "oscar's laptop".into(),
                takeover: false,
            },
            &oscar,
        ))
        .await
        .expect("acquire")
        .into_inner();
    // The heartbeat carries oscar's token and the lease.
    let (hb_tx, hb_rx) = tokio::sync::mpsc::channel(4);
    let mut hb_req = as_user(tokio_stream::wrappers::ReceiverStream::new(hb_rx), &oscar);
    hb_req
        .metadata_mut()
        .insert("tworotor-lease", lease.lease_id.parse().expect("ascii"));
    let beat = pb::HeartbeatRequest {
        lease_id: lease.lease_id.clone(),
    };
    hb_tx.send(beat.clone()).await.expect("first beat");
    let mut hb = session
        .heartbeat(hb_req)
        .await
        .expect("heartbeat")
        .into_inner();
    let beats = tokio::spawn(async move {
        loop {
            tokio::time::sleep(Duration::from_millis(40)).await;
            if hb_tx.send(beat.clone()).await.is_err() {
                break;
            }
        }
    });
    let t0 = Instant::now();
    let armed = loop {
        let mut r = as_user(pb::Empty {}, &oscar);
        r.metadata_mut()
            .insert("tworotor-lease", lease.lease_id.parse().expect("ascii"));
        match session.arm(r).await {
            Ok(s) => break s.into_inner(),
            Err(e) if e.message().contains("settled") && t0.elapsed() < Duration::from_secs(5) => {
                tokio::time::sleep(Duration::from_millis(50)).await;
            }
            Err(e) => panic!("arm: {e:?}"),
        }
    };
    assert_eq!(armed.lease_holder, "oscar");
    assert_eq!(armed.safety, pb::SafetyState::Armed as i32);
    // The audit line of the arm is on stderr.
    let text = wait_log(&log, "/tworotor.v1.Session/Arm").await;
    let arm_line = text
        .lines()
        .find(|l| l.contains("/tworotor.v1.Session/Arm") && l.contains("result=OK"))
        .unwrap_or_else(|| panic!("no audit line of the arm: {text}"));
    assert!(arm_line.contains("tworotor::audit"), "{arm_line}");
    assert!(
        arm_line.contains("user=\"oscar\"") && arm_line.contains("role=operator"),
        "{arm_line}"
    );

    // Remove oscar and olga, unseen by the file watch, then SIGHUP.
    rewrite_unseen(&file, &without(&file, &["oscar", "olga"]));
    tokio::time::sleep(Duration::from_millis(1500)).await;
    session
        .get_status(as_user(pb::Empty {}, &oscar))
        .await
        .expect("the file watch did not reload: oscar is still in force");
    let seq_before = next(&mut ada_tel, Duration::from_secs(2)).await.seq;
    let hup = Instant::now();
    // SAFETY: kill(2) on our own child's pid, with a valid signal number.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGHUP) }, 0);
    // olga's stream ends at once, UNAUTHENTICATED, naming her.
    let end = within(Duration::from_secs(2), "olga's stream ends", async {
        loop {
            match olga_tel.message().await {
                Ok(Some(_)) => continue,
                other => break other,
            }
        }
    })
    .await;
    let cut = hup.elapsed();
    let st = end.expect_err("cut with a status");
    assert_eq!(st.code(), Code::Unauthenticated, "{st:?}");
    assert!(st.message().contains("user 'olga' was removed"), "{st:?}");
    assert!(cut < Duration::from_secs(1), "cut {cut:?} after SIGHUP");
    // oscar's heartbeat stream ends too, and the rig disarmed with the lease gone.
    let hb_end = within(Duration::from_secs(2), "oscar's heartbeat ends", async {
        loop {
            match hb.message().await {
                Ok(Some(_)) => continue,
                other => break other,
            }
        }
    })
    .await;
    assert!(hb_end.is_err(), "{hb_end:?}");
    let t0 = Instant::now();
    let st = loop {
        let st = session
            .get_status(as_user(pb::Empty {}, &ada))
            .await
            .expect("ada stays")
            .into_inner();
        if st.safety == pb::SafetyState::Disarmed as i32 || t0.elapsed() > Duration::from_secs(2) {
            break st;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    };
    assert_eq!(st.safety, pb::SafetyState::Disarmed as i32, "{st:?}");
    assert_eq!(st.lease_holder, "");
    expect_err(
        session.get_status(as_user(pb::Empty {}, &oscar)).await,
        Code::Unauthenticated,
        &["invalid bearer token"],
    );
    // The loop never stopped: ada's stream ran on through the reload, sample after sample.
    let mut seq = seq_before;
    for _ in 0..20 {
        let s = next(&mut ada_tel, Duration::from_secs(2)).await;
        assert!(s.seq > seq, "{} after {seq}", s.seq);
        seq = s.seq;
    }
    let text = wait_log(&log, "users reloaded from").await;
    assert!(text.contains("removed: oscar, olga"), "{text}");
    beats.abort();

    // A bad file is refused with the reason; the users in force stay.
    std::fs::write(&file, "[[user]]\nname = \"x\"\nrole = \"pilot\"\n").expect("write");
    // SAFETY: as above.
    assert_eq!(unsafe { libc::kill(child.id() as i32, libc::SIGHUP) }, 0);
    let text = wait_log(&log, "users file refused, the users in force stay").await;
    assert!(text.contains("pilot"), "{text}");
    session
        .get_status(as_user(pb::Empty {}, &ada))
        .await
        .expect("ada is still in force");

    // A change of the file is seen without a signal.
    std::fs::remove_file(&file).expect("rm");
    let ada2 = add_user(&file, "ada", "admin");
    let t0 = Instant::now();
    loop {
        match session.get_status(as_user(pb::Empty {}, &ada2)).await {
            Ok(_) => break,
            Err(e) => {
                assert_eq!(e.code(), Code::Unauthenticated);
                assert!(t0.elapsed() < Duration::from_secs(4), "not reloaded: {e:?}");
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        }
    }
    let _ = child.kill();
    let _ = child.wait();
}
