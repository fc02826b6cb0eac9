//! Fuzz target `fmi_calls`: random call sequences through the FMI 2.0 C boundary of
//! `tworotor-fmu` (built with its `fmi2` feature), as a careless or hostile host would make
//! them.
//!
//! An input is read as up to [`MAX_CALLS`] calls on two instance slots and three FMU-state
//! slots: instantiate (right and wrong GUIDs, names, types, NULL callbacks), setup, enter and
//! exit initialization, get and set of every type with known and unknown value references and
//! any value (NaN, infinities, subnormals), doStep with any communication point and step,
//! terminate, reset, free, debug logging, FMU states (get, set, free, serialize, and deserialize
//! of bytes the input corrupts), the status getters and the unsupported functions, in any
//! order, with NULL wherever the API takes a pointer. This side keeps its own contract: every
//! pointer it passes is NULL or valid for the length it gives, and an instance is never touched
//! after fmi2FreeInstance.
//!
//! Checks:
//! - no call crashes or returns fmi2Fatal (which this FMU returns only for a panic it caught),
//!   and every status is a defined one;
//! - a call on a NULL instance returns fmi2Error, and so does one that passes a NULL array
//!   with a non-zero length;
//! - fmi2Instantiate succeeds exactly when the name, the type, the GUID and the callbacks are
//!   right;
//! - a refused call changes nothing: the instance's serialized FMU state is the same before
//!   and after (the Architecture Invariant of `instance.rs`);
//! - every value fmi2GetReal returns is finite;
//! - every log message reaches the host as a printf format without conversions (each `%` is
//!   `%%`) and with FMI's `#` escaped (`##`), from the right instance and in a known category.
//!
//! To bound the work of one input, the step size is kept within [`MAX_STEP`] seconds and a
//! controller period Ts below [`MIN_TS`] is raised to it (a step costs h/Ts controller periods).

use crate::bytes::Bytes;
use std::cell::RefCell;
use std::ffi::{CStr, CString, c_char, c_int, c_void};
use std::ptr::{null, null_mut};
use tworotor_fmu::fmi2::*;
use tworotor_fmu::vars::{CONTROLLER, Fmi, Kind, LOG_CATEGORIES, PLANT, token};

/// Most calls made for one input.
pub const MAX_CALLS: usize = 64;
/// Largest communication step tried (s).
pub const MAX_STEP: f64 = 1.0;
/// Smallest controller period tried (s).
pub const MIN_TS: f64 = 1e-3;

const OK: fmi2Status = fmi2OK;
const ERROR: fmi2Status = fmi2Error;
/// The controller's Ts (the plant's vr 113 is dead_band, which the same floor does not hurt).
const VR_TS: u32 = 113;
/// componentEnvironment of slot k is ENV_BASE + k.
const ENV_BASE: usize = 0x7e57_0000;

#[derive(Default)]
struct LogCheck {
    /// The first malformed message, if any.
    fault: Option<String>,
    /// The last message, for the report of a failure.
    last: String,
}

thread_local! {
    static LOG: RefCell<LogCheck> = RefCell::new(LogCheck::default());
}

/// Whether `msg` is safe to hand to printf as a format and to an FMI 2 host as a message:
/// every `%` doubled, every run of `#` of even length.
fn escaped(msg: &[u8]) -> bool {
    let mut i = 0;
    while i < msg.len() {
        let run = msg[i..].iter().take_while(|&&c| c == msg[i]).count();
        if matches!(msg[i], b'%' | b'#') && run % 2 == 1 {
            return false;
        }
        i += run;
    }
    true
}

/// The host's logger. FMI 2 declares it variadic (printf-like); the FMU calls it with a format
/// that has no conversions, so it takes the named arguments only.
///
/// # Safety
/// Called by the FMU with NUL-terminated strings or NULL.
unsafe extern "C" fn logger(
    env: *mut c_void,
    name: *const c_char,
    status: c_int,
    category: *const c_char,
    msg: *const c_char,
) {
    let text = |p: *const c_char| {
        // SAFETY: the FMU passes NUL-terminated strings (NULL is checked first).
        (!p.is_null()).then(|| unsafe { CStr::from_ptr(p) }.to_bytes().to_vec())
    };
    let (name, category, msg) = (text(name), text(category), text(msg));
    let mut fault = None;
    let env = env as usize;
    if !(ENV_BASE..ENV_BASE + 2).contains(&env) {
        fault = Some(format!(
            "componentEnvironment {env:#x} is not the one given"
        ));
    } else if name.is_none() {
        fault = Some("instanceName is NULL".into());
    } else if !(0..=4).contains(&status) {
        fault = Some(format!("status {status}"));
    } else if !category
        .as_deref()
        .is_some_and(|c| LOG_CATEGORIES.iter().any(|(n, _)| n.as_bytes() == c))
    {
        fault = Some(format!("category {category:?}"));
    }
    let shown = msg
        .as_deref()
        .map(|m| String::from_utf8_lossy(m).into_owned());
    match &msg {
        None => fault = fault.or(Some("message is NULL".into())),
        Some(m) if !escaped(m) => {
            fault = fault.or(Some(format!(
                "message not escaped for printf/FMI: {shown:?}"
            )));
        }
        _ => {}
    }
    LOG.with(|l| {
        let mut l = l.borrow_mut();
        l.last = shown.unwrap_or_default();
        if l.fault.is_none() {
            l.fault = fault;
        }
    });
}

/// `FMI_SEQ_TRACE=1` prints each call and its status (to see what an input does).
fn trace() -> bool {
    static ON: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *ON.get_or_init(|| std::env::var_os("FMI_SEQ_TRACE").is_some())
}

type NamedLogger =
    unsafe extern "C" fn(*mut c_void, *const c_char, c_int, *const c_char, *const c_char);

/// The logger as the header's (variadic) type, where the C ABI passes a variadic call's named
/// arguments as it passes a plain call's (x86_64 System V, AArch64); elsewhere no logger.
fn host_logger() -> fmi2CallbackLogger {
    #[cfg(any(target_arch = "x86_64", target_arch = "aarch64"))]
    {
        type Variadic = unsafe extern "C" fn(
            fmi2ComponentEnvironment,
            fmi2String,
            fmi2Status,
            fmi2String,
            fmi2String,
            ...
        );
        // SAFETY: both are `extern "C"` function pointers of the same size; on these targets a
        // call through the variadic type passes the five named arguments in the registers the
        // plain function reads them from, and it reads nothing else.
        Some(unsafe { std::mem::transmute::<NamedLogger, Variadic>(logger) })
    }
    #[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
    {
        None
    }
}

/// The value references the two models have, and a few neither has.
fn vrs() -> Vec<u32> {
    let mut v: Vec<u32> = CONTROLLER.iter().chain(PLANT).map(|v| v.vr).collect();
    v.sort_unstable();
    v.dedup();
    v.extend([4, 9, 99, 999, u32::MAX]);
    v
}

/// Typical values for the variables (starts, bounds, and a little outside them).
fn typical() -> Vec<f64> {
    let mut v = vec![0.0243, 0.01, 50.0, 100.0, 0.5, 2.0, 3.0];
    for var in CONTROLLER.iter().chain(PLANT) {
        v.extend(var.start);
        for m in [var.min, var.max].into_iter().flatten() {
            v.extend([m, m * 1.5 - 1.0]);
        }
    }
    v
}

/// One host: two instance slots, three FMU-state slots, a buffer of serialized state.
struct Host {
    inst: [fmi2Component; 2],
    states: [fmi2FMUstate; 3],
    buf: Vec<fmi2Byte>,
    callbacks: [Box<fmi2CallbackFunctions>; 2],
    vrs: Vec<u32>,
    typical: Vec<f64>,
    /// The call being made, for messages.
    call: String,
}

fn callbacks(slot: usize, logger: fmi2CallbackLogger) -> Box<fmi2CallbackFunctions> {
    Box::new(fmi2CallbackFunctions {
        logger,
        allocateMemory: None,
        freeMemory: None,
        stepFinished: None,
        componentEnvironment: (ENV_BASE + slot) as *mut c_void,
    })
}

pub fn run(data: &[u8]) {
    LOG.with(|l| *l.borrow_mut() = LogCheck::default());
    let mut h = Host {
        inst: [null_mut(); 2],
        states: [null_mut(); 3],
        buf: Vec::new(),
        callbacks: [callbacks(0, None), callbacks(1, None)],
        vrs: vrs(),
        typical: typical(),
        call: String::new(),
    };
    let mut b = Bytes::new(data);
    for _ in 0..MAX_CALLS {
        if b.is_empty() {
            break;
        }
        h.step(&mut b);
    }
    h.finish();
}

impl Host {
    /// Checks a status and the log after a call.
    fn status(&self, s: fmi2Status) -> fmi2Status {
        if trace() {
            eprintln!("{} -> {s}", self.call);
        }
        let last = LOG.with(|l| l.borrow().last.clone());
        assert!(
            s != fmi2Fatal,
            "{} returned fmi2Fatal (a panic caught at the boundary); last message: {last:?}",
            self.call
        );
        assert!((0..=3).contains(&s), "{} returned {s}", self.call);
        if let Some(f) = LOG.with(|l| l.borrow_mut().fault.take()) {
            panic!("{}: bad log message: {f}", self.call);
        }
        s
    }

    /// An instance to call: the slot's (possibly NULL), or sometimes NULL on purpose.
    fn component(&self, b: &mut Bytes) -> (usize, fmi2Component) {
        let slot = b.below(2);
        let c = if b.below(16) == 0 {
            null_mut()
        } else {
            self.inst[slot]
        };
        (slot, c)
    }

    /// The serialized FMU state of a live instance, for the "refused changes nothing" check.
    fn fingerprint(&self, c: fmi2Component) -> Option<Vec<fmi2Byte>> {
        if c.is_null() {
            return None;
        }
        let mut s: fmi2FMUstate = null_mut();
        let mut n = 0usize;
        // SAFETY: c is live; s and n are valid out-pointers; buf holds n bytes.
        unsafe {
            assert_eq!(fmi2GetFMUstate(c, &mut s), OK, "fmi2GetFMUstate");
            assert_eq!(fmi2SerializedFMUstateSize(c, s, &mut n), OK);
            let mut buf = vec![0 as fmi2Byte; n];
            assert_eq!(fmi2SerializeFMUstate(c, s, buf.as_mut_ptr(), n), OK);
            assert_eq!(fmi2FreeFMUstate(c, &mut s), OK);
            Some(buf)
        }
    }

    /// Runs `f` on instance `c` and checks: a defined status, Error for NULL, and nothing
    /// changed when refused. (Not for the getters: in initialization mode a get computes the
    /// outputs from the parameters and keeps them, which is no change a host can see.)
    fn checked(&mut self, c: fmi2Component, name: &str, f: impl FnOnce() -> fmi2Status) -> i32 {
        self.call = name.to_string();
        let before = self.fingerprint(c);
        let s = self.status(f());
        if c.is_null() {
            assert_eq!(s, ERROR, "{name} on a NULL instance");
        } else if s == ERROR {
            let after = self.fingerprint(c);
            assert!(
                before == after,
                "{name} was refused but changed the instance"
            );
        }
        s
    }

    /// A value reference array of n, and whether to pass it as NULL.
    fn vr_array(&self, b: &mut Bytes, n: usize) -> (Vec<u32>, bool) {
        let v = (0..n)
            .map(|_| {
                if b.below(8) == 0 {
                    b.u32()
                } else {
                    b.pick(&self.vrs)
                }
            })
            .collect();
        (v, b.below(12) == 0)
    }

    fn real(&self, b: &mut Bytes) -> f64 {
        b.f64(&self.typical)
    }

    fn ptr<T>(v: &[T], null: bool) -> *const T {
        if null { std::ptr::null() } else { v.as_ptr() }
    }

    fn ptr_mut<T>(v: &mut [T], null: bool) -> *mut T {
        if null {
            std::ptr::null_mut()
        } else {
            v.as_mut_ptr()
        }
    }

    fn step(&mut self, b: &mut Bytes) {
        match b.below(22) {
            0 => self.instantiate(b),
            1 => {
                let slot = b.below(2);
                self.call = "fmi2FreeInstance".into();
                let c = std::mem::replace(&mut self.inst[slot], null_mut());
                // SAFETY: c is live or NULL, and the slot no longer holds it.
                unsafe { fmi2FreeInstance(c) };
                self.status(OK);
            }
            2 => {
                let (_, c) = self.component(b);
                let times = [0.0, 1.0, -1.0, 10.0, 0.05, 1e9];
                let (tol_on, tol) = (c_int::from(b.bool()), b.f64(&[1e-6, 0.0]));
                let start = b.f64(&times);
                let (stop_on, stop) = (c_int::from(b.below(3) != 0), b.f64(&times));
                // SAFETY: c is live or NULL.
                self.checked(c, "fmi2SetupExperiment", || unsafe {
                    fmi2SetupExperiment(c, tol_on, tol, start, stop_on, stop)
                });
            }
            3 => {
                let (_, c) = self.component(b);
                // SAFETY: c is live or NULL.
                self.checked(c, "fmi2EnterInitializationMode", || unsafe {
                    fmi2EnterInitializationMode(c)
                });
            }
            4 => {
                let (_, c) = self.component(b);
                // SAFETY: c is live or NULL.
                self.checked(c, "fmi2ExitInitializationMode", || unsafe {
                    fmi2ExitInitializationMode(c)
                });
            }
            5 => {
                let (_, c) = self.component(b);
                // SAFETY: c is live or NULL.
                self.checked(c, "fmi2Terminate", || unsafe { fmi2Terminate(c) });
            }
            6 => {
                let (_, c) = self.component(b);
                // SAFETY: c is live or NULL.
                let s = self.checked(c, "fmi2Reset", || unsafe { fmi2Reset(c) });
                if !c.is_null() {
                    assert_eq!(s, OK, "fmi2Reset on a live instance");
                }
            }
            7 => self.set_real(b),
            8 | 9 => self.set_int(b),
            10 | 11 => self.get(b),
            12 | 13 => self.do_step(b),
            14..=17 => self.fmu_state(b),
            18 => self.debug_logging(b),
            19 => self.status_getters(b),
            20 => self.unsupported(b),
            _ => {
                self.call = "fmi2GetTypesPlatform / fmi2GetVersion".into();
                // SAFETY: no arguments; both return static NUL-terminated strings.
                let (p, v) = unsafe { (fmi2GetTypesPlatform(), fmi2GetVersion()) };
                // SAFETY: as above.
                let (p, v) = unsafe { (CStr::from_ptr(p), CStr::from_ptr(v)) };
                assert_eq!((p.to_bytes(), v.to_bytes()), (&b"default"[..], &b"2.0"[..]));
            }
        }
    }

    fn instantiate(&mut self, b: &mut Bytes) {
        let slot = b.below(2);
        if !self.inst[slot].is_null() {
            self.call = "fmi2FreeInstance (before instantiating into its slot)".into();
            // SAFETY: live, and forgotten right after.
            unsafe { fmi2FreeInstance(self.inst[slot]) };
            self.inst[slot] = null_mut();
        }
        let name: Option<CString> = match b.below(6) {
            0 => None,
            1 => Some(CString::default()),
            2 | 3 => {
                let n = b.below(24);
                let bytes: Vec<u8> = b.take(n).iter().copied().filter(|&c| c != 0).collect();
                Some(CString::new(bytes).unwrap_or_default())
            }
            _ => Some(CString::from(c"ctl %s #r1# 100%")),
        };
        let guid: Option<CString> = match b.below(8) {
            0 => None,
            1 => Some(CString::from(c"{00000000-0000-0000-0000-000000000000}")),
            2 => CString::new(token(Kind::Controller, Fmi::V3)).ok(),
            3 => CString::new(format!("{}%n%s#", token(Kind::Plant, Fmi::V2))).ok(),
            4 | 5 => CString::new(token(Kind::Plant, Fmi::V2)).ok(),
            _ => CString::new(token(Kind::Controller, Fmi::V2)).ok(),
        };
        let fmu_type = match b.below(8) {
            0 => 0,
            1 => b.u32() as i32,
            _ => 1,
        };
        let logger = if b.below(4) == 0 { None } else { host_logger() };
        self.callbacks[slot] = callbacks(slot, logger);
        let functions: *const fmi2CallbackFunctions = if b.below(10) == 0 {
            null()
        } else {
            &*self.callbacks[slot]
        };
        let (visible, logging_on) = (c_int::from(b.bool()), c_int::from(b.bool()));
        let cstr = |s: &Option<CString>| s.as_ref().map_or(null(), |s| s.as_ptr());
        let resources = c"file:///nonexistent/resources".as_ptr();
        self.call = format!("fmi2Instantiate(name {name:?}, guid {guid:?}, type {fmu_type})");
        // SAFETY: every pointer is NULL or valid (strings NUL-terminated, callbacks boxed in
        // self, which outlives the instance).
        let c = unsafe {
            fmi2Instantiate(
                cstr(&name),
                fmu_type,
                cstr(&guid),
                resources,
                functions,
                visible,
                logging_on,
            )
        };
        self.status(OK);
        let guid_ok = guid.as_ref().is_some_and(|g| {
            let g = g.to_bytes();
            Kind::ALL
                .into_iter()
                .any(|k| token(k, Fmi::V2).as_bytes() == g)
        });
        let should = name.as_ref().is_some_and(|n| !n.is_empty())
            && fmu_type == 1
            && guid_ok
            && !functions.is_null();
        assert_eq!(
            !c.is_null(),
            should,
            "{}: instantiated = {}",
            self.call,
            !c.is_null()
        );
        self.inst[slot] = c;
    }

    fn set_real(&mut self, b: &mut Bytes) {
        let (_, c) = self.component(b);
        let n = b.below(5);
        let (vr, vr_null) = self.vr_array(b, n);
        let mut v: Vec<f64> = (0..n).map(|_| self.real(b)).collect();
        for (r, x) in vr.iter().zip(&mut v) {
            if *r == VR_TS && *x > 0.0 && *x < MIN_TS {
                *x = MIN_TS;
            }
        }
        let v_null = b.below(12) == 0;
        let (pv, pvals) = (Self::ptr(&vr, vr_null), Self::ptr(&v, v_null));
        // SAFETY: c is live or NULL; the arrays hold n elements or are NULL.
        let s = self.checked(c, "fmi2SetReal", || unsafe { fmi2SetReal(c, pv, n, pvals) });
        if n > 0 && (vr_null || v_null) {
            assert_eq!(s, ERROR, "fmi2SetReal with a NULL array");
        }
    }

    fn set_int(&mut self, b: &mut Bytes) {
        let (_, c) = self.component(b);
        let n = b.below(5);
        let (vr, vr_null) = self.vr_array(b, n);
        let ints = [0, 1, 2, 3, 4, -1, 7, i32::MAX, i32::MIN, 12345];
        let v: Vec<c_int> = (0..n)
            .map(|_| {
                if b.below(8) == 0 {
                    b.u32() as i32
                } else {
                    b.pick(&ints)
                }
            })
            .collect();
        let v_null = b.below(12) == 0;
        let (pv, pvals) = (Self::ptr(&vr, vr_null), Self::ptr(&v, v_null));
        let boolean = b.bool();
        let name = if boolean {
            "fmi2SetBoolean"
        } else {
            "fmi2SetInteger"
        };
        // SAFETY: c is live or NULL; the arrays hold n elements or are NULL.
        let s = self.checked(c, name, || unsafe {
            if boolean {
                fmi2SetBoolean(c, pv, n, pvals)
            } else {
                fmi2SetInteger(c, pv, n, pvals)
            }
        });
        if n > 0 && (vr_null || v_null) {
            assert_eq!(s, ERROR, "{name} with a NULL array");
        }
    }

    fn get(&mut self, b: &mut Bytes) {
        let (_, c) = self.component(b);
        let n = b.below(5);
        let (vr, vr_null) = self.vr_array(b, n);
        let out_null = b.below(12) == 0;
        let pv = Self::ptr(&vr, vr_null);
        let s = match b.below(3) {
            0 | 1 => {
                let mut out = vec![f64::NAN; n];
                let po = Self::ptr_mut(&mut out, out_null);
                self.call = "fmi2GetReal".into();
                // SAFETY: c is live or NULL; the arrays hold n elements or are NULL.
                let s = self.status(unsafe { fmi2GetReal(c, pv, n, po) });
                if s == OK {
                    for (r, x) in vr.iter().zip(&out) {
                        assert!(x.is_finite(), "fmi2GetReal of vr {r} gives {x}");
                    }
                }
                s
            }
            _ => {
                let mut out = vec![-7 as c_int; n];
                let po = Self::ptr_mut(&mut out, out_null);
                let boolean = b.bool();
                self.call = if boolean {
                    "fmi2GetBoolean"
                } else {
                    "fmi2GetInteger"
                }
                .into();
                // SAFETY: c is live or NULL; the arrays hold n elements or are NULL.
                let s = self.status(unsafe {
                    if boolean {
                        fmi2GetBoolean(c, pv, n, po)
                    } else {
                        fmi2GetInteger(c, pv, n, po)
                    }
                });
                if s == OK && boolean {
                    assert!(out.iter().all(|&x| x == 0 || x == 1), "booleans: {out:?}");
                }
                s
            }
        };
        if c.is_null() || (n > 0 && (vr_null || out_null)) {
            assert_eq!(s, ERROR, "{} with a NULL pointer", self.call);
        }
    }

    fn do_step(&mut self, b: &mut Bytes) {
        let (_, c) = self.component(b);
        // Usually the communication point the instance is at; sometimes anything.
        let mut now = 0.0;
        if !c.is_null() {
            self.call = "fmi2GetRealStatus(fmi2LastSuccessfulTime)".into();
            // SAFETY: live instance, valid out-pointer.
            self.status(unsafe { fmi2GetRealStatus(c, 2, &mut now) });
        }
        let t = if b.below(4) == 0 {
            b.f64(&[now + 1.0, now - 0.0243, 0.0])
        } else {
            now
        };
        let mut h = b.f64(&[0.0243, 0.01, 0.001, 0.1, 0.5, 1.0, 0.0, -0.01, 1e-12]);
        if h.is_finite() && h.abs() > MAX_STEP {
            h = MAX_STEP.copysign(h);
        }
        let no_prior = c_int::from(b.bool());
        // SAFETY: c is live or NULL.
        self.checked(c, &format!("fmi2DoStep({t}, {h})"), || unsafe {
            fmi2DoStep(c, t, h, no_prior)
        });
    }

    fn fmu_state(&mut self, b: &mut Bytes) {
        let (_, c) = self.component(b);
        let k = b.below(3);
        let slot_null = b.below(12) == 0;
        // Held outside `self` while the FMU may write to a slot.
        let mut states = std::mem::replace(&mut self.states, [null_mut(); 3]);
        self.fmu_state_call(b, c, &mut states, k, slot_null);
        self.states = states;
    }

    fn fmu_state_call(
        &mut self,
        b: &mut Bytes,
        c: fmi2Component,
        states: &mut [fmi2FMUstate; 3],
        k: usize,
        slot_null: bool,
    ) {
        let state = states[k];
        let slot: *mut fmi2FMUstate = if slot_null {
            null_mut()
        } else {
            &mut states[k]
        };
        match b.below(5) {
            0 => {
                // SAFETY: c is live or NULL; slot is NULL or holds NULL or a live state.
                let s = self.checked(c, "fmi2GetFMUstate", || unsafe { fmi2GetFMUstate(c, slot) });
                if !c.is_null() && !slot_null {
                    assert_eq!(s, OK, "fmi2GetFMUstate into a valid slot");
                }
            }
            1 => {
                // SAFETY: c is live or NULL; state is NULL or live.
                self.checked(c, "fmi2SetFMUstate", || unsafe {
                    fmi2SetFMUstate(c, state)
                });
            }
            2 => {
                // SAFETY: as for fmi2GetFMUstate; the state is freed and the slot set to NULL.
                self.checked(c, "fmi2FreeFMUstate", || unsafe {
                    fmi2FreeFMUstate(c, slot)
                });
                if !c.is_null() && !slot_null {
                    assert!(states[k].is_null(), "a freed state's slot is NULL");
                }
            }
            3 => {
                let mut n = 0usize;
                let size_null = b.below(12) == 0;
                let pn: *mut usize = if size_null { null_mut() } else { &mut n };
                // SAFETY: c is live or NULL; state is NULL or live; pn is NULL or valid.
                let s = self.checked(c, "fmi2SerializedFMUstateSize", || unsafe {
                    fmi2SerializedFMUstateSize(c, state, pn)
                });
                if s != OK {
                    return;
                }
                // Sometimes a buffer one byte short, or NULL.
                let short = n > 0 && b.below(8) == 0;
                let mut buf = vec![0 as fmi2Byte; n];
                let size = if short { n.saturating_sub(1) } else { n };
                let p = Self::ptr_mut(&mut buf, b.below(12) == 0);
                // SAFETY: p is NULL or holds n >= size bytes.
                let s = self.checked(c, "fmi2SerializeFMUstate", || unsafe {
                    fmi2SerializeFMUstate(c, state, p, size)
                });
                if s == OK {
                    assert!(
                        !short && !p.is_null(),
                        "serialized into a short or NULL buffer"
                    );
                    self.buf = buf;
                }
            }
            _ => {
                // The last serialized state, or the instance's own state now, corrupted as the
                // input says.
                let mut bytes = if b.bool() {
                    self.fingerprint(c).unwrap_or_default()
                } else {
                    self.buf.clone()
                };
                for _ in 0..b.below(4) {
                    let at = b.u16() as usize;
                    match b.below(4) {
                        0 if !bytes.is_empty() => {
                            let i = at % bytes.len();
                            bytes[i] ^= b.u8() as fmi2Byte;
                        }
                        1 => bytes.truncate(at % (bytes.len() + 1)),
                        2 => {
                            let i = at % (bytes.len() + 1);
                            bytes.insert(i, b.u8() as fmi2Byte);
                        }
                        _ => {}
                    }
                }
                let p = Self::ptr(&bytes, b.below(12) == 0);
                let n = bytes.len();
                // SAFETY: p is NULL or holds n bytes; slot as for fmi2GetFMUstate.
                self.checked(c, "fmi2DeSerializeFMUstate", || unsafe {
                    fmi2DeSerializeFMUstate(c, p, n, slot)
                });
            }
        }
    }

    fn debug_logging(&mut self, b: &mut Bytes) {
        let (_, c) = self.component(b);
        let names: Vec<CString> = (0..b.below(4))
            .map(|_| match b.below(5) {
                0 => CString::from(c"logEvents"),
                1 => CString::from(c"logStatusError"),
                2 => CString::from(c"logStatusWarning"),
                3 => CString::from(c"no%such#category"),
                _ => CString::default(),
            })
            .collect();
        let mut ptrs: Vec<*const c_char> = names.iter().map(|n| n.as_ptr()).collect();
        for p in ptrs.iter_mut() {
            if b.below(8) == 0 {
                *p = null();
            }
        }
        let n = ptrs.len();
        let p = Self::ptr(&ptrs, b.below(8) == 0);
        let on = c_int::from(b.bool());
        // SAFETY: c is live or NULL; p is NULL or holds n strings, each NULL or NUL-terminated.
        self.checked(c, "fmi2SetDebugLogging", || unsafe {
            fmi2SetDebugLogging(c, on, n, p)
        });
    }

    fn status_getters(&mut self, b: &mut Bytes) {
        let (_, c) = self.component(b);
        let kind = b.pick(&[0, 1, 2, 3, 4, -1, 99]);
        let out_null = b.below(6) == 0;
        let (mut st, mut r, mut i, mut s) = (0 as fmi2Status, 0.0, 0 as c_int, null());
        // SAFETY: c is live or NULL; every out-pointer is NULL or valid.
        let status = unsafe {
            match b.below(5) {
                0 => {
                    self.call = "fmi2GetStatus".into();
                    fmi2GetStatus(c, kind, if out_null { null_mut() } else { &mut st })
                }
                1 => {
                    self.call = "fmi2GetRealStatus".into();
                    fmi2GetRealStatus(c, kind, if out_null { null_mut() } else { &mut r })
                }
                2 => {
                    self.call = "fmi2GetIntegerStatus".into();
                    fmi2GetIntegerStatus(c, kind, if out_null { null_mut() } else { &mut i })
                }
                3 => {
                    self.call = "fmi2GetBooleanStatus".into();
                    fmi2GetBooleanStatus(c, kind, if out_null { null_mut() } else { &mut i })
                }
                _ => {
                    self.call = "fmi2GetStringStatus".into();
                    fmi2GetStringStatus(c, kind, if out_null { null_mut() } else { &mut s })
                }
            }
        };
        let status = self.status(status);
        if c.is_null() {
            assert_eq!(status, ERROR, "{} on a NULL instance", self.call);
        }
        if status == OK && self.call == "fmi2GetRealStatus" {
            assert!(r.is_finite(), "last successful time {r}");
        }
    }

    fn unsupported(&mut self, b: &mut Bytes) {
        let (_, c) = self.component(b);
        let n = b.below(3);
        let (vr, vr_null) = self.vr_array(b, n);
        let pv = Self::ptr(&vr, vr_null);
        let mut reals = vec![0.0; n];
        let mut strs: Vec<fmi2String> = vec![null(); n];
        let orders: Vec<c_int> = vec![1; n];
        // SAFETY: c is live or NULL; every array is NULL or holds n elements.
        let s = unsafe {
            match b.below(6) {
                0 => {
                    self.call = "fmi2GetString".into();
                    fmi2GetString(c, pv, n, strs.as_mut_ptr())
                }
                1 => {
                    self.call = "fmi2SetString".into();
                    fmi2SetString(c, pv, n, strs.as_ptr())
                }
                2 => {
                    self.call = "fmi2GetDirectionalDerivative".into();
                    fmi2GetDirectionalDerivative(
                        c,
                        pv,
                        n,
                        pv,
                        n,
                        reals.as_ptr(),
                        reals.as_mut_ptr(),
                    )
                }
                3 => {
                    self.call = "fmi2SetRealInputDerivatives".into();
                    fmi2SetRealInputDerivatives(c, pv, n, orders.as_ptr(), reals.as_ptr())
                }
                4 => {
                    self.call = "fmi2GetRealOutputDerivatives".into();
                    fmi2GetRealOutputDerivatives(c, pv, n, orders.as_ptr(), reals.as_mut_ptr())
                }
                _ => {
                    self.call = "fmi2CancelStep".into();
                    fmi2CancelStep(c)
                }
            }
        };
        let s = self.status(s);
        if c.is_null() {
            assert_eq!(s, ERROR, "{} on a NULL instance", self.call);
        }
    }

    /// Frees every state (through a live instance, made for the purpose if none is left) and
    /// every instance, so that nothing leaks.
    fn finish(mut self) {
        self.call = "cleanup".into();
        if self.states.iter().any(|s| !s.is_null()) {
            let c = match self.inst.iter().find(|c| !c.is_null()) {
                Some(&c) => c,
                None => {
                    let name = c"cleanup";
                    let guid = CString::new(token(Kind::Controller, Fmi::V2)).unwrap_or_default();
                    // SAFETY: valid strings and callbacks.
                    let c = unsafe {
                        fmi2Instantiate(
                            name.as_ptr(),
                            1,
                            guid.as_ptr(),
                            null(),
                            &*self.callbacks[0],
                            0,
                            0,
                        )
                    };
                    assert!(!c.is_null(), "instantiate for cleanup");
                    self.inst[0] = c;
                    c
                }
            };
            for s in &mut self.states {
                // SAFETY: c is live; s holds NULL or a live state.
                assert_eq!(unsafe { fmi2FreeFMUstate(c, s) }, OK);
            }
        }
        for c in &mut self.inst {
            // SAFETY: live or NULL, forgotten right after.
            unsafe { fmi2FreeInstance(std::mem::replace(c, null_mut())) };
        }
        self.status(OK);
    }
}

/// Call sequences a careful host makes (and a few mistakes), for the corpus and the stable
/// run. Each is a list of bytes in the language `run` reads.
pub fn seeds() -> Vec<Vec<u8>> {
    // Opcodes as `Host::step` numbers them, with the bytes of their arguments.
    let instantiate =
        |slot: u8, plant: bool| vec![0, slot, 5, if plant { 4 } else { 7 }, 2, 3, 1, 0, 1];
    let setup = |slot: u8| vec![2, slot, 1, 0, 0, 1, 0, 0, 0, 0, 0];
    let enter = |slot: u8| vec![3, slot, 1];
    let exit = |slot: u8| vec![4, slot, 1];
    let do_step = |slot: u8| vec![12, slot, 1, 1, 0, 0, 0];
    let set_real = |slot: u8, vr_index: u8, value_index: u8| {
        vec![7, slot, 1, 1, 1, vr_index, 1, 0, value_index, 1]
    };
    let get_real = |slot: u8| vec![10, slot, 1, 4, 1, 4, 1, 5, 1, 6, 1, 7, 1, 1, 0];
    let get_state = |slot: u8, k: u8| vec![14, slot, 1, k, 1, 0];
    let serialize = |slot: u8, k: u8| vec![17, slot, 1, k, 1, 3, 1, 1, 1];
    let deserialize = |slot: u8, k: u8| vec![16, slot, 1, k, 1, 4, 0, 0, 1];
    // The instance's state now with one byte of its body changed.
    let corrupt = |slot: u8, k: u8| vec![16, slot, 1, k, 1, 4, 1, 1, 40, 0, 0, 0x55, 1];
    let mut careful = Vec::new();
    for part in [
        instantiate(0, false),
        set_real(0, 1, 0),
        setup(0),
        enter(0),
        exit(0),
        do_step(0),
        do_step(0),
        get_real(0),
        get_state(0, 0),
        serialize(0, 0),
        deserialize(0, 1),
        vec![15, 0, 1, 1, 1, 1],
        do_step(0),
        corrupt(0, 2),
        vec![15, 0, 1, 2, 1, 1],
        do_step(0),
        vec![5, 0, 1],
        vec![1, 0],
    ] {
        careful.extend(part);
    }
    let mut plant = Vec::new();
    for part in [
        instantiate(1, true),
        setup(1),
        enter(1),
        get_real(1),
        exit(1),
        do_step(1),
        get_real(1),
        instantiate(0, false),
        get_state(1, 2),
        vec![15, 0, 1, 2, 1, 1],
        vec![6, 1, 1],
        vec![18, 1, 1, 2, 0, 1, 1, 1, 1, 1],
        vec![19, 1, 1, 2, 1, 1],
        vec![20, 0, 1, 1, 1, 1, 1, 2],
        vec![21],
    ] {
        plant.extend(part);
    }
    vec![careful, plant, vec![12, 0, 0], vec![0, 0, 0, 0, 0, 0, 0]]
}
