//! Core API tests against independent results: analytic responses, a structured-doubling
//! Riccati solver written here, partial fractions, and statistics of the noise.

use nalgebra::{Complex, DMatrix};
use tworotor_core::control::LawConfig;
use tworotor_core::controller::{ControllerConfig, Gains, Limits, Structure};
use tworotor_core::cra::{self, Mode};
use tworotor_core::estimator::{Estimator, Filter, FilterConfig, FilterKind};
use tworotor_core::linalg::roots;
use tworotor_core::metrics::performance_index;
use tworotor_core::plant::{Plant, RigParams};
use tworotor_core::scenario::Scenario;
use tworotor_core::sensors::{SensorParams, Sensors};
use tworotor_core::sim::{SimConfig, simulate};

const TS: f64 = 0.0243;

/// Steady-state a-priori covariance of the filter Riccati equation by the structured doubling
/// algorithm (dual of the control DARE with A = F', B = H'), independent of the filters' own
/// recursion.
fn dare_filter(
    f: &DMatrix<f64>,
    h: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> DMatrix<f64> {
    let n = f.nrows();
    let i = DMatrix::<f64>::identity(n, n);
    let mut a = f.transpose();
    let rinv = r.clone().try_inverse().expect("R invertible");
    let mut g = h.transpose() * rinv * h;
    let mut x = q.clone();
    for _ in 0..60 {
        let w = (&i + &g * &x).try_inverse().expect("I + G H invertible");
        let a_next = &a * &w * &a;
        let g_next = &g + &a * &w * &g * a.transpose();
        let x_next = &x + a.transpose() * &x * &w * &a;
        a = a_next;
        g = g_next;
        x = x_next;
    }
    x
}

fn kalman_gain(m: &DMatrix<f64>, h: &DMatrix<f64>, r: &DMatrix<f64>) -> DMatrix<f64> {
    let s = h * m * h.transpose() + r;
    m * h.transpose() * s.try_inverse().expect("S invertible")
}

fn build(kind: FilterKind) -> Filter {
    FilterConfig::default_for(kind).build(TS).expect("filter")
}

#[test]
fn discretized_plant_matches_the_analytic_step_response_of_eq4() {
    let rig = RigParams::default();
    let k = rig.loop_gain();
    let p = rig.motor_pole();
    let mut plant = Plant::new(rig, TS).expect("plant");
    let du = 2.0;
    for n in 1..=200 {
        plant.step(rig.u_nom + du, rig.u_nom - du);
        let t = n as f64 * TS;
        // Inverse Laplace of K du / (s^3 (s + p)).
        let want = k * du * (t * t / (2.0 * p) - t / (p * p) + (1.0 - (-p * t).exp()) / p.powi(3));
        let got = plant.state().theta;
        assert!(
            (got - want).abs() <= 1e-9 * want.abs().max(1.0),
            "t = {t}: {got} vs {want}"
        );
    }
}

#[test]
fn kalman_filter_gain_converges_to_the_riccati_solution() {
    let mut f = build(FilterKind::Kf);
    for k in 0..5000 {
        f.update((k as f64).sin(), 0.5);
    }
    let Filter::Kalman(kf) = &f else {
        panic!("not a Kalman filter")
    };
    let q = 50_000.0;
    let fm = DMatrix::from_row_slice(2, 2, &[1.0, TS, 0.0, 1.0]);
    let hm = DMatrix::<f64>::identity(2, 2);
    let qd = DMatrix::from_row_slice(
        2,
        2,
        &[
            q * TS.powi(3) / 3.0,
            q * TS * TS / 2.0,
            q * TS * TS / 2.0,
            q * TS,
        ],
    );
    let r = DMatrix::from_row_slice(2, 2, &[3.42, 0.0, 0.0, 1.22]);
    let kss = kalman_gain(&dare_filter(&fm, &hm, &qd, &r), &hm, &r);
    let got = kf.gain();
    for i in 0..2 {
        for j in 0..2 {
            let (a, b) = (got[i][j], kss[(i, j)]);
            assert!(
                (a - b).abs() < 1e-9 * (1.0 + b.abs()),
                "K[{i}][{j}] {a} vs {b}"
            );
        }
    }
}

#[test]
fn bias_filter_gain_converges_to_the_riccati_solution() {
    let mut f = build(FilterKind::Bkf);
    for _ in 0..200_000 {
        f.update(0.0, 0.0);
    }
    let Filter::Bias(bkf) = &f else {
        panic!("not the bias filter")
    };
    let (r_a, r_g) = (3.42, 1.22);
    let q_bias = r_g / 100.0;
    let fm = DMatrix::from_row_slice(2, 2, &[1.0, -TS, 0.0, 1.0]);
    let hm = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
    let qd = DMatrix::from_row_slice(2, 2, &[r_g * TS * TS, 0.0, 0.0, q_bias * TS]);
    let r = DMatrix::from_row_slice(1, 1, &[r_a]);
    let kss = kalman_gain(&dare_filter(&fm, &hm, &qd, &r), &hm, &r);
    let got = bkf.gain();
    for i in 0..2 {
        let b = kss[(i, 0)];
        assert!(
            (got[i] - b).abs() < 1e-7 * b.abs(),
            "K[{i}] {} vs {b}",
            got[i]
        );
    }
}

#[test]
fn indirect_kalman_gain_is_the_scalar_riccati_solution() {
    let Filter::Fusion(ikf) = build(FilterKind::Ikf) else {
        panic!("not a fusion filter")
    };
    let one = DMatrix::from_element(1, 1, 1.0);
    let qd = DMatrix::from_element(1, 1, 1.22 * TS * TS);
    let r = DMatrix::from_element(1, 1, 3.42);
    let k = kalman_gain(&dare_filter(&one, &one, &qd, &r), &one, &r)[(0, 0)];
    assert!((ikf.gain() - k).abs() < 1e-12, "{} vs {k}", ikf.gain());
    // And its behaviour: a unit jump of y_a moves the estimate by K.
    let mut f = build(FilterKind::Ikf);
    let e = f.update(1.0, 0.0);
    assert!((e.theta - k).abs() < 1e-15);
}

#[test]
fn complementary_filter_frequency_response_is_a_c_over_s_plus_a_c() {
    // Drive y_a with a sinusoid (y_g = 0) and fit the steady-state output's amplitude and phase.
    let a_c = 5.3;
    for &w in &[0.5, 2.0, 5.3, 10.0, 20.0] {
        let mut f = build(FilterKind::Cf);
        let n_settle = 2000;
        let n = 20_000;
        let (mut sc, mut ss) = (0.0, 0.0);
        for k in 0..n_settle + n {
            let t = k as f64 * TS;
            let e = f.update((w * t).sin(), 0.0);
            if k >= n_settle {
                sc += e.theta * (w * t).cos();
                ss += e.theta * (w * t).sin();
            }
        }
        let got = Complex::new(ss, sc) * (2.0 / n as f64);
        let want = Complex::new(a_c, 0.0) / Complex::new(a_c, w);
        // The discrete filter equals the continuous one up to O(w Ts) (phase) and O((a_c Ts)^2).
        let tol = 0.01 + 0.6 * w * TS;
        assert!(
            (got.norm() - want.norm()).abs() < 0.01,
            "w = {w}: |H| {} vs {}",
            got.norm(),
            want.norm()
        );
        assert!((got - want).norm() < tol, "w = {w}: H {got} vs {want}");
    }
}

#[test]
fn cra_gains_reproduce_the_requested_ratios() {
    let rig = RigParams::default();
    let (j, a, k) = (rig.j, rig.a, 2.0 * rig.l * rig.b);
    for &alpha1 in &[1.8, 2.2, 2.6, 3.0, 3.8] {
        for mode in [Mode::Ratios, Mode::Tau(1.2)] {
            let d = cra::design(&rig, alpha1, mode).expect("design");
            let g = d.analysis.gains;
            // P(s) = J s^4 + a s^3 + K b2 s^2 + K b1 s + K b0, written out by hand.
            let p = [k * g.ki, k * g.kp, k * g.kd, a, j];
            let al: Vec<f64> = (1..4)
                .map(|i| p[i] * p[i] / (p[i - 1] * p[i + 1]))
                .collect();
            let s2 = 0.5f64.sqrt();
            assert!((al[0] - alpha1).abs() < 1e-9, "{mode:?} alpha1 {}", al[0]);
            assert!(
                (al[1] - alpha1 * (1.0 + s2) / 2.0).abs() < 1e-9,
                "{mode:?} alpha2"
            );
            match mode {
                Mode::Ratios => assert!((al[2] - alpha1).abs() < 1e-9, "alpha3 {}", al[2]),
                Mode::Tau(tau) => assert!((p[1] / p[0] - tau).abs() < 1e-9, "tau"),
            }
            assert!((d.analysis.tau - p[1] / p[0]).abs() < 1e-12);
        }
    }
}

/// Unit step response of a0/P(s) (all-pole, monic P) by partial fractions at the roots:
/// y(t) = 1 + sum_i a0 / (p_i P'(p_i)) e^{p_i t}. Returns the residues and poles.
fn allpole_residues(poly: &[f64]) -> Vec<(Complex<f64>, Complex<f64>)> {
    let n = poly.len() - 1;
    let dp: Vec<f64> = (1..=n).map(|i| i as f64 * poly[i]).collect();
    roots(poly)
        .into_iter()
        .map(|p| {
            let dpp = dp
                .iter()
                .rev()
                .fold(Complex::new(0.0, 0.0), |acc, &c| acc * p + c);
            (Complex::new(poly[0], 0.0) / (p * dpp), p)
        })
        .collect()
}

fn allpole_step(res: &[(Complex<f64>, Complex<f64>)], t: f64) -> f64 {
    1.0 + res.iter().map(|(r, p)| (r * (p * t).exp()).re).sum::<f64>()
}

#[test]
fn predicted_overshoot_matches_partial_fractions() {
    let rig = RigParams::default();
    for &alpha1 in &[1.5, 1.6, 1.7, 2.0, 2.6, 3.5] {
        let d = cra::design(&rig, alpha1, Mode::Ratios).expect("design");
        let poly = &d.analysis.poly;
        // Routh-Hurwitz for a monic quartic a0 + a1 s + a2 s^2 + a3 s^3 + s^4.
        let [a0, a1, a2, a3, _] = [poly[0], poly[1], poly[2], poly[3], poly[4]];
        let routh = a0 > 0.0 && a3 * a2 > a1 && a3 * a2 * a1 > a1 * a1 + a3 * a3 * a0;
        assert_eq!(d.analysis.stable, routh, "alpha1 {alpha1}");
        let Some(m) = d.analysis.i_pd else {
            assert!(!routh);
            continue;
        };
        let res = allpole_residues(poly);
        let peak = (1..200_000)
            .map(|k| allpole_step(&res, k as f64 * 1e-4))
            .fold(f64::NEG_INFINITY, f64::max);
        let os = ((peak - 1.0) * 100.0).max(0.0);
        assert!(
            (m.overshoot_pct - os).abs() < 0.05,
            "alpha1 {alpha1}: {} vs {os}",
            m.overshoot_pct
        );
    }
}

#[test]
fn closed_loop_poles_from_simulation_match_the_characteristic_roots() {
    // A noise-free run at Ts = 1 ms with a fast complementary filter: the simulated step response
    // obeys a linear recurrence whose roots (fitted by least squares on every 20th sample) are
    // the closed-loop poles.
    let ts = 1e-3;
    let stride = 20;
    for (gains, structure) in [
        (Gains::PAPER_HARDWARE, Structure::PiD),
        (Gains::PAPER_CRA_PRINTED, Structure::IPd),
    ] {
        let mut filter = FilterConfig::default_for(FilterKind::Cf);
        filter.params.a_c = 1000.0;
        let cfg = SimConfig {
            sensors: SensorParams::ideal(),
            law: LawConfig {
                filter,
                controller: ControllerConfig {
                    gains,
                    structure,
                    limits: Limits::default(),
                },
                ts,
            },
            scenario: Scenario::Step {
                amplitude: 1.0,
                t_step: 0.0,
            },
            duration: Some(8.0),
            ..Default::default()
        };
        let s = simulate(&cfg).expect("sim");
        let y: Vec<f64> = s
            .iter()
            .step_by(stride)
            .skip(2)
            .map(|x| x.theta_true - 1.0)
            .collect();
        let order = 5;
        let rows = y.len() - order;
        let a = DMatrix::from_fn(rows, order, |i, j| y[i + order - 1 - j]);
        let b = DMatrix::from_fn(rows, 1, |i, _| y[i + order]);
        let c = a.svd(true, true).solve(&b, 1e-14).expect("least squares");
        // z^5 - c1 z^4 - ... - c5 = 0, ascending coefficients.
        let mut p = vec![0.0; order + 1];
        p[order] = 1.0;
        for j in 0..order {
            p[order - 1 - j] = -c[(j, 0)];
        }
        let h = stride as f64 * ts;
        let sim_poles: Vec<Complex<f64>> = roots(&p)
            .into_iter()
            .filter(|z| z.norm() > 1e-3)
            .map(|z| z.ln() / h)
            .collect();
        let want = cra::analyze(&RigParams::default(), &gains).poles;
        for w in want {
            let w = Complex::new(w[0], w[1]);
            let d = sim_poles
                .iter()
                .map(|z| (z - w).norm())
                .fold(f64::INFINITY, f64::min);
            assert!(
                d < 0.03 * w.norm(),
                "{structure:?}: pole {w} not in {sim_poles:?}"
            );
        }
    }
}

#[test]
fn p_on_noise_only_data_matches_its_expected_value() {
    // theta = 0: the complementary and indirect filters' error is the AR(1) process
    // e_k = phi e_{k-1} + phi Ts v_g + (1 - phi) v_a, whose variance is
    // (phi^2 Ts^2 R_g + (1 - phi)^2 R_a) / (1 - phi^2). E[P] = N times that.
    let (r_a, r_g) = (3.42, 1.22);
    for (kind, n) in [(FilterKind::Cf, 200_000), (FilterKind::Ikf, 1_000_000)] {
        let mut f = build(kind);
        let Filter::Fusion(fu) = &f else {
            panic!("fusion")
        };
        let phi = 1.0 - fu.gain();
        let p_sensors = SensorParams {
            encoder_counts: 0,
            ..Default::default()
        };
        let mut sensors = Sensors::new(p_sensors, 11).expect("sensors");
        let st = Default::default();
        let est: Vec<f64> = (0..n)
            .map(|_| {
                let r = sensors.sample(&st, TS);
                f.update(r.y_a, r.y_g).theta
            })
            .collect();
        let p = performance_index(&est, &vec![0.0; n]);
        let var = (phi * phi * TS * TS * r_g + (1.0 - phi).powi(2) * r_a) / (1.0 - phi * phi);
        let expect = n as f64 * var;
        assert!(
            (p / expect - 1.0).abs() < 0.05,
            "{kind:?}: P {p} vs E[P] {expect}"
        );
    }
}

#[test]
fn simulation_is_deterministic_per_seed() {
    let cfg = SimConfig::default();
    let a = simulate(&cfg).expect("sim");
    let b = simulate(&cfg).expect("sim");
    assert_eq!(a, b);
    let c = simulate(&SimConfig { seed: 2, ..cfg }).expect("sim");
    assert_ne!(a, c);
}

#[test]
fn fig4_overshoots_where_i_pd_does_not() {
    // The zero at -b0/b1 of the Fig. 4 structure: with the CRA gains for alpha1 = 2.6, the
    // simulated noise-free loop overshoots far more in Fig. 4 than in I-PD, as the continuous
    // analysis predicts.
    let rig = RigParams::default();
    let d = cra::design(&rig, 2.6, Mode::Ratios).expect("design");
    let run = |structure| {
        let cfg = SimConfig {
            sensors: SensorParams::ideal(),
            law: LawConfig {
                controller: ControllerConfig {
                    gains: d.analysis.gains,
                    structure,
                    limits: Limits::default(),
                },
                ..Default::default()
            },
            scenario: Scenario::Step {
                amplitude: 10.0,
                t_step: 1.0,
            },
            duration: Some(15.0),
            ..Default::default()
        };
        let s = simulate(&cfg).expect("sim");
        let peak = s
            .iter()
            .map(|x| x.theta_true)
            .fold(f64::NEG_INFINITY, f64::max);
        (peak - 10.0) / 10.0 * 100.0
    };
    let (os_fig4, os_ipd) = (run(Structure::PiD), run(Structure::IPd));
    let pred = d.analysis.pi_d.expect("stable").overshoot_pct;
    assert!(
        os_fig4 > 25.0 && os_ipd < 8.0,
        "fig4 {os_fig4} ipd {os_ipd}"
    );
    // The filter and Ts add some overshoot beyond the continuous prediction, but not double.
    assert!(
        os_fig4 > 0.8 * pred && os_fig4 < 1.6 * pred,
        "{os_fig4} vs predicted {pred}"
    );
}

#[test]
fn switching_filters_mid_flight_does_not_bump_the_command() {
    let cfg = LawConfig::default();
    let mut law = tworotor_core::control::ControlLaw::new(cfg).expect("law");
    let mut rig =
        tworotor_core::sim::SimulatedRig::new(RigParams::default(), SensorParams::ideal(), TS, 1)
            .expect("rig");
    let mut last_u = 0.0;
    for k in 0..2000 {
        if k == 300 || k == 900 || k == 1500 {
            let kind = [FilterKind::Kf, FilterKind::Bkf, FilterKind::Ikf][k / 600];
            let before = law.filter().estimate().theta;
            law.set_filter(FilterConfig::default_for(kind))
                .expect("switch");
            assert_eq!(law.filter().estimate().theta, before);
        }
        let r = rig.read();
        let o = law.step(if k > 100 { 10.0 } else { 0.0 }, r.y_a, r.y_g);
        if k > 110 {
            assert!(
                (o.out.u - last_u).abs() < 1.0,
                "k = {k}: u jumped {last_u} -> {}",
                o.out.u
            );
        }
        last_u = o.out.u;
        rig.apply(o.out.u_r, o.out.u_l);
    }
}
