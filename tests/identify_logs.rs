//! `identify --log`: the output-error fit on flights simulated from a model with known values
//! (10-40 % off Table 2, sensor noise on), checked against those values and their standard
//! errors, terms that are absent dropped, and the report's numbers recomputed.

use tworotor_core::control::LawConfig;
use tworotor_core::controller::{ControllerConfig, Gains};
use tworotor_core::flight::Flight;
use tworotor_core::oe_fit::{self, FitOptions, Identification, Status};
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

fn est<'a>(id: &'a Identification, name: &str) -> &'a oe_fit::Estimate {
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
        fly(
            m,
            Gains::PAPER_HARDWARE,
            Scenario::paper_steps(10.0),
            1,
            "a",
        ),
        fly(m, cra_like(), Scenario::paper_steps(10.0), 2, "b"),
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
        if e.status != Status::Identified {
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
        assert_eq!(est(&id, name).status, Status::Identified, "{name}");
    }
    assert_eq!(id.model.delay, 1);
    assert_eq!(est(&id, "delay").status, Status::Identified);
    // Symmetric commands: the quadratic thrust term cancels in T_R - T_L and cannot be seen.
    assert_eq!(est(&id, "thrust_quadratic").status, Status::NotIdentifiable);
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
        Scenario::paper_steps(10.0),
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
        assert_eq!(e.status, Status::Dropped, "{name}: {e:?}");
        assert_eq!(e.value, 0.0, "{name}");
        assert!(!e.reason.is_empty());
    }
    for name in ["gain", "motor_pole", "viscous", "pendulum"] {
        let e = est(&id, name);
        let want = rig_model::spec(name).map(|s| (s.get)(&m)).unwrap_or(0.0);
        let se = e.se.expect("se");
        assert_eq!(e.status, Status::Identified, "{name}");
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
    assert_eq!(h.role, oe_fit::Role::Validate);
    assert!(h.rms < 0.05, "{h:?}");
    check_flight_numbers(&id);
}
