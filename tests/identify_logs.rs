//! `identify --log`: the output-error fit on flights simulated from a model with known values
//! (10-40 % off Table 2, sensor noise on), checked against those values and their standard
//! errors, terms that are absent dropped, and the report's numbers recomputed.

use tworotor_core::control::LawConfig;
use tworotor_core::controller::{ControllerConfig, Gains, Structure};
use tworotor_core::flight::Flight;
use tworotor_core::oe_fit::{self, FitOptions, Identification, ParamStatus};
use tworotor_core::predict;
use tworotor_core::rig_model::{self, RigModel};
use tworotor_core::scenario::Scenario;
use tworotor_core::sensors::SensorParams;
use tworotor_core::sim::{SimConfig, simulate};

/// A rig unlike Table 2 with every effect on.
fn truth() -> RigModel {
    let t2 = RigModel::default();
    RigModel {
        gain: t2.gain * 1.25,
        motor_pole: t2.motor_pole * 0.8,
        viscous: 0.5,
        coulomb: 6.0,
        pendulum: 1.2,
        imbalance: 4.0,
        thrust_quadratic: 0.02,
        thrust_cubic: 0.003,
        dead_band: 0.4,
        delay: 1,
        gyro_bias: 1.5,
        ..t2
    }
}

/// One flight of `scenario` with gains `g` on the model, noise seeded by `seed`.
fn fly(model: &RigModel, g: Gains, scenario: Scenario, seed: u64, name: &str) -> Flight {
    let cfg = SimConfig {
        rig: model.rig_params(),
        sensors: model.sensor_params(SensorParams::default()),
        law: LawConfig {
            controller: ControllerConfig {
                gains: g,
                ..Default::default()
            },
            ..Default::default()
        },
        scenario,
        duration: None,
        seed,
    };
    let s = simulate(&cfg).expect("simulate");
    Flight {
        name: name.into(),
        t: s.iter().map(|x| x.t).collect(),
        theta_ref: s.iter().map(|x| x.theta_ref).collect(),
        theta: s.iter().map(|x| x.theta).collect(),
        y_g: s.iter().map(|x| x.y_g).collect(),
        u_r: s.iter().map(|x| x.u_r).collect(),
        u_l: s.iter().map(|x| x.u_l).collect(),
        lines: Vec::new(),
    }
}

fn est<'a>(id: &'a Identification, name: &str) -> &'a oe_fit::ParamEstimate {
    id.estimates
        .iter()
        .find(|e| e.name == name)
        .unwrap_or_else(|| panic!("no estimate {name}"))
}

fn cra_like() -> Gains {
    Gains {
        kd: 0.5,
        kp: 0.9,
        ki: 0.6,
    }
}

/// Two 50 s flights of the paper's steps with two gain sets.
fn two_flights(m: &RigModel) -> Vec<Flight> {
    vec![
        fly(m, Gains::PAPER_HARDWARE, Scenario::paper_steps(), 1, "a"),
        fly(m, cra_like(), Scenario::paper_steps(), 2, "b"),
    ]
}

/// The report's per-flight numbers, recomputed from its traces.
fn check_flight_numbers(id: &Identification) {
    assert_eq!(id.flights.len(), id.traces.len());
    for (f, tr) in id.flights.iter().zip(&id.traces) {
        assert_eq!((f.name.as_str(), f.n), (tr.name.as_str(), tr.t.len()));
        let n = tr.theta.len() as f64;
        let rss: f64 = tr
            .theta
            .iter()
            .zip(&tr.fitted)
            .map(|(m, s)| (s - m).powi(2))
            .sum();
        let mean = tr.theta.iter().sum::<f64>() / n;
        let tss: f64 = tr.theta.iter().map(|m| (m - mean).powi(2)).sum();
        assert!(((rss / n).sqrt() - f.rms).abs() < 1e-12, "{}", f.name);
        assert!((100.0 * (1.0 - rss / tss) - f.explained_pct).abs() < 1e-9);
        let rss0: f64 = tr
            .theta
            .iter()
            .zip(&tr.start)
            .map(|(m, s)| (s - m).powi(2))
            .sum();
        assert!(((rss0 / n).sqrt() - f.rms_start).abs() < 1e-12);
    }
}

/// Every identified parameter within three of its standard errors of the truth (one standard
/// error would hold for about two in three of them if the errors are right; three holds for
/// all but one in 370), the dominant ones also within 10 %.
#[test]
fn every_effect_is_identified_within_its_standard_errors() {
    let m = truth();
    let id = oe_fit::identify(&two_flights(&m), &[], &FitOptions::default()).expect("identify");
    for l in &id.log {
        eprintln!("{l}");
    }
    for e in &id.estimates {
        let want = rig_model::spec(e.name).map(|s| (s.get)(&m)).unwrap_or(0.0);
        eprintln!(
            "{:18} {:12.6} (truth {want}) se {:?} {:?}",
            e.name, e.value, e.se, e.status
        );
        if e.status != ParamStatus::Identified {
            continue;
        }
        if let Some(se) = e.se {
            assert!(
                (e.value - want).abs() <= 3.0 * se,
                "{}: {} is {:.1} standard errors from {want}",
                e.name,
                e.value,
                (e.value - want).abs() / se
            );
        }
    }
    for name in ["gain", "motor_pole"] {
        let e = est(&id, name);
        let want = rig_model::spec(name).map(|s| (s.get)(&m)).unwrap_or(0.0);
        assert!(
            (e.value / want - 1.0).abs() < 0.10,
            "{name}: {} vs {want}",
            e.value
        );
    }
    // J's effect, the angular acceleration per unit of thrust command, is the gain over the
    // motor pole (the plant's steady torque per % of PWM): within 10 % too.
    let t2 = RigModel::default();
    let ratio = id.model.gain / id.model.motor_pole;
    assert!((ratio / (m.gain / m.motor_pole) - 1.0).abs() < 0.10);
    assert!(
        (ratio / (t2.gain / t2.motor_pole) - 1.0).abs() > 0.3,
        "the truth is not Table 2's"
    );
    for name in [
        "viscous",
        "coulomb",
        "pendulum",
        "imbalance",
        "thrust_cubic",
        "dead_band",
        "gyro_bias",
    ] {
        assert_eq!(est(&id, name).status, ParamStatus::Identified, "{name}");
    }
    assert_eq!(id.model.delay, 1);
    assert_eq!(est(&id, "delay").status, ParamStatus::Identified);
    // Symmetric commands: the quadratic thrust term cancels in T_R - T_L and cannot be seen.
    assert_eq!(
        est(&id, "thrust_quadratic").status,
        ParamStatus::NotIdentifiable
    );
    for f in &id.flights {
        assert!(f.rms < 0.05 && f.explained_pct > 99.9, "{f:?}");
        assert!(f.rms_start > 10.0 * f.rms, "Table 2 should miss: {f:?}");
    }
    check_flight_numbers(&id);
}

/// A rig with only damping, a pendulum and a delay: the other terms are dropped (0 in the
/// model), on significance and on a held-out flight, and the kept ones are right.
#[test]
fn absent_terms_are_dropped() {
    let t2 = RigModel::default();
    let m = RigModel {
        gain: t2.gain * 0.75,
        motor_pole: t2.motor_pole * 1.3,
        viscous: 0.8,
        pendulum: 2.0,
        delay: 2,
        ..t2
    };
    let fl = two_flights(&m);
    let held = vec![fly(
        &m,
        Gains {
            kd: 0.7,
            kp: 0.6,
            ki: 0.4,
        },
        Scenario::paper_steps(),
        3,
        "held",
    )];
    let id = oe_fit::identify(&fl, &held, &FitOptions::default()).expect("identify");
    for l in &id.log {
        eprintln!("{l}");
    }
    for name in [
        "coulomb",
        "imbalance",
        "thrust_cubic",
        "dead_band",
        "gyro_bias",
    ] {
        let e = est(&id, name);
        assert_eq!(e.status, ParamStatus::Dropped, "{name}: {e:?}");
        assert_eq!(e.value, 0.0, "{name}");
        assert!(!e.reason.is_empty());
    }
    for name in ["gain", "motor_pole", "viscous", "pendulum"] {
        let e = est(&id, name);
        let want = rig_model::spec(name).map(|s| (s.get)(&m)).unwrap_or(0.0);
        let se = e.se.expect("se");
        assert_eq!(e.status, ParamStatus::Identified, "{name}");
        assert!(
            (e.value - want).abs() <= 3.0 * se,
            "{name}: {} vs {want} (se {se})",
            e.value
        );
    }
    assert_eq!(id.model.delay, 2);
    assert!(id.log.iter().any(|l| l.starts_with("held-out RMS")));
    let h = id
        .flights
        .iter()
        .find(|f| f.name == "held")
        .expect("held-out flight");
    assert_eq!(h.role, oe_fit::FlightRole::Validate);
    assert!(h.rms < 0.05, "{h:?}");
    check_flight_numbers(&id);
}

// ------------------------------------------------------------------------------------------
// The command line: `identify --log` on the files a lab has.

fn tworotor(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_tworotor"))
        .args(args)
        .output()
        .expect("run tworotor")
}

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("tworotor-identify-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("tmp dir");
    d.join(name)
}

/// A run CSV of `simulate --model` on the truth model (written by the CLI).
fn simulated_csv(
    model: &std::path::Path,
    gains: &str,
    seed: &str,
    name: &str,
) -> std::path::PathBuf {
    let out = tmp(name);
    let o = tworotor(&[
        "simulate",
        "--model",
        model.to_str().expect("path"),
        "--gains",
        gains,
        "--seed",
        seed,
        "--out",
        out.to_str().expect("path"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    out
}

#[test]
fn cli_identifies_run_csvs_and_writes_the_model_file() {
    let m = truth();
    let file = tmp("truth.toml");
    tworotor_io::rig_model::write(&file, &m).expect("write truth");
    let a = simulated_csv(&file, "0.86,0.38,0.3", "1", "a.csv");
    let b = simulated_csv(&file, "0.5,0.9,0.6", "2", "b.csv");
    let out = tmp("identified.toml");
    let report = tmp("report");
    let o = tworotor(&[
        "identify",
        "--log",
        a.to_str().expect("path"),
        "--log",
        b.to_str().expect("path"),
        "--out",
        out.to_str().expect("path"),
        "--report",
        report.to_str().expect("path"),
        "--gains",
        "0.86,0.38,0.3",
        "--gains",
        "0.5,0.9,0.6",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    // The CLI runs the same fit as the library on the same rows.
    let lib = oe_fit::identify(&two_flights(&m), &[], &FitOptions::default()).expect("identify");
    let written = tworotor_io::rig_model::read(&out).expect("read back");
    assert_eq!(written.gain, lib.model.gain);
    assert_eq!(written.delay, 1);
    assert_eq!(v["model"]["gain"].as_f64(), Some(lib.model.gain));
    let params = v["parameters"].as_array().expect("parameters");
    assert_eq!(params.len(), rig_model::PARAMS.len());
    assert!(
        params
            .iter()
            .any(|p| p["name"] == "thrust_quadratic" && p["status"] == "not_identifiable")
    );
    // The report: its tables recomputed from its own CSVs.
    let md = std::fs::read_to_string(report.join("report.md")).expect("report.md");
    assert!(md.contains("| gain |") && md.contains("## Steps: measured and predicted"));
    let theta = std::fs::read_to_string(report.join("theta_0.csv")).expect("theta_0.csv");
    let rows: Vec<Vec<f64>> = theta
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|c| c.parse().expect("number")).collect())
        .collect();
    let rms = (rows.iter().map(|r| (r[2] - r[1]).powi(2)).sum::<f64>() / rows.len() as f64).sqrt();
    let flights = v["flights"].as_array().expect("flights");
    assert!((rms - flights[0]["rms"].as_f64().expect("rms")).abs() < 1e-9);
    let pred = std::fs::read_to_string(report.join("prediction_0.csv")).expect("prediction");
    let rows: Vec<Vec<f64>> = pred
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|c| c.parse().expect("number")).collect())
        .collect();
    // Flight a's own reference and gains on the identified model: the noise-free prediction
    // of a noisy flight, as close as the true model's own noise-free prediction comes (the
    // floor: the sensor noise the loop flew on: 0.59 deg); Table 2 misses by 1.7 times as much.
    let rms_of = |c: usize| {
        (rows.iter().map(|r| (r[c] - r[1]).powi(2)).sum::<f64>() / rows.len() as f64).sqrt()
    };
    let flight_a = &two_flights(&m)[0];
    let truth_run = predict::fly(&m, flight_a, Gains::PAPER_HARDWARE, Structure::PiD)
        .expect("truth prediction");
    let floor = predict::rms_against(flight_a, &truth_run);
    assert!(
        rms_of(2) < floor + 0.1,
        "identified model's prediction {} against the truth's {floor}",
        rms_of(2)
    );
    assert!(
        rms_of(3) > 1.5 * rms_of(2),
        "Table 2's prediction {} against the identified model's {}",
        rms_of(3),
        rms_of(2)
    );
    for f in [
        "theta_0.svg",
        "theta_1.svg",
        "prediction_1.svg",
        "steps.csv",
        "parameters.csv",
    ] {
        assert!(report.join(f).is_file(), "{f}");
    }
}

#[test]
fn cli_reads_the_servers_mcap_recording() {
    use tworotor_server::control_loop::{LoopSample as Sample, Safety};
    let m = truth();
    let f = fly(&m, Gains::PAPER_HARDWARE, Scenario::paper_steps(), 5, "rec");
    let dir = tmp("rec");
    let _ = std::fs::remove_dir_all(&dir);
    let tworotor_server::record::Recorder {
        samples: tx,
        audit,
        path,
        thread: h,
    } = tworotor_server::record::start(&dir).expect("recorder");
    drop(audit);
    // Two seconds disarmed at the safe PWM, then the flight armed, then disarmed again.
    let pre = 82;
    for k in 0..pre {
        tx.send(Sample {
            t: k as f64 * 0.0243,
            seq: k as u64,
            safety: Safety::Disarmed,
            healthy: true,
            ..Default::default()
        })
        .expect("send");
    }
    for k in 0..f.len() {
        tx.send(Sample {
            t: (pre + k) as f64 * 0.0243,
            seq: (pre + k) as u64,
            theta_ref: f.theta_ref[k],
            theta: f.theta[k],
            y_g: f.y_g[k],
            u_r: f.u_r[k],
            u_l: f.u_l[k],
            safety: Safety::Armed,
            healthy: true,
            ..Default::default()
        })
        .expect("send");
    }
    drop(tx);
    h.join().expect("recorder thread").expect("recording");
    let o = tworotor(&[
        "identify",
        "--log",
        path.to_str().expect("path"),
        "--effects",
        "none",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
    let fl = v["flights"].as_array().expect("flights");
    assert_eq!(fl.len(), 1, "one armed stretch");
    assert_eq!(fl[0]["n"].as_u64(), Some(f.len() as u64));
    assert!(fl[0]["name"].as_str().expect("name").ends_with("#1"));
    // The same rows through the library: the same linear fit.
    let t: Vec<f64> = (0..f.len()).map(|k| (pre + k) as f64 * 0.0243).collect();
    let lib = oe_fit::identify(
        &[Flight {
            name: "x".into(),
            t,
            ..f
        }],
        &[],
        &FitOptions {
            effects: Vec::new(),
            ..FitOptions::default()
        },
    )
    .expect("identify");
    assert_eq!(v["model"]["gain"].as_f64(), Some(lib.model.gain));
}

#[test]
fn bad_logs_are_errors_naming_file_and_line() {
    let m = RigModel::default();
    let file = tmp("t2.toml");
    tworotor_io::rig_model::write(&file, &m).expect("write");
    let good = simulated_csv(&file, "0.86,0.38,0.3", "1", "good.csv");
    let text = std::fs::read_to_string(&good).expect("read");
    let lines: Vec<&str> = text.lines().collect();
    let write = |name: &str, body: String| {
        let p = tmp(name);
        std::fs::write(&p, body).expect("write");
        p
    };
    let check = |p: &std::path::Path, want: &str| {
        let o = tworotor(&["identify", "--log", p.to_str().expect("path")]);
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(err.contains(want), "{want}: {err}");
        assert!(
            err.starts_with("tworotor: error: ") && err.lines().count() == 1,
            "{err}"
        );
    };
    // A lost sample: the client's CSV has an empty cell there.
    let mut nan: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
    let cells: Vec<&str> = lines[101].split(',').collect();
    nan[101] = format!("{},{},,{}", cells[0], cells[1], cells[3..].join(","));
    check(
        &write("nan.csv", nan.join("\n")),
        ":102: column 'theta' is NaN",
    );
    check(
        &write("short.csv", lines[..150].join("\n")),
        "too short: 3.60 s",
    );
    let idle: Vec<String> = lines
        .iter()
        .enumerate()
        .map(|(i, l)| {
            if i == 0 {
                return l.to_string();
            }
            let c: Vec<&str> = l.split(',').collect();
            format!("{},0,0,0,0,0,0,50,50", c[0])
        })
        .collect();
    check(&write("idle.csv", idle.join("\n")), "never armed");
    let sat: Vec<String> = lines
        .iter()
        .enumerate()
        .map(|(i, l)| {
            if i == 0 || i % 50 == 0 {
                return l.to_string();
            }
            let c: Vec<&str> = l.split(',').collect();
            format!(
                "{},{},{},{},{},{},{},100,0",
                c[0], c[1], c[2], c[3], c[4], c[5], c[6]
            )
        })
        .collect();
    check(&write("sat.csv", sat.join("\n")), "saturated throughout");
    let gap: Vec<&str> = lines
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != 300)
        .map(|(_, l)| *l)
        .collect();
    check(&write("gap.csv", gap.join("\n")), ":301: a step of");
    // Flights of two periods.
    let other = tmp("fast.csv");
    let o = tworotor(&[
        "simulate",
        "--ts",
        "0.01",
        "--out",
        other.to_str().expect("path"),
    ]);
    assert!(o.status.success());
    let o = tworotor(&[
        "identify",
        "--log",
        good.to_str().expect("p"),
        "--log",
        other.to_str().expect("p"),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        err.contains("identify flights of one period together"),
        "{err}"
    );
    // Bad usage is exit 2.
    let o = tworotor(&[
        "identify",
        "--log",
        good.to_str().expect("p"),
        "--effects",
        "magic",
    ]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// README's table of the model file lists every parameter of `PARAMS` with its unit.
#[test]
fn readme_documents_every_model_parameter() {
    let readme = include_str!("../README.md");
    for p in rig_model::PARAMS.iter() {
        let key = match p.section {
            rig_model::Section::Top => p.name.to_string(),
            s => format!("{}.{}", s.name(), p.name),
        };
        let row = readme
            .lines()
            .find(|l| l.starts_with('|') && l.contains(&format!("`{key}`")))
            .unwrap_or_else(|| panic!("README has no row for `{key}`"));
        if !p.unit.is_empty() {
            assert!(
                row.contains(&format!("| {} |", p.unit)),
                "README's row for {key} lacks its unit {}: {row}",
                p.unit
            );
        }
    }
}

/// The fit over threads (four, more than these two cores: chunks of five windows, run in any
/// order) is the serial fit, bit for bit: every job writes only its own window's rows.
#[test]
fn the_threaded_fit_is_the_serial_fit_bit_for_bit() {
    fn four(n: usize, job: &(dyn Fn(usize) + Sync)) {
        tworotor_io::threads::spread_on(4, n, job);
    }
    let m = truth();
    let flights = two_flights(&m);
    let opts = |spread: tworotor_core::spread::Spread| FitOptions {
        effects: vec!["coulomb".into(), "dead_band".into(), "delay".into()],
        spread,
        ..FitOptions::default()
    };
    let serial =
        oe_fit::identify(&flights, &[], &opts(tworotor_core::spread::serial)).expect("serial");
    let threaded = oe_fit::identify(&flights, &[], &opts(four)).expect("threaded");
    assert!(serial.windows >= 8, "{} windows", serial.windows);
    assert_eq!(format!("{serial:?}"), format!("{threaded:?}"));
}
