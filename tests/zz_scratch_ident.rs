use tworotor::core::TS_PAPER;
use tworotor::core::ident::{IdentConfig, Record, identify};
use tworotor::core::plant::RigParams;
use tworotor::core::rng::Rng;
use tworotor::core::sensors::SensorParams;
use tworotor::core::sim::SimRig;
#[test]
fn scan() {
    let d = RigParams::default();
    let rig = RigParams {
        a: 1.3 * d.a,
        b: 0.8 * d.b,
        ..d
    };
    for keep in [41usize, 10, 3] {
        for (step, dur) in [(4.0, 2.0), (9.0, 1.5), (13.0, 1.2)] {
            let mut worst = 0.0f64;
            let mut maxth = 0.0f64;
            let mut sum2 = 0.0;
            let mut se = 0.0;
            let m = 20;
            for seed in 0..m {
                let mut sim = SimRig::new(rig, SensorParams::default(), TS_PAPER, seed).unwrap();
                let th0 = Rng::new(seed).range(-5.0, 5.0);
                sim.plant.reset(th0, 0.0);
                let n = ((1.0 + dur) / TS_PAPER).round() as usize;
                let mut r = Record::default();
                for k in 0..n {
                    let t = k as f64 * TS_PAPER;
                    let rd = sim.read();
                    let u = if t >= 1.0 - 1e-9 { 50.0 + step } else { 50.0 };
                    r.t.push(t);
                    r.pwm_r.push(u);
                    r.pwm_l.push(50.0);
                    r.theta.push(rd.theta_enc);
                    maxth = maxth.max(rd.theta_enc.abs());
                    sim.apply(u, 50.0);
                }
                let cut = 41 - keep.min(41);
                for v in [&mut r.t, &mut r.pwm_r, &mut r.pwm_l, &mut r.theta] {
                    v.drain(..cut);
                }
                let f = identify(&r, &IdentConfig::default()).unwrap();
                let e = f.a / rig.a - 1.0;
                worst = worst.max(e.abs());
                sum2 += e * e;
                se += f.se_a / rig.a;
            }
            eprintln!(
                "keep {keep} step {step} dur {dur}: a rms err {:.3} %, worst {:.3} %, mean se {:.3} %, max theta {maxth:.1}",
                100.0 * (sum2 / m as f64).sqrt(),
                100.0 * worst,
                100.0 * se / m as f64
            );
        }
    }
}
