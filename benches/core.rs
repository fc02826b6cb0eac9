//! Criterion benchmarks of the per-sample costs: one update of each estimator, one controller
//! step, one closed-loop simulation step (plant, noisy sensors, estimator, controller).

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use tworotor_core::control::{ControlLaw, LawConfig};
use tworotor_core::controller::Controller;
use tworotor_core::estimator::{Estimator, FilterConfig, FilterKind};
use tworotor_core::plant::RigParams;
use tworotor_core::sensors::SensorParams;
use tworotor_core::sim::SimulatedRig;

fn estimators(c: &mut Criterion) {
    // Pre-generated inputs so that the benchmark measures the filter, not the generator.
    let ya: Vec<f64> = (0..1024).map(|k| (k as f64 * 0.01).sin() * 10.0).collect();
    let yg: Vec<f64> = (0..1024).map(|k| (k as f64 * 0.01).cos() * 4.0).collect();
    for kind in FilterKind::ALL {
        let mut f = FilterConfig::default_for(kind)
            .build(0.0243)
            .expect("filter");
        let mut i = 0usize;
        c.bench_function(&format!("estimator_update/{}", kind.name()), |b| {
            b.iter(|| {
                i = (i + 1) & 1023;
                black_box(f.update(black_box(ya[i]), black_box(yg[i])))
            })
        });
    }
}

fn controller(c: &mut Criterion) {
    let mut ctl = Controller::paper();
    let mut k = 0u32;
    c.bench_function("controller_step", |b| {
        b.iter(|| {
            k = k.wrapping_add(1);
            let e = (k & 15) as f64;
            black_box(ctl.step(black_box(10.0), black_box(e), black_box(0.5)))
        })
    });
}

fn closed_loop(c: &mut Criterion) {
    let cfg = LawConfig::default();
    let mut law = ControlLaw::new(cfg).expect("law");
    let mut rig =
        SimulatedRig::new(RigParams::default(), SensorParams::default(), cfg.ts, 1).expect("rig");
    c.bench_function("closed_loop_step", |b| {
        b.iter(|| {
            let r = rig.read();
            let o = law.step(black_box(15.0), r.y_a, r.y_g);
            rig.apply(o.out.u_r, o.out.u_l);
            black_box(o.out.u)
        })
    });
}

criterion_group!(benches, estimators, controller, closed_loop);
criterion_main!(benches);
