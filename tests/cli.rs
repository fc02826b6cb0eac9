//! The `tworotor` binary: its JSON contract, agreement with the library, and its errors.

use std::path::PathBuf;
use std::process::{Command, Output};
use tworotor_core::estimator::{FilterConfig, FilterKind, run_log};
use tworotor_core::metrics::performance_index;

fn tworotor(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tworotor"))
        .args(args)
        .output()
        .expect("run tworotor")
}

fn json(out: &Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tworotor-cli-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("tmp dir");
    d.join(name)
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn design_prints_the_contracted_fields() {
    let v = json(&tworotor(&["design", "--alpha1", "2.6", "--json"]));
    for k in ["kd", "kp", "ki", "tau", "alphas", "poles"] {
        assert!(v.get(k).is_some(), "missing {k}");
    }
    let a = v["alphas"].as_array().expect("alphas");
    assert!((a[0].as_f64().expect("num") - 2.6).abs() < 1e-9);
    // Independent check: ki = a0 J/(2lb) with a0 = a1^2/(alpha1 a2), a1 = a2^2/(alpha2 a3),
    // a2 = a3^2/alpha3 (monic), a3 = a/J.
    let a3: f64 = 0.3129 / 0.0219;
    let al2 = 2.6 * (1.0 + 0.5f64.sqrt()) / 2.0;
    let a2 = a3 * a3 / 2.6;
    let a1 = a2 * a2 / (al2 * a3);
    let a0 = a1 * a1 / (2.6 * a2);
    let k = 2.0 * 0.25 * 10.0 / 0.0219;
    assert!((v["ki"].as_f64().expect("ki") - a0 / k).abs() < 1e-9);
    assert!((v["kd"].as_f64().expect("kd") - a2 / k).abs() < 1e-9);
    let t = json(&tworotor(&[
        "design", "--alpha1", "2.6", "--tau", "1.5", "--json",
    ]));
    assert!((t["tau"].as_f64().expect("tau") - 1.5).abs() < 1e-9);
}

#[test]
fn estimate_agrees_with_the_library_on_a_generated_dataset() {
    let data = tmp("hs.csv");
    let d = data.to_str().expect("utf8");
    let out = tworotor(&[
        "dataset",
        "--scenario",
        "handshake",
        "--seed",
        "5",
        "--duration",
        "12",
        "--out",
        d,
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let log = tworotor_io::csv::read_sensor_log(&data).expect("log");
    assert_eq!(log.len(), (12.0f64 / 0.0243).round() as usize);
    for (name, kind) in [
        ("cf", FilterKind::Cf),
        ("kf", FilterKind::Kf),
        ("ikf", FilterKind::Ikf),
        ("bkf", FilterKind::Bkf),
    ] {
        let v = json(&tworotor(&[
            "estimate", "--input", d, "--filter", name, "--json",
        ]));
        let ts = log.mean_period().expect("ts");
        let mut f = FilterConfig::default_for(kind).build(ts).expect("filter");
        let est: Vec<f64> = run_log(&mut f, &log.y_a, &log.y_g)
            .iter()
            .map(|e| e.theta)
            .collect();
        let p = performance_index(&est, &log.theta);
        assert_eq!(v["n"].as_u64(), Some(log.len() as u64));
        assert!((v["P"].as_f64().expect("P") - p).abs() < 1e-9 * p, "{name}");
        let rms = v["rms"].as_f64().expect("rms");
        assert!((rms - (p / log.len() as f64).sqrt()).abs() < 1e-12);
    }
    // A different a_c gives a different P; the same seed gives the same file.
    let p1 = json(&tworotor(&[
        "estimate", "--input", d, "--a-c", "1.0", "--json",
    ]))["P"]
        .clone();
    let p2 = json(&tworotor(&["estimate", "--input", d, "--json"]))["P"].clone();
    assert_ne!(p1, p2);
    let again = tmp("hs2.csv");
    tworotor(&[
        "dataset",
        "--seed",
        "5",
        "--duration",
        "12",
        "--out",
        again.to_str().expect("utf8"),
    ]);
    assert_eq!(
        std::fs::read(&data).expect("a"),
        std::fs::read(&again).expect("b")
    );
}

#[test]
fn estimate_output_has_one_row_per_sample() {
    let data = tmp("in.csv");
    std::fs::write(
        &data,
        "t,theta,y_a,y_g\n0,0,0,0\n0.01,1,1,100\n0.02,2,2,100\n",
    )
    .expect("write");
    let est = tmp("est.csv");
    let v = json(&tworotor(&[
        "estimate",
        "--input",
        data.to_str().expect("utf8"),
        "--filter",
        "cf",
        "--output",
        est.to_str().expect("utf8"),
        "--json",
    ]));
    assert_eq!(v["n"], 3);
    assert!((v["ts"].as_f64().expect("ts") - 0.01).abs() < 1e-15);
    let text = std::fs::read_to_string(&est).expect("est");
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "t,theta,y_a,y_g,theta_hat,bias_hat");
    assert_eq!(lines.len(), 4);
    // Second sample by hand: phi = exp(-5.3*0.01); theta = phi (0 + 0.01*100) + (1 - phi) * 1 = 1.
    let th: f64 = lines[2]
        .split(',')
        .nth(4)
        .expect("col")
        .parse()
        .expect("num");
    assert!((th - 1.0).abs() < 1e-12, "{th}");
}

#[test]
fn bad_csv_names_the_line_and_never_reads_zero() {
    let data = tmp("bad.csv");
    std::fs::write(&data, "t,theta,y_a,y_g\n0,0,0,0\n0.0243,0,inf,0\n").expect("write");
    let out = tworotor(&[
        "estimate",
        "--input",
        data.to_str().expect("utf8"),
        "--json",
    ]);
    assert_eq!(out.status.code(), Some(1));
    let e = stderr(&out);
    assert!(
        e.contains("bad.csv:3: column 'y_a': 'inf' is not a finite number"),
        "{e}"
    );
    assert_eq!(e.lines().count(), 1, "{e}");
    std::fs::write(&data, "t,theta,y_a,y_g\n0,0,0,0\n0.0243,0,,0\n").expect("write");
    let e = stderr(&tworotor(&[
        "estimate",
        "--input",
        data.to_str().expect("utf8"),
    ]));
    assert!(e.contains(":3: column 'y_a': '' is not a number"), "{e}");
    let e = stderr(&tworotor(&["estimate", "--input", "/nonexistent/x.csv"]));
    assert!(e.contains("/nonexistent/x.csv"), "{e}");
}

#[test]
fn bad_arguments_are_one_line_errors() {
    for (args, needle) in [
        (
            vec!["estimate", "--input", "x.csv", "--filter", "xf"],
            "unknown filter 'xf'",
        ),
        (vec!["simulate", "--gains", "1,2"], "expected three numbers"),
        (
            vec!["simulate", "--gains", "1,NaN,2"],
            "kp must be a finite number",
        ),
        (
            vec!["simulate", "--scenario", "step:abc"],
            "not a number of degrees",
        ),
        (vec!["simulate", "--a-c", "-1"], "a_c = -1 is out of range"),
        (vec!["simulate", "--ts", "0"], "Ts = 0 is out of range"),
        (
            vec!["design", "--alpha1", "0.9"],
            "alpha1 = 0.9 is out of range",
        ),
        (
            vec!["simulate", "--structure", "pd"],
            "unknown structure 'pd'",
        ),
    ] {
        let out = tworotor(&args);
        assert!(!out.status.success(), "{args:?}");
        let e = stderr(&out);
        assert!(e.contains(needle), "{args:?}: {e}");
        assert_eq!(e.trim().lines().count(), 1, "{args:?}: {e}");
    }
}

#[test]
fn simulate_writes_the_run_and_reports_step_metrics() {
    let run = tmp("run.csv");
    let v = json(&tworotor(&[
        "simulate",
        "--scenario",
        "paper-steps",
        "--out",
        run.to_str().expect("utf8"),
        "--json",
    ]));
    let text = std::fs::read_to_string(&run).expect("run");
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("t,theta_ref,theta,theta_hat,y_a,y_g,u,u_R,u_L")
    );
    let n = (50.0f64 / 0.0243).round() as usize;
    assert_eq!(lines.count(), n);
    let steps = v["steps"].as_array().expect("steps");
    assert_eq!(steps.len(), 4);
    let to: Vec<f64> = steps
        .iter()
        .map(|s| s["to"].as_f64().expect("to"))
        .collect();
    assert_eq!(to, vec![-15.0, 0.0, 15.0, 0.0]);
    // The paper's hardware gains in Fig. 4 overshoot: about 41 % predicted by the linear loop.
    let os = steps[0]["overshoot_pct"].as_f64().expect("os");
    assert!(os > 30.0 && os < 55.0, "{os}");
    // I-PD with the same gains overshoots less.
    let w = json(&tworotor(&["simulate", "--structure", "i-pd", "--json"]));
    assert!(w["steps"][0]["overshoot_pct"].as_f64().expect("os") < os - 5.0);
}

/// The exit codes as a table: 2 for bad usage (arguments, option values), 1 for a job that
/// failed, whatever failed (the rig link, a file, binding the service, loading an FMU).
#[test]
fn exit_codes_are_1_for_a_failed_job_and_2_for_bad_usage() {
    let busy = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let busy = busy.local_addr().expect("addr").to_string();
    let busy_link = format!("tcp:{busy}");
    let no_dev = tmp("no-such-tty").display().to_string();
    let no_file = tmp("no-such.mcap").display().to_string();
    let csv = tmp("exit-codes.csv").display().to_string();
    let cal = tmp("exit-codes-cal.toml").display().to_string();
    // A log sampled every 5 s: its inferred Ts is out of range (the file's fault), as is --ts 5.
    let slow = tmp("exit-codes-slow-log.csv");
    std::fs::write(&slow, "t,theta,y_a,y_g\n0,0,0,0\n5,0,0,0\n").expect("write log");
    let slow = slow.display().to_string();
    let no_fmu = tmp("no-such.fmu").display().to_string();
    let cosim_csv = tmp("exit-codes-cosim.csv").display().to_string();
    let table: Vec<(Vec<&str>, i32, &str)> = vec![
        (vec!["frobnicate"], 2, "unrecognized subcommand"),
        (vec!["serve", "--ts", "5"], 2, "--ts 5"),
        (
            vec!["serve", "--max-stall-periods", "0"],
            2,
            "--max-stall-periods 0",
        ),
        (
            vec!["serve", "--rig", "carrier-pigeon"],
            2,
            "--rig carrier-pigeon",
        ),
        (vec!["serve", "--listen", &busy], 1, "cannot listen on"),
        // The serial link's limits are bad usage wherever they are found (the watchdog must
        // exceed two periods, 48.6 ms at the paper's Ts, and the reply timeout).
        (
            vec![
                "serve",
                "--rig",
                "serial:/nonexistent/ttyX",
                "--watchdog-ms",
                "30",
            ],
            2,
            "--watchdog-ms 30",
        ),
        (
            vec![
                "serve",
                "--rig",
                "serial:/nonexistent/ttyX",
                "--reply-timeout-ms",
                "0",
            ],
            2,
            "--reply-timeout-ms 0",
        ),
        (
            vec![
                "calibrate",
                "--device",
                &no_dev,
                "--calibration",
                &cal,
                "--init",
                "--watchdog-ms",
                "30",
            ],
            2,
            "--watchdog-ms 30",
        ),
        // One spelling per structure: the old aliases are not names.
        (
            vec!["simulate", "--structure", "fig4"],
            2,
            "unknown structure 'fig4'",
        ),
        (
            vec!["simulate", "--structure", "PI_D", "--duration", "0.1"],
            0,
            "",
        ),
        // A link endpoint: a malformed one is usage, one that cannot be opened fails the job.
        (
            vec!["serve", "--rig", "serial:tcp:127.0.0.1"],
            2,
            "'tcp:127.0.0.1': no port",
        ),
        (
            vec![
                "calibrate",
                "--device",
                "tcp:x:99999",
                "--calibration",
                &cal,
            ],
            2,
            "the port must be a number in [0, 65535]",
        ),
        (
            vec!["firmware-emulator", "--link", &busy_link],
            1,
            "cannot listen on tcp:127.0.0.1:",
        ),
        (
            vec!["log", "export", &no_file, "--csv", &csv],
            1,
            "no-such.mcap",
        ),
        (
            vec![
                "calibrate",
                "--device",
                &no_dev,
                "--calibration",
                &cal,
                "--init",
            ],
            1,
            "no-such-tty",
        ),
        (
            vec![
                "calibrate",
                "--device",
                &no_dev,
                "--calibration",
                &cal,
                "--seconds",
                "0",
            ],
            2,
            "--seconds 0",
        ),
        (
            vec!["estimate", "--input", &slow],
            1,
            "mean sample period 5 s",
        ),
        (vec!["estimate", "--input", &slow, "--ts", "5"], 2, "Ts = 5"),
        // Bad option values of design and simulate are usage errors.
        (vec!["design", "--alpha1=-5"], 2, "-5"),
        (vec!["design", "--tau=-1"], 2, "-1"),
        (vec!["simulate", "--gains", "1,2"], 2, "gains '1,2'"),
        // cosim: its arguments are usage, an FMU that cannot be loaded fails the job.
        (
            vec!["cosim", "--stop=-1", "--fmu", &no_fmu, "--out", &cosim_csv],
            2,
            "--stop -1",
        ),
        (
            vec!["cosim", "--stop", "1", "--out", &cosim_csv],
            2,
            "give SYSTEM.ssp",
        ),
        (
            vec![
                "cosim", "--stop", "1", "--fmu", &no_fmu, "--out", &cosim_csv,
            ],
            1,
            "no-such.fmu",
        ),
    ];
    for (args, code, needle) in table {
        let out = bounded(&args, std::time::Duration::from_secs(20));
        let e = stderr(&out);
        assert_eq!(out.status.code(), Some(code), "{args:?}: {e}");
        assert!(e.contains(needle), "{args:?}: {e}");
    }
}

#[test]
fn serve_on_a_missing_serial_device_says_so_at_once() {
    // The server still starts (the link retries, for a board that is plugged in later), but its
    // first lines name the device and the cause instead of retrying in silence.
    let mut c = Command::new(env!("CARGO_BIN_EXE_tworotor"))
        .args([
            "serve",
            "--listen",
            "127.0.0.1:0",
            "--rig",
            "serial:/nonexistent/ttyACM9",
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("run tworotor serve");
    let err = c.stderr.take().expect("stderr");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        use std::io::BufRead;
        for line in std::io::BufReader::new(err).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let t_end = std::time::Instant::now() + std::time::Duration::from_secs(15);
    let mut seen = Vec::new();
    let found = loop {
        match rx.recv_timeout(std::time::Duration::from_millis(200)) {
            Ok(l) if l.contains("no link after") => break Some(l),
            Ok(l) => seen.push(l),
            Err(_) if std::time::Instant::now() > t_end => break None,
            Err(_) => {}
        }
    };
    let _ = c.kill();
    let _ = c.wait();
    let line = found.unwrap_or_else(|| panic!("no warning within 15 s; stderr: {seen:?}"));
    for part in ["/nonexistent/ttyACM9", "cannot open", "Arm is refused"] {
        assert!(line.contains(part), "{part:?} missing from: {line}");
    }
}

/// Runs tworotor, killing it (and failing) if it has not exited within `d`.
fn bounded(args: &[&str], d: std::time::Duration) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_tworotor"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("run tworotor");
    let t0 = std::time::Instant::now();
    while c.try_wait().expect("wait").is_none() {
        if t0.elapsed() > d {
            let _ = c.kill();
            panic!("{args:?} did not exit within {d:?}");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    c.wait_with_output().expect("output")
}
