//! `tworotor identify` on thrust tests recorded from the core's simulated rig with the default
//! sensors (encoder 4096 counts, gyro R_g = 1.22 (deg/s)^2): a and b within 2 % of the truth for
//! several seeds, motors and rigs; malformed and unexcited records refused with one line.
//!
//! The encoder has no random noise, only quantization, so each seed also sets the bar's resting
//! angle (within +-1 deg): that moves the quantization pattern, which is what limits the fit.
//! The steps swing the bar about 50 deg in 1 to 1.2 s, the design that gives the fit the most
//! information for a bounded angle (about 1 % standard deviation on a and b; see core::ident).

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::{Command, Output};
use tworotor_core::TS_PAPER;
use tworotor_core::plant::RigParams;
use tworotor_core::rng::Rng;
use tworotor_core::sensors::SensorParams;
use tworotor_core::sim::SimulatedRig;

/// The hold phase at base PWM before the step (as `THRUST_PRE_S` in the server's loop).
const HOLD: f64 = 1.0;

fn tworotor(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tworotor"))
        .args(args)
        .output()
        .expect("run tworotor")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tworotor-identify-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("tmp dir");
    d.join(name)
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// One thrust test as the server's loop runs it: at each period read the sensors, then hold
/// the PWM pair (base on both, plus `step` on `motor` once the hold is over) until the next.
/// Rows carry rig time, which does not start at zero. The bar rests at a seed-dependent angle.
/// Returns the CSV and the largest |theta|.
fn thrust_test(
    rig: RigParams,
    seed: u64,
    motor: usize,
    base: f64,
    step: f64,
    duration: f64,
) -> (String, f64) {
    let mut sim = SimulatedRig::new(rig, SensorParams::default(), TS_PAPER, seed).expect("rig");
    sim.plant.reset(Rng::new(seed).range(-1.0, 1.0), 0.0);
    let n = ((HOLD + duration) / TS_PAPER).round() as usize;
    let mut csv = String::from("t_s,pwm_r,pwm_l,theta_deg,y_g_dps\n");
    let mut max_theta = 0.0f64;
    for k in 0..n {
        let t = k as f64 * TS_PAPER;
        let r = sim.read();
        let mut pwm = [base; 2];
        if t >= HOLD - 1e-9 {
            pwm[motor] += step;
        }
        max_theta = max_theta.max(r.theta_enc.abs());
        let _ = writeln!(
            csv,
            "{},{},{},{},{}",
            (k + 412) as f64 * TS_PAPER,
            pwm[0],
            pwm[1],
            r.theta_enc,
            r.y_g
        );
        sim.apply(pwm[0], pwm[1]);
    }
    (csv, max_theta)
}

fn identify_json(csv: &str, name: &str, extra: &[&str]) -> serde_json::Value {
    let path = tmp(name);
    std::fs::write(&path, csv).expect("write csv");
    let p = path.to_string_lossy().into_owned();
    let mut args = vec!["identify", "--input", &p, "--json"];
    args.extend_from_slice(extra);
    let out = tworotor(&args);
    assert!(out.status.success(), "stderr: {}", stderr(&out));
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

fn num(v: &serde_json::Value, k: &str) -> f64 {
    v[k].as_f64()
        .unwrap_or_else(|| panic!("no number '{k}' in {v}"))
}

/// Table 2 with a scaled by 1.3 and b by 0.8.
fn scaled() -> RigParams {
    let d = RigParams::default();
    RigParams {
        a: 1.3 * d.a,
        b: 0.8 * d.b,
        ..d
    }
}

/// Rig, seed, motor (0 right, 1 left), base PWM, step PWM, step duration (s), extra arguments.
type Case = (
    RigParams,
    u64,
    usize,
    f64,
    f64,
    f64,
    &'static [&'static str],
);

#[test]
fn identify_recovers_a_and_b_from_noisy_thrust_tests() {
    let other_bar = RigParams {
        j: 0.03,
        l: 0.2,
        ..scaled()
    };
    let cases: [Case; 5] = [
        (scaled(), 1, 0, 50.0, 24.0, 1.0, &[]),
        (scaled(), 2, 1, 50.0, 18.0, 1.2, &[]),
        (scaled(), 3, 0, 60.0, -24.0, 1.0, &[]),
        (RigParams::default(), 4, 1, 50.0, 14.0, 1.0, &[]),
        (
            other_bar,
            5,
            0,
            40.0,
            20.0,
            1.2,
            &["--j", "0.03", "--l", "0.2"],
        ),
    ];
    for (i, (rig, seed, motor, base, step, dur, extra)) in cases.into_iter().enumerate() {
        let (csv, max_theta) = thrust_test(rig, seed, motor, base, step, dur);
        assert!(
            (10.0..60.0).contains(&max_theta),
            "case {i}: |theta| up to {max_theta} deg"
        );
        let v = identify_json(&csv, &format!("noisy{i}.csv"), extra);
        let (ea, eb) = (num(&v, "a") / rig.a - 1.0, num(&v, "b") / rig.b - 1.0);
        eprintln!(
            "case {i} seed {seed}: a error {:+.4} %, b error {:+.4} % (se {:.4} %, {:.4} %), \
             rms {:.4} deg, max |theta| {max_theta:.1} deg",
            100.0 * ea,
            100.0 * eb,
            100.0 * num(&v, "se_a") / rig.a,
            100.0 * num(&v, "se_b") / rig.b,
            v["residual"]["rms"].as_f64().unwrap_or(f64::NAN),
        );
        assert!(ea.abs() < 0.02, "case {i}: a = {} want {}", v["a"], rig.a);
        assert!(eb.abs() < 0.02, "case {i}: b = {} want {}", v["b"], rig.b);
        assert_eq!(v["method"], "angle");
        assert_eq!(v["n"], ((HOLD + dur) / TS_PAPER).round() as u64);
        assert!((num(&v, "ts") - TS_PAPER).abs() < 1e-12);
        assert!((num(&v, "time_constant_s") - rig.j / rig.a).abs() < 0.02 * rig.j / rig.a);
        // The residual is the encoder's quantization (0.088 deg steps: 0.025 deg RMS).
        let rms = v["residual"]["rms"].as_f64().expect("rms");
        assert!((0.015..0.04).contains(&rms), "case {i}: rms {rms}");
        assert!(num(&v, "r2") > 0.9999);
        // The gyro check sees the white gyro noise, sqrt(1.22) = 1.10 deg/s, and no bias.
        let g = &v["gyro"];
        let g_rms = g["rms_dps"].as_f64().expect("gyro rms");
        assert!((0.9..1.3).contains(&g_rms), "case {i}: gyro rms {g_rms}");
        assert!(g["bias_dps"].as_f64().expect("bias").abs() < 0.4);
    }
}

#[test]
fn identify_prints_a_fit_table() {
    let (csv, _) = thrust_test(scaled(), 9, 0, 50.0, 24.0, 1.0);
    let path = tmp("table.csv");
    std::fs::write(&path, csv).expect("write");
    let out = tworotor(&["identify", "--input", &path.to_string_lossy()]);
    assert!(out.status.success(), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    let a_line = text
        .lines()
        .find(|l| l.starts_with("a "))
        .unwrap_or_else(|| panic!("no a line in {text}"));
    let a: f64 = a_line
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .expect("a value");
    assert!((a / scaled().a - 1.0).abs() < 0.02, "{a_line}");
    for key in ["b ", "J/a ", "residual ", "R^2 ", "gyro check "] {
        assert!(
            text.lines().any(|l| l.starts_with(key)),
            "no '{key}' in {text}"
        );
    }
}

/// Runs identify on `csv` and returns its one-line error.
fn refused(csv: &str, name: &str) -> String {
    let path = tmp(name);
    std::fs::write(&path, csv).expect("write");
    let out = tworotor(&["identify", "--input", &path.to_string_lossy()]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{name}: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{name}: {err}");
    assert!(out.stdout.is_empty(), "{name}");
    err
}

#[test]
fn identify_refuses_malformed_and_unexcited_records() {
    let (csv, _) = thrust_test(scaled(), 1, 0, 50.0, 24.0, 1.0);
    let lines: Vec<&str> = csv.lines().collect();
    let with_line = |n: usize, f: &dyn Fn(&str) -> String| {
        let mut l: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
        l[n - 1] = f(&l[n - 1]);
        l.join("\n") + "\n"
    };
    // A missing column.
    let no_theta = with_line(1, &|_| "t_s,pwm_r,pwm_l,angle,y_g_dps".into());
    let e = refused(&no_theta, "missing.csv");
    assert!(
        e.contains("missing.csv:1:") && e.contains("no column 'theta_deg'"),
        "{e}"
    );
    // A NaN on line 10 (theta_deg is the fourth field).
    let replace = |field: usize, v: &'static str| {
        move |l: &str| {
            let mut f: Vec<&str> = l.split(',').collect();
            f[field] = v;
            f.join(",")
        }
    };
    let e = refused(&with_line(10, &replace(3, "NaN")), "nan.csv");
    assert!(
        e.contains("nan.csv:10: column 'theta_deg': 'NaN' is not a finite number"),
        "{e}"
    );
    // A text cell.
    let e = refused(&with_line(20, &replace(2, "fifty")), "text.csv");
    assert!(
        e.contains("text.csv:20: column 'pwm_l': 'fifty' is not a number"),
        "{e}"
    );
    // A dropped row: the time step is no longer uniform, and the error names the line.
    let mut dropped: Vec<&str> = lines.clone();
    dropped.remove(30);
    let e = refused(&(dropped.join("\n") + "\n"), "gap.csv");
    assert!(
        e.contains("gap.csv:31:") && e.contains("uniform sampling"),
        "{e}"
    );
    // No step: refused as unexcited.
    let (flat, _) = thrust_test(scaled(), 1, 0, 50.0, 0.0, 1.0);
    let e = refused(&flat, "flat.csv");
    assert!(
        e.contains("unexcited") && e.contains("pwm_r - pwm_l is constant"),
        "{e}"
    );
    // A missing file and a bad --j.
    let out = tworotor(&["identify", "--input", "/nonexistent/tt.csv"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("/nonexistent/tt.csv"));
    let path = tmp("good.csv");
    std::fs::write(&path, &csv).expect("write");
    // A bad option value is bad usage: exit 2 (tests/cli.rs has the table).
    let out = tworotor(&["identify", "--input", &path.to_string_lossy(), "--j", "-1"]);
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(
        stderr(&out).trim_end(),
        "tworotor: error: --j = -1 is out of range: must be > 0"
    );
}
