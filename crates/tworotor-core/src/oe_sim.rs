//! The simulator the output-error fit runs: the plant of `plant.rs` driven by a flight's
//! recorded PWM pair, over windows of the flight, each from its own initial angle and rate.
//!
//! Only the thrust difference moves the bar, so the state is [theta, omega, q] with
//! q = (l/J)(T_R - T_L) the rotors' torque (deg/s^2): q' = -p q + (gain/2)(e_R - e_L), e the
//! effective PWM of [`RigParams::effective_pwm`] of the command `delay` periods back, and
//! theta'' = [`RigParams::bar_accel`]. q is linear with the input held over each period, so it
//! is exact (the exponential within the period); theta and omega are integrated by RK4 on
//! sub-steps of at most [`MAX_SUBSTEP`] with q exact at every stage. The plant's own stepping
//! (exact ZOH, or RK4 on 1 ms) agrees to 1e-4 deg over a window (the test below), far inside
//! the encoder's resolution; the fit's coarser step is what makes it fast.
//!
//! q starts at 0 at a flight's first row (equal thrusts: a flight starts from rest or from
//! disarmed, where both motors have the same PWM), and the motors see u_nom before the first
//! command arrives through the delay, as in [`crate::plant::Plant`].

use super::flight::Flight;
use super::plant::{BarTerms, RigParams};

/// Longest RK4 sub-step (s).
pub const MAX_SUBSTEP: f64 = 0.0085;

/// Rows [k0, k1) of flight `flight`, simulated from their own initial state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Window {
    /// Index of the flight.
    pub flight: usize,
    /// First row.
    pub k0: usize,
    /// One past the last row.
    pub k1: usize,
}

impl Window {
    /// Rows in the window.
    pub fn len(&self) -> usize {
        self.k1 - self.k0
    }

    /// No rows.
    pub fn is_empty(&self) -> bool {
        self.k1 == self.k0
    }
}

/// Cuts each flight into windows of about `rows` rows (a last short piece joins the window
/// before it).
pub fn windows(flights: &[Flight], rows: usize) -> Vec<Window> {
    let rows = rows.max(8);
    let mut out = Vec::new();
    for (i, f) in flights.iter().enumerate() {
        let n = f.len();
        let mut k0 = 0;
        while k0 < n {
            let mut k1 = (k0 + rows).min(n);
            if n - k1 < rows / 2 {
                k1 = n;
            }
            out.push(Window { flight: i, k0, k1 });
            k0 = k1;
        }
    }
    out
}

/// The torque of a flight under one parameter set, at each period start.
#[derive(Debug, Clone, Default)]
pub struct Drive {
    /// (gain/2)(e_R - e_L) / p: the torque each period's input tends to (deg/s^2).
    pub q_ss: Vec<f64>,
    /// The torque at each period start (deg/s^2).
    pub q: Vec<f64>,
}

/// The simulator over a set of flights sampled at `ts`.
#[derive(Debug, Clone)]
pub struct Sim<'a> {
    flights: &'a [Flight],
    ts: f64,
    substeps: usize,
}

impl<'a> Sim<'a> {
    /// A simulator of `flights` at period `ts`.
    pub fn new(flights: &'a [Flight], ts: f64) -> Self {
        Sim {
            flights,
            ts,
            substeps: (ts / MAX_SUBSTEP).ceil().max(1.0) as usize,
        }
    }

    /// The flights.
    pub fn flights(&self) -> &'a [Flight] {
        self.flights
    }

    /// The torque that flight `f`'s recorded commands make under `p`.
    pub fn drive(&self, p: &RigParams, f: usize) -> Drive {
        let fl = &self.flights[f];
        let n = fl.len();
        let pole = p.motor_pole();
        let g = p.loop_gain() / 2.0 / pole;
        let phi = (-pole * self.ts).exp();
        let d = p.delay as usize;
        let mut q_ss = Vec::with_capacity(n);
        let mut q = Vec::with_capacity(n);
        let mut qk = 0.0;
        for k in 0..n {
            let (ur, ul) = if k >= d {
                (fl.u_r[k - d], fl.u_l[k - d])
            } else {
                (p.u_nom, p.u_nom)
            };
            let ss = g * (p.effective_pwm(ur) - p.effective_pwm(ul));
            q_ss.push(ss);
            q.push(qk);
            qk = ss + (qk - ss) * phi;
        }
        Drive { q_ss, q }
    }

    /// Simulates window `w` from angle and rate `x0` under `p` with the flight's `drive`: the
    /// angle at each row into `theta`, and the rate into `omega` when given (both `w.len()`).
    pub fn window(
        &self,
        p: &RigParams,
        drive: &Drive,
        w: &Window,
        x0: [f64; 2],
        theta: &mut [f64],
        mut omega: Option<&mut [f64]>,
    ) {
        let pole = p.motor_pole();
        let h = self.ts / self.substeps as f64;
        let r = (-pole * h / 2.0).exp();
        let (mut th, mut om) = (x0[0], x0[1]);
        let bar = BarTerms::of(p);
        let f = |th: f64, om: f64, q: f64| (om, bar.accel(th, om, q));
        for k in w.k0..w.k1 {
            let i = k - w.k0;
            theta[i] = th;
            if let Some(o) = omega.as_deref_mut() {
                o[i] = om;
            }
            let qss = drive.q_ss[k];
            let mut dq = drive.q[k] - qss;
            for _ in 0..self.substeps {
                let q1 = qss + dq;
                let q2 = qss + dq * r;
                let q4 = qss + dq * r * r;
                let k1 = f(th, om, q1);
                let k2 = f(th + h / 2.0 * k1.0, om + h / 2.0 * k1.1, q2);
                let k3 = f(th + h / 2.0 * k2.0, om + h / 2.0 * k2.1, q2);
                let k4 = f(th + h * k3.0, om + h * k3.1, q4);
                th += h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
                om += h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
                dq *= r * r;
            }
            if !(th.is_finite() && om.is_finite()) {
                // A diverging candidate: the fit sees a huge (finite) error and steps back.
                th = 1e6;
                om = 0.0;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::Plant;

    #[test]
    fn agrees_with_the_plant_with_every_effect_on() {
        let ts = 0.0243;
        let p = RigParams {
            viscous: 0.4,
            coulomb: 8.0,
            pendulum: 1.5,
            imbalance: 3.0,
            thrust_quadratic: 0.01,
            thrust_cubic: 0.002,
            dead_band: 0.5,
            delay: 2,
            ..RigParams::default()
        };
        let n = 400;
        let u: Vec<f64> = (0..n)
            .map(|k| 3.0 * (k as f64 * ts * 1.7).sin() + 2.0 * (k as f64 * ts * 0.4).cos())
            .collect();
        let mut plant = Plant::new(p, ts).expect("plant");
        plant.reset(2.0, -1.0);
        let mut truth = Vec::new();
        for &v in &u {
            truth.push(plant.state().theta);
            plant.step(50.0 + v, 50.0 - v);
        }
        let fl = vec![Flight {
            name: "x".into(),
            t: (0..n).map(|k| k as f64 * ts).collect(),
            theta: truth.clone(),
            y_g: vec![0.0; n],
            u_r: u.iter().map(|v| 50.0 + v).collect(),
            u_l: u.iter().map(|v| 50.0 - v).collect(),
            ..Default::default()
        }];
        let sim = Sim::new(&fl, ts);
        let d = sim.drive(&p, 0);
        let w = Window {
            flight: 0,
            k0: 0,
            k1: n,
        };
        let mut th = vec![0.0; n];
        sim.window(&p, &d, &w, [2.0, -1.0], &mut th, None);
        let worst = th
            .iter()
            .zip(&truth)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-4, "worst {worst} deg");
        let span = truth.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(span > 5.0, "the test must move the bar: {span}");
    }

    #[test]
    fn windows_cover_every_row_once() {
        let f = Flight {
            t: vec![0.0; 1030],
            ..Default::default()
        };
        let w = windows(&[f.clone(), f], 200);
        assert_eq!(w.iter().map(Window::len).sum::<usize>(), 2060);
        assert_eq!(w[4].k1, 1030);
        assert_eq!(w[5].flight, 1);
    }
}
