//! The FMI 3.0 C boundary called directly: instantiation, logging, the step, refusals and
//! snapshots. Run with `cargo test -p tworotor-fmu --features fmi3`.
#![cfg(feature = "fmi3")]

use std::ffi::{CStr, CString, c_char, c_void};
use std::ptr::{null, null_mut};
use std::sync::Mutex;
use tworotor_fmu::fmi3::*;
use tworotor_fmu::vars::{Fmi, Kind, token};

type Entry = (usize, i32, String, String);
static LOG: Mutex<Vec<Entry>> = Mutex::new(Vec::new());

unsafe extern "C" fn logger(env: *mut c_void, status: i32, cat: *const c_char, msg: *const c_char) {
    // SAFETY: the FMU passes NUL-terminated strings.
    let (c, m) = unsafe { (CStr::from_ptr(cat), CStr::from_ptr(msg)) };
    if let Ok(mut l) = LOG.lock() {
        l.push((
            env as usize,
            status,
            c.to_string_lossy().into(),
            m.to_string_lossy().into(),
        ));
    }
}

/// The messages logged for the environment tag `env`.
fn log_of(env: usize) -> Vec<(i32, String, String)> {
    let l = LOG.lock().expect("log");
    l.iter()
        .filter(|e| e.0 == env)
        .map(|e| (e.1, e.2.clone(), e.3.clone()))
        .collect()
}

fn instantiate_env(kind: Kind, logging_on: bool, env: usize) -> fmi3Instance {
    let name = CString::new("logged").expect("cstr");
    let tok = CString::new(token(kind, Fmi::V3)).expect("cstr");
    // SAFETY: valid strings; env is an opaque tag the FMU hands back to the logger.
    unsafe {
        fmi3InstantiateCoSimulation(
            name.as_ptr(),
            tok.as_ptr(),
            null(),
            false,
            logging_on,
            false,
            false,
            null(),
            0,
            env as *mut c_void,
            Some(logger),
            None,
        )
    }
}

#[test]
fn logging_on_gates_event_messages_and_errors_always_reach_the_host() {
    for (on, env) in [(true, 101usize), (false, 102usize)] {
        let c = instantiate_env(Kind::Plant, on, env);
        // SAFETY: live instance.
        unsafe {
            assert_eq!(
                fmi3EnterInitializationMode(c, false, 0.0, 0.0, false, 0.0),
                0
            );
            assert_eq!(fmi3ExitInitializationMode(c), 0);
            let vr = 1u32;
            assert_eq!(fmi3SetFloat64(c, &vr, 1, &f64::INFINITY, 1), 3);
            fmi3FreeInstance(c);
        }
        let log = log_of(env);
        let events = log.iter().filter(|e| e.1 == "logEvents").count();
        assert_eq!(events > 0, on, "loggingOn = {on}: {log:?}");
        assert!(
            log.iter()
                .any(|e| e.0 == 3 && e.2.contains("u_R = inf refused")),
            "{log:?}"
        );
    }
    // An explicit category list with loggingOn = false silences even errors.
    let c = instantiate_env(Kind::Plant, true, 103);
    let cat = CString::new("logStatusError").expect("cstr");
    let cats = [cat.as_ptr()];
    let bad = CString::new("noSuchCategory").expect("cstr");
    let unknown = [bad.as_ptr()];
    // SAFETY: live instance; one category string each.
    unsafe {
        assert_eq!(
            fmi3SetDebugLogging(c, true, 1, unknown.as_ptr()),
            3,
            "unknown category"
        );
        assert_eq!(fmi3SetDebugLogging(c, false, 1, cats.as_ptr()), 0);
        assert_eq!(fmi3ExitInitializationMode(c), 3);
        fmi3FreeInstance(c);
    }
    let log = log_of(103);
    assert!(
        log.iter()
            .any(|e| e.2.contains("unknown log category 'noSuchCategory'")),
        "{log:?}"
    );
    assert!(
        log.iter().all(|e| !e.2.contains("exiting initialization")),
        "{log:?}"
    );
}

fn instantiate(kind: Kind, tok: &str, event_mode: bool) -> fmi3Instance {
    let name = CString::new(format!("t-{}", kind.id())).expect("cstr");
    let tok = CString::new(tok).expect("cstr");
    // SAFETY: valid strings; the logger is a real function.
    unsafe {
        fmi3InstantiateCoSimulation(
            name.as_ptr(),
            tok.as_ptr(),
            null(),
            false,
            true,
            event_mode,
            false,
            null(),
            0,
            null_mut(),
            Some(logger),
            None,
        )
    }
}

fn step(c: fmi3Instance, t: f64, h: f64) -> i32 {
    let (mut e, mut term, mut early, mut last) = (true, true, true, 0.0);
    // SAFETY: live instance and valid out-pointers.
    let s = unsafe { fmi3DoStep(c, t, h, true, &mut e, &mut term, &mut early, &mut last) };
    if s == 0 {
        assert!(!e && !term && !early);
        assert!((last - (t + h)).abs() < 1e-12);
    }
    s
}

#[test]
fn fmi3_controller_runs_and_refusals_are_logged_with_their_reason() {
    assert!(instantiate(Kind::Controller, "{bad}", false).is_null());
    assert!(
        instantiate(Kind::Controller, &token(Kind::Controller, Fmi::V3), true).is_null(),
        "event mode refused"
    );
    assert!(
        instantiate(Kind::Controller, &token(Kind::Controller, Fmi::V2), false).is_null(),
        "FMI 2 GUID refused"
    );
    let c = instantiate(Kind::Controller, &token(Kind::Controller, Fmi::V3), false);
    assert!(!c.is_null());
    // SAFETY: live instance, one-element arrays.
    unsafe {
        assert_eq!(
            fmi3EnterInitializationMode(c, false, 0.0, 0.0, false, 0.0),
            0
        );
        assert_eq!(fmi3ExitInitializationMode(c), 0);
        let vr = 1u32;
        assert_eq!(fmi3SetFloat64(c, &vr, 1, &10.0, 1), 0);
        assert_eq!(fmi3SetFloat64(c, &vr, 1, &f64::NAN, 1), 3);
        assert_eq!(
            fmi3SetFloat64(c, &vr, 1, &1.0, 2),
            3,
            "nValues != nValueReferences"
        );
        assert_eq!(step(c, 0.0, 0.0243), 0);
        let mut u = 0.0;
        let vr_u = 10u32;
        assert_eq!(fmi3GetFloat64(c, &vr_u, 1, &mut u, 1), 0);
        assert!((u - (0.38 * 10.0 + 0.3 * 0.0243 * 10.0)).abs() < 1e-12);
        assert_eq!(step(c, 5.0, 0.0243), 3);
        let mut x = 0u8;
        assert_eq!(fmi3GetUInt8(c, &vr, 1, &mut x, 1), 3, "no UInt8 variables");
        assert_eq!(fmi3EnterEventMode(c), 3);
        let mut s: fmi3FMUState = null_mut();
        assert_eq!(fmi3GetFMUState(c, &mut s), 0);
        assert_eq!(fmi3FreeFMUState(c, &mut s), 0);
        fmi3FreeInstance(c);
    }
    let log = log_of(0);
    assert!(
        log.iter().any(|(s, cat, m)| *s == 3
            && cat == "logStatusError"
            && m.contains("theta_ref = NaN refused")),
        "{log:?}"
    );
    assert!(
        log.iter().any(|(_, _, m)| m.contains("does not follow on")),
        "{log:?}"
    );
    assert!(
        log.iter()
            .any(|(_, _, m)| m.contains("instantiationToken {bad} does not match")),
        "{log:?}"
    );
}

#[test]
fn fmi3_plant_holds_its_inputs_over_a_step() {
    let c = instantiate(Kind::Plant, &token(Kind::Plant, Fmi::V3), false);
    // SAFETY: live instance, one-element arrays.
    unsafe {
        assert_eq!(
            fmi3EnterInitializationMode(c, false, 0.0, 0.0, true, 10.0),
            0
        );
        assert_eq!(fmi3ExitInitializationMode(c), 0);
        let vrs = [1u32, 2];
        assert_eq!(
            fmi3SetFloat64(c, vrs.as_ptr(), 2, [51.0, 49.0].as_ptr(), 2),
            0
        );
        assert_eq!(step(c, 0.0, 2.0), 0);
        let mut th = 0.0;
        let vr = 10u32;
        assert_eq!(fmi3GetFloat64(c, &vr, 1, &mut th, 1), 0);
        // Eq. (4) step response at t = 2 s for u = 1: K (t^2/(2p) - t/p^2 + (1 - e^{-pt})/p^3).
        let (k, p, t) = (2.0 * 0.25 * 10.0 / 0.0219, 0.3129 / 0.0219, 2.0f64);
        let want = k * (t * t / (2.0 * p) - t / (p * p) + (1.0 - (-p * t).exp()) / p.powi(3));
        assert!((th - want).abs() < 1e-9 * want, "{th} vs {want}");
        assert_eq!(step(c, 2.0, 9.0), 3, "past stopTime");
        fmi3FreeInstance(c);
    }
}
