//! Cost of one fmi2DoStep through the C ABI (set inputs, step, get outputs), for the controller
//! and the plant. Run with `cargo bench -p tworotor-fmu --features fmi2 --bench dostep`.

use criterion::{Criterion, criterion_group, criterion_main};
use std::ffi::CString;
use std::hint::black_box;
use std::ptr::{null, null_mut};
use tworotor_fmu::fmi2::*;
use tworotor_fmu::vars::{Fmi, Kind, token};

fn instance(kind: Kind) -> fmi2Component {
    let name = CString::new("bench").expect("cstr");
    let guid = CString::new(token(kind, Fmi::V2)).expect("cstr");
    let cb = fmi2CallbackFunctions {
        logger: None,
        allocateMemory: None,
        freeMemory: None,
        stepFinished: None,
        componentEnvironment: null_mut(),
    };
    // SAFETY: valid arguments; the instance is initialized and lives for the benchmark.
    unsafe {
        let c = fmi2Instantiate(name.as_ptr(), 1, guid.as_ptr(), null(), &cb, 0, 0);
        fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0);
        fmi2EnterInitializationMode(c);
        fmi2ExitInitializationMode(c);
        c
    }
}

fn bench(c: &mut Criterion) {
    let ts = 0.0243;
    let ctl = instance(Kind::Controller);
    let mut k = 0u64;
    let ins = [1u32, 2, 3];
    let outs = [10u32, 11, 12, 13];
    let mut o = [0.0; 4];
    c.bench_function("fmi2DoStep/controller (set 3, step, get 4)", |b| {
        b.iter(|| {
            let v = [15.0, (k as f64 * 0.01).sin(), 0.5];
            // SAFETY: live instance, arrays of the given lengths.
            unsafe {
                fmi2SetReal(ctl, ins.as_ptr(), 3, v.as_ptr());
                fmi2DoStep(ctl, k as f64 * ts, ts, 1);
                fmi2GetReal(ctl, outs.as_ptr(), 4, o.as_mut_ptr());
            }
            k += 1;
            black_box(o[0])
        })
    });
    let plant = instance(Kind::Plant);
    let mut k = 0u64;
    let ins = [1u32, 2];
    let outs = [10u32, 11, 12, 13];
    c.bench_function("fmi2DoStep/plant (set 2, step, get 4)", |b| {
        b.iter(|| {
            let v = [50.0 + (k as f64 * 0.01).sin(), 50.0];
            // SAFETY: live instance, arrays of the given lengths.
            unsafe {
                fmi2SetReal(plant, ins.as_ptr(), 2, v.as_ptr());
                fmi2DoStep(plant, k as f64 * ts, ts, 1);
                fmi2GetReal(plant, outs.as_ptr(), 4, o.as_mut_ptr());
            }
            k += 1;
            black_box(o[0])
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
