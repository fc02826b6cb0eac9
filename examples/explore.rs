use tworotor::core::{controller::Gains, cra, plant::RigParams, sim::*, metrics, estimator::*};
fn main() {
    let rig = RigParams::default();
    for g in [Gains::PAPER_HARDWARE, Gains::PAPER_CRA_PRINTED] {
        let a = cra::analyze(&rig, &g);
        println!("{:?}\n alphas {:?} tau {} poles {:?}\n ipd {:?}\n fig4 {:?}", g, a.alphas, a.tau, a.poles, a.ipd.map(|m| m.overshoot_pct), a.fig4.map(|m| m.overshoot_pct));
    }
    for a1 in [2.0, 2.6, 3.0] {
        let d = cra::design(&rig, a1, cra::Mode::Ratios).unwrap();
        println!("alpha1 {a1}: {:?} tau {} alphas {:?} ipd os {:?} fig4 os {:?} ts {:?}", d.analysis.gains, d.analysis.tau, d.analysis.alphas, d.analysis.ipd.map(|m| m.overshoot_pct), d.analysis.fig4.map(|m| m.overshoot_pct), d.analysis.fig4.map(|m| m.settling_time));
    }
    let cfg = SimConfig::default();
    let s = simulate(&cfg).unwrap();
    let m = scenario_metrics(&cfg.scenario, &s);
    for x in &m { println!("{:?}", x); }
    let umax = s.iter().map(|x| x.u.abs()).fold(0.0, f64::max);
    println!("max |u| {umax}");
    for kind in FilterKind::ALL {
        let mut c = SimConfig::default();
        c.scenario = tworotor::core::scenario::Scenario::parse("handshake", 1).unwrap();
        c.law.filter = FilterConfig::default_for(kind);
        let s = simulate(&c).unwrap();
        let e: Vec<f64> = s.iter().map(|x| x.theta_hat).collect();
        let t: Vec<f64> = s.iter().map(|x| x.theta_true).collect();
        println!("{kind:?} P {} n {}", metrics::performance_index(&e, &t), s.len());
    }
}
