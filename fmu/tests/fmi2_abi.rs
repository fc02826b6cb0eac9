//! The FMI 2.0 C boundary called directly, as a C host would: statuses, the state machine, bad
//! pointers and values, snapshots. Run with `cargo test -p tworotor-fmu --features fmi2`.
#![cfg(feature = "fmi2")]

use std::ffi::{CString, c_void};
use std::ptr::{null, null_mut};
use tworotor_fmu::fmi2::*;
use tworotor_fmu::vars::{Fmi, Kind, token};

const OK: i32 = 0;
const ERR: i32 = 3;

fn callbacks() -> fmi2CallbackFunctions {
    fmi2CallbackFunctions {
        logger: None,
        allocateMemory: None,
        freeMemory: None,
        stepFinished: None,
        componentEnvironment: null_mut(),
    }
}

fn instantiate(kind: Kind) -> fmi2Component {
    let name = CString::new("test").expect("cstr");
    let guid = CString::new(token(kind, Fmi::V2)).expect("cstr");
    let cb = callbacks();
    // SAFETY: valid strings and callbacks for the duration of the call.
    unsafe { fmi2Instantiate(name.as_ptr(), 1, guid.as_ptr(), null(), &cb, 0, 0) }
}

fn init(c: fmi2Component) {
    // SAFETY: c is a live instance.
    unsafe {
        assert_eq!(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), OK);
        assert_eq!(fmi2EnterInitializationMode(c), OK);
        assert_eq!(fmi2ExitInitializationMode(c), OK);
    }
}

fn get(c: fmi2Component, vr: u32) -> f64 {
    let mut v = f64::NAN;
    // SAFETY: one reference, one value.
    assert_eq!(unsafe { fmi2GetReal(c, &vr, 1, &mut v) }, OK);
    v
}

fn set(c: fmi2Component, vr: u32, v: f64) -> i32 {
    // SAFETY: one reference, one value.
    unsafe { fmi2SetReal(c, &vr, 1, &v) }
}

#[test]
fn wrong_guid_type_or_null_name_refuse_instantiation() {
    let name = CString::new("x").expect("cstr");
    let bad = CString::new("{00000000-0000-0000-0000-000000000000}").expect("cstr");
    let good = CString::new(token(Kind::Controller, Fmi::V2)).expect("cstr");
    let cb = callbacks();
    // SAFETY: valid (or deliberately null) arguments.
    unsafe {
        assert!(fmi2Instantiate(name.as_ptr(), 1, bad.as_ptr(), null(), &cb, 0, 0).is_null());
        assert!(fmi2Instantiate(name.as_ptr(), 0, good.as_ptr(), null(), &cb, 0, 0).is_null());
        assert!(fmi2Instantiate(null(), 1, good.as_ptr(), null(), &cb, 0, 0).is_null());
        assert!(fmi2Instantiate(name.as_ptr(), 1, good.as_ptr(), null(), null(), 0, 0).is_null());
    }
}

#[test]
fn controller_first_sample_is_the_pi_d_law() {
    let c = instantiate(Kind::Controller);
    assert!(!c.is_null());
    init(c);
    assert_eq!(set(c, 1, 10.0), OK); // theta_ref
    // SAFETY: live instance.
    assert_eq!(unsafe { fmi2DoStep(c, 0.0, 0.0243, 1) }, OK);
    let u = get(c, 10);
    // theta_hat after one CF update from 0 with y_a = y_g = 0 is 0: u = kp e + ki Ts e.
    assert!(
        (u - (0.38 * 10.0 + 0.3 * 0.0243 * 10.0)).abs() < 1e-12,
        "{u}"
    );
    assert_eq!(get(c, 11), 50.0 + u);
    // SAFETY: frees the instance once.
    unsafe { fmi2FreeInstance(c) };
}

#[test]
fn illegal_calls_are_refused_and_change_nothing() {
    let c = instantiate(Kind::Controller);
    // SAFETY: live instance and deliberately bad arguments.
    unsafe {
        assert_eq!(
            fmi2DoStep(c, 0.0, 0.0243, 1),
            ERR,
            "doStep before initialization"
        );
        let mut v = 0.0;
        let vr = 10u32;
        assert_eq!(fmi2GetReal(c, &vr, 1, &mut v), ERR, "get in Instantiated");
        init(c);
        assert_eq!(fmi2GetReal(c, null(), 1, &mut v), ERR, "NULL vr");
        assert_eq!(fmi2GetReal(c, &vr, 1, null_mut()), ERR, "NULL value");
        assert_eq!(fmi2GetReal(c, null(), 0, null_mut()), OK, "empty request");
        assert_eq!(set(c, 1, f64::NAN), ERR, "NaN input");
        assert_eq!(set(c, 1, f64::INFINITY), ERR, "inf input");
        assert_eq!(get(c, 1), 0.0, "refused value not stored");
        assert_eq!(set(c, 999, 1.0), ERR, "unknown vr");
        assert_eq!(set(c, 113, 0.01), ERR, "fixed Ts in step mode");
        assert_eq!(set(c, 10, 1.0), ERR, "outputs are not settable");
        assert_eq!(set(c, 101, -1.0), ERR, "a_c out of range");
        let f = 7i32;
        let vr_filter = 100u32;
        assert_eq!(fmi2SetInteger(c, &vr_filter, 1, &f), ERR, "filter = 7");
        assert_eq!(
            fmi2SetReal(c, &vr_filter, 1, &1.0),
            ERR,
            "Integer via SetReal"
        );
        assert_eq!(fmi2DoStep(c, 0.0, 0.0, 1), ERR, "zero step");
        assert_eq!(fmi2DoStep(c, 0.0, -1.0, 1), ERR, "negative step");
        assert_eq!(fmi2DoStep(c, 0.0, 0.0243, 1), OK);
        assert_eq!(
            fmi2DoStep(c, 1.0, 0.0243, 1),
            ERR,
            "communication point jump"
        );
        assert_eq!(
            fmi2DoStep(c, 0.0243, 0.0243, 1),
            OK,
            "still usable after refusals"
        );
        assert_eq!(fmi2DoStep(null_mut(), 0.0, 0.1, 1), ERR, "NULL instance");
        assert_eq!(fmi2Terminate(c), OK);
        assert_eq!(
            fmi2DoStep(c, 0.0486, 0.0243, 1),
            ERR,
            "doStep after terminate"
        );
        fmi2FreeInstance(c);
        fmi2FreeInstance(null_mut());
    }
}

#[test]
fn tunable_filter_switch_is_accepted_between_steps() {
    let c = instantiate(Kind::Controller);
    init(c);
    set(c, 2, 5.0);
    // SAFETY: live instance.
    unsafe {
        for k in 0..100 {
            assert_eq!(fmi2DoStep(c, k as f64 * 0.0243, 0.0243, 1), OK);
        }
        let before = get(c, 13);
        let (vr, code) = (100u32, 3i32);
        assert_eq!(fmi2SetInteger(c, &vr, 1, &code), OK);
        assert_eq!(fmi2DoStep(c, 100.0 * 0.0243, 0.0243, 1), OK);
        let after = get(c, 13);
        assert!(
            (after - before).abs() < 0.1,
            "bumpless: {before} -> {after}"
        );
        fmi2FreeInstance(c);
    }
}

fn run_plant(c: fmi2Component, from: usize, n: usize) -> Vec<f64> {
    (from..from + n)
        .map(|k| {
            set(c, 1, 50.0 + (k as f64 * 0.1).sin());
            // SAFETY: live instance.
            assert_eq!(unsafe { fmi2DoStep(c, k as f64 * 0.01, 0.01, 1) }, OK);
            get(c, 12)
        })
        .collect()
}

#[test]
fn fmu_state_and_serialization_resume_bit_exact() {
    let c = instantiate(Kind::Plant);
    // SAFETY: live instance, valid out-pointers.
    unsafe {
        let (vr, on) = (105u32, 1i32);
        assert_eq!(fmi2SetBoolean(c, &vr, 1, &on), OK, "noise on");
        init(c);
        run_plant(c, 0, 50);
        let mut s: fmi2FMUstate = null_mut();
        assert_eq!(fmi2GetFMUstate(c, &mut s), OK);
        let a = run_plant(c, 50, 50);
        assert_eq!(fmi2SetFMUstate(c, s), OK);
        let b = run_plant(c, 50, 50);
        assert_eq!(a, b, "restore resumes bit-exact");
        let mut size = 0usize;
        assert_eq!(fmi2SerializedFMUstateSize(c, s, &mut size), OK);
        let mut buf = vec![0 as fmi2Byte; size];
        assert_eq!(fmi2SerializeFMUstate(c, s, buf.as_mut_ptr(), size), OK);
        assert_eq!(
            fmi2SerializeFMUstate(c, s, buf.as_mut_ptr(), size - 1),
            ERR,
            "short buffer"
        );
        let mut s2: fmi2FMUstate = null_mut();
        assert_eq!(fmi2DeSerializeFMUstate(c, buf.as_ptr(), size, &mut s2), OK);
        assert_eq!(fmi2SetFMUstate(c, s2), OK);
        assert_eq!(
            run_plant(c, 50, 50),
            a,
            "deserialized state resumes bit-exact"
        );
        buf[10] ^= 0x5a;
        buf.truncate(size / 2);
        let mut s3: fmi2FMUstate = null_mut();
        assert_eq!(
            fmi2DeSerializeFMUstate(c, buf.as_ptr(), buf.len(), &mut s3),
            ERR,
            "corrupt bytes"
        );
        // A controller refuses a plant's state.
        let other = instantiate(Kind::Controller);
        assert_eq!(fmi2SetFMUstate(other, s), ERR);
        assert_eq!(fmi2FreeFMUstate(c, &mut s), OK);
        assert!(s.is_null());
        assert_eq!(fmi2FreeFMUstate(c, &mut s2), OK);
        assert_eq!(fmi2SetFMUstate(c, null_mut()), ERR);
        // Reset, then the same run again gives the same numbers.
        assert_eq!(fmi2Reset(c), OK);
        assert_eq!(fmi2SetBoolean(c, &vr, 1, &on), OK);
        init(c);
        let first = run_plant(c, 0, 100);
        assert_eq!(fmi2Reset(c), OK);
        assert_eq!(fmi2SetBoolean(c, &vr, 1, &on), OK);
        init(c);
        assert_eq!(run_plant(c, 0, 100), first);
        fmi2FreeInstance(other);
        fmi2FreeInstance(c);
    }
}

#[test]
fn instances_are_independent_and_usable_from_other_threads() {
    let a = instantiate(Kind::Plant) as usize;
    let b = instantiate(Kind::Plant) as usize;
    init(a as fmi2Component);
    init(b as fmi2Component);
    set(b as fmi2Component, 1, 60.0);
    let ta = std::thread::spawn(move || run_plant(a as fmi2Component, 0, 20));
    let ya = ta.join().expect("thread");
    // SAFETY: live instance.
    assert_eq!(unsafe { fmi2DoStep(b as fmi2Component, 0.0, 0.01, 1) }, OK);
    let yb = get(b as fmi2Component, 10);
    assert!(ya.iter().all(|v| v.is_finite()));
    assert!(yb > 0.0, "b moved with its own input: {yb}");
    // SAFETY: each freed once.
    unsafe {
        fmi2FreeInstance(a as *mut c_void);
        fmi2FreeInstance(b as *mut c_void);
    }
}

#[test]
fn a_serialized_state_with_a_bad_period_or_nan_is_refused_and_huge_steps_too() {
    let c = instantiate(Kind::Controller);
    // SAFETY: live instance, valid out-pointers and buffers of the stated sizes.
    unsafe {
        init(c);
        assert_eq!(fmi2DoStep(c, 0.0, 0.0243, 1), OK);
        let mut s: fmi2FMUstate = null_mut();
        assert_eq!(fmi2GetFMUstate(c, &mut s), OK);
        let mut size = 0usize;
        assert_eq!(fmi2SerializedFMUstateSize(c, s, &mut size), OK);
        let mut buf = vec![0 as fmi2Byte; size];
        assert_eq!(fmi2SerializeFMUstate(c, s, buf.as_mut_ptr(), size), OK);
        let bytes: Vec<u8> = buf.iter().map(|b| *b as u8).collect();
        // postcard writes an f64 as its 8 little-endian bytes: find the period Ts = 0.0243.
        let ts = 0.0243f64.to_le_bytes();
        let at: Vec<usize> = (0..bytes.len() - 8)
            .filter(|&i| bytes[i..i + 8] == ts)
            .collect();
        assert!(!at.is_empty(), "Ts is in the state");
        for bad in [-0.0243f64, 0.0, f64::NAN, f64::INFINITY] {
            let mut b = buf.clone();
            for &i in &at {
                for (k, x) in bad.to_le_bytes().iter().enumerate() {
                    b[i + k] = *x as fmi2Byte;
                }
            }
            let mut s2: fmi2FMUstate = null_mut();
            assert_eq!(
                fmi2DeSerializeFMUstate(c, b.as_ptr(), b.len(), &mut s2),
                ERR,
                "a state with Ts = {bad} must be refused (it would make doStep loop forever)"
            );
            assert!(s2.is_null());
        }
        // The intact bytes still restore.
        let mut s3: fmi2FMUstate = null_mut();
        assert_eq!(fmi2DeSerializeFMUstate(c, buf.as_ptr(), size, &mut s3), OK);
        assert_eq!(fmi2FreeFMUstate(c, &mut s3), OK);
        assert_eq!(fmi2FreeFMUstate(c, &mut s), OK);
        // A step that covers more than 10^7 controller samples is refused, at once.
        let t0 = std::time::Instant::now();
        assert_eq!(fmi2DoStep(c, 0.0243, 1e9, 1), ERR);
        assert!(t0.elapsed() < std::time::Duration::from_secs(1));
        assert_eq!(
            fmi2DoStep(c, 0.0243, 0.0243, 1),
            OK,
            "and the instance goes on"
        );
        fmi2FreeInstance(c);
    }
}
