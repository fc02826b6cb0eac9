//! Output-error identification of the rig model from closed-loop flights: the parameters that
//! make the simulated encoder angle, driven by the recorded PWM pair, match the measured one,
//! over several flights at once.
//!
//! **Criterion.** The residual is simulated minus measured angle at every row (the encoder: far
//! more precise than the gyro, and free of its bias). The plant is a double integrator behind a
//! lag, so a free run over a whole flight would turn a tiny error of the imbalance into degrees
//! of drift and make the criterion a narrow valley; each flight is therefore cut into windows
//! of `window_s` (5 s by default) and every window is simulated from its own initial angle and
//! rate, two nuisance parameters per window fitted with the rest (multiple shooting). Inside a
//! window it is a pure simulation error.
//!
//! **Optimiser.** rmpfit (the MINPACK Levenberg-Marquardt of CMPFIT, with bounds on every
//! parameter); the Jacobian is ours, by forward differences, so that a window's nuisance column
//! costs one window's simulation and not the whole data set's.
//!
//! **Procedure** (each step in [`Identification::log`]):
//! 1. u_nom is the median of (u_R + u_L)/2 of the flights; the thrust curve's quadratic term is
//!    left out when the commands are symmetric about it (it cancels exactly in T_R - T_L).
//! 2. Starts: a 3 x 3 grid of gain and motor pole around the start model; the two best by the
//!    criterion are refined with the linear terms (gain, pole, viscous, pendulum, imbalance),
//!    and the best result goes on.
//! 3. Every candidate effect is freed and fitted at delay 0 (the torque terms first, then the
//!    input terms: thrust curve and dead band), then at delays 1, 2, ..
//!    `max_delay` periods (each warm-started from the last) while the error falls.
//! 4. One at a time, the effect whose estimate is least distinguishable from zero
//!    (|value| < `significance` x its standard error, or on its zero bound) is dropped and the
//!    rest refitted.
//! 5. With validation flights, each remaining effect (and a non-zero delay) is dropped if the
//!    model without it, refitted, predicts the validation flights no worse.
//! 6. The gyro bias is the mean of y_g minus the simulated rate, dropped like the others.
//!
//! **Standard errors** are the Newey-West (Bartlett) sandwich on the Jacobian with the window
//! nuisance parameters projected out: the residuals of an output-error fit are correlated in
//! time (a still bar reads one encoder count for seconds), and the white-noise formula
//! s^2 (J'J)^-1 would claim several times the precision the data have. The lag window is twice
//! the lag at which the residuals' autocorrelation falls below 0.1.

use super::flight::{self, Flight, FlightError};
use super::oe_sim::{Drive, Sim, Window, windows};
use super::plant::RigParams;
use super::rig_model::{self, RigModel};
use super::spread::{self, Spread};
use nalgebra::DMatrix;
use rmpfit::{MPConfig, MPError, MPFitter, MPMaxFev, MPPar, MPResult, MPSide};

/// The parameters the fit can vary, by their names in the model file: the linear part first,
/// then the effects.
pub const FITTED: [&str; 9] = [
    "gain",
    "motor_pole",
    "viscous",
    "pendulum",
    "imbalance",
    "coulomb",
    "thrust_quadratic",
    "thrust_cubic",
    "dead_band",
];
/// gain and motor_pole: always fitted.
const ALWAYS: usize = 2;
/// The terms fitted from the first start on (gain .. imbalance).
const BASE: usize = 5;
const G: usize = FITTED.len();
/// Starts refined from the grid's best (the rest only evaluated).
const REFINED: usize = 2;

/// How to identify.
#[derive(Debug, Clone)]
pub struct FitOptions {
    /// Start values, and the given J, l, saturation and PWM range.
    pub start: RigModel,
    /// Window length (s).
    pub window_s: f64,
    /// Largest input delay tried (periods).
    pub max_delay: u32,
    /// An effect is kept only if |value| >= significance x its standard error.
    pub significance: f64,
    /// Effects to try (names from [`FITTED`] after the first two, plus "delay" and
    /// "gyro_bias"); the others stay at the start model's value.
    pub effects: Vec<String>,
    /// How the windows' simulations spread over threads ([`spread::serial`] by default; the
    /// CLI and the Python module pass `tworotor_io::threads::spread`). The result does not
    /// depend on it.
    pub spread: Spread,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            start: RigModel::default(),
            window_s: 5.0,
            max_delay: 3,
            significance: 2.0,
            effects: FITTED[ALWAYS..]
                .iter()
                .map(|s| s.to_string())
                .chain(["delay".to_string(), "gyro_bias".to_string()])
                .collect(),
            spread: spread::serial,
        }
    }
}

/// What the fit made of a parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ParamStatus {
    /// Estimated, and supported by the data.
    Identified,
    /// Tried and dropped (the reason says why); its value is 0.
    Dropped,
    /// The data cannot show it; its value is 0 (or the start model's).
    NotIdentifiable,
    /// Not fitted: taken from the start model.
    Given,
}

/// One parameter of the identified model.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ParamEstimate {
    /// Name in the model file.
    pub name: &'static str,
    /// Value in the model.
    pub value: f64,
    /// Standard error (for identified parameters).
    pub se: Option<f64>,
    /// Its unit.
    pub unit: &'static str,
    /// What the fit made of it.
    pub status: ParamStatus,
    /// Why, in words (the estimate it had when dropped, the test it failed).
    pub reason: String,
}

/// A correlation between two identified parameters' estimates.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Correlation {
    /// First parameter.
    pub a: &'static str,
    /// Second parameter.
    pub b: &'static str,
    /// Correlation coefficient.
    pub r: f64,
}

/// Whether a flight was fitted or held out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FlightRole {
    /// Used in the fit.
    Fit,
    /// Held out (`--validate`).
    Validate,
}

/// How well a model reproduces a flight's encoder angle (window by window, each window from its
/// own fitted initial angle and rate).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FlightFit {
    /// The flight.
    pub name: String,
    /// Fitted or held out.
    pub role: FlightRole,
    /// Rows.
    pub n: usize,
    /// RMS of simulated minus measured theta, identified model (deg).
    pub rms: f64,
    /// Percent of the variance of theta the identified model explains.
    pub explained_pct: f64,
    /// The same for the start model (Table 2 by default).
    pub rms_start: f64,
    /// The same for the start model.
    pub explained_start_pct: f64,
}

/// Measured and simulated angle of one flight (for the report and Python).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Trace {
    /// The flight.
    pub name: String,
    /// Fitted or held out.
    pub role: FlightRole,
    /// Time (s).
    pub t: Vec<f64>,
    /// Measured encoder angle (deg).
    pub theta: Vec<f64>,
    /// The identified model's angle (deg).
    pub fitted: Vec<f64>,
    /// The start model's angle (deg).
    pub start: Vec<f64>,
    /// First row of each window (where the simulation restarts).
    pub window_starts: Vec<usize>,
}

/// One start of the multi-start.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Start {
    /// Start gain.
    pub gain: f64,
    /// Start motor pole.
    pub motor_pole: f64,
    /// RMS of the criterion at the start (deg).
    pub rms: f64,
    /// Where the refinement ended (gain, motor_pole, RMS), for the refined starts.
    pub refined: Option<[f64; 3]>,
}

/// The error for one candidate delay.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DelayFit {
    /// Delay (periods).
    pub delay: u32,
    /// RMS of the fit with every candidate effect (deg).
    pub rms: f64,
}

/// The result of [`identify`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Identification {
    /// The identified model (what `--out` writes).
    pub model: RigModel,
    /// Every parameter of the model file with what the fit made of it.
    pub estimates: Vec<ParamEstimate>,
    /// Correlations of identified parameters with |r| >= 0.5, largest first.
    pub correlations: Vec<Correlation>,
    /// Per flight: the fit of both models.
    pub flights: Vec<FlightFit>,
    /// Per flight: the angle traces.
    pub traces: Vec<Trace>,
    /// The multi-start.
    pub starts: Vec<Start>,
    /// The delay scan.
    pub delays: Vec<DelayFit>,
    /// Each decision of the procedure, in order.
    pub log: Vec<String>,
    /// Window length (s) and count.
    pub window_s: f64,
    /// Number of windows over the fitted flights.
    pub windows: usize,
    /// Model simulations of a whole data set run (window simulations counted by rows).
    pub simulations: f64,
    /// The flights' sample period (s).
    pub ts: f64,
}

/// A fit that cannot be done: a bad flight, bad options, or an optimiser failure.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error("{0}")]
    Flight(#[from] FlightError),
    #[error("{0}")]
    Config(#[from] super::ConfigError),
    #[error("identify: {0}")]
    Options(String),
    #[error("the fit failed: {0}")]
    Optimiser(String),
}

/// Bounds and finite-difference scale of a fitted parameter.
#[derive(Debug, Clone, Copy)]
struct Bound {
    lo: f64,
    hi: f64,
    /// Typical size, for the difference step.
    scale: f64,
}

fn bound(name: &str, start: &RigModel, ts: f64) -> Bound {
    let b = |lo, hi, scale| Bound { lo, hi, scale };
    match name {
        "gain" => b(start.gain / 20.0, start.gain * 20.0, start.gain),
        "motor_pole" => b(0.2, 20.0 / ts, start.motor_pole),
        "viscous" => b(0.0, 20.0, 1.0),
        "pendulum" => b(-50.0, 50.0, 1.0),
        "imbalance" => b(-500.0, 500.0, 1.0),
        "coulomb" => b(0.0, 500.0, 1.0),
        "thrust_quadratic" => b(-0.1, 0.1, 0.01),
        "thrust_cubic" => b(-0.01, 0.01, 0.001),
        "dead_band" => b(0.0, 5.0, 0.1),
        _ => b(f64::NEG_INFINITY, f64::INFINITY, 1.0),
    }
}

fn get(m: &RigModel, name: &str) -> f64 {
    rig_model::spec(name).map_or(0.0, |s| (s.get)(m))
}

fn set(m: &mut RigModel, name: &str, v: f64) {
    if let Some(s) = rig_model::spec(name) {
        (s.set)(m, v);
    }
}

/// The least-squares problem over a set of windows: globals first, then (theta0, omega0) per
/// window.
struct Problem<'a> {
    sim: &'a Sim<'a>,
    wins: &'a [Window],
    offsets: Vec<usize>,
    m: usize,
    template: RigModel,
    bounds: [Bound; G],
    pars: Vec<MPPar>,
    cfg: MPConfig,
    /// Whole-data-set simulations so far (a window counts as its share of the rows).
    sims: f64,
    spread: Spread,
}

impl<'a> Problem<'a> {
    fn new(
        fx: &'a Fitter<'a>,
        template: RigModel,
        free: [bool; G],
        x: &[f64],
        max_iter: usize,
    ) -> Self {
        let (sim, wins, spread) = (&fx.sim, &fx.wins[..], fx.spread);
        let bounds: [Bound; G] = std::array::from_fn(|i| bound(FITTED[i], &fx.start, fx.ts));
        let mut offsets = Vec::with_capacity(wins.len());
        let mut m = 0;
        for w in wins {
            offsets.push(m);
            m += w.len();
        }
        let mut pars = Vec::with_capacity(x.len());
        for (i, b) in bounds.iter().enumerate() {
            let mut p = MPPar::new();
            p.fixed = !free[i];
            p.limited_low = b.lo.is_finite();
            p.limited_up = b.hi.is_finite();
            p.limit_low = b.lo;
            p.limit_up = b.hi;
            p.side = MPSide::User;
            pars.push(p);
        }
        for i in 0..wins.len() {
            let th0 = x[G + 2 * i];
            for (lo, hi) in [(th0 - 20.0, th0 + 20.0), (-2000.0, 2000.0)] {
                let mut p = MPPar::new();
                p.limited_low = true;
                p.limited_up = true;
                p.limit_low = lo;
                p.limit_up = hi;
                p.side = MPSide::User;
                pars.push(p);
            }
        }
        let cfg = MPConfig {
            ftol: 1e-9,
            xtol: 1e-9,
            max_iter,
            max_fev: MPMaxFev::Limited(20 * max_iter.max(1)),
            ..MPConfig::new()
        };
        Problem {
            sim,
            wins,
            offsets,
            m,
            template,
            bounds,
            pars,
            cfg,
            sims: 0.0,
            spread,
        }
    }

    fn rig(&self, x: &[f64]) -> RigParams {
        let mut m = self.template.clone();
        for (i, name) in FITTED.iter().enumerate() {
            set(&mut m, name, x[i]);
        }
        m.rig_params()
    }

    fn drives(&mut self, p: &RigParams) -> Vec<Drive> {
        (0..self.sim.flights().len())
            .map(|f| self.sim.drive(p, f))
            .collect()
    }

    /// Residuals of every window at `x` into `out`, the windows spread over the cores.
    fn residuals(&mut self, x: &[f64], out: &mut [f64]) {
        let p = self.rig(x);
        let drives = self.drives(&p);
        let lengths: Vec<usize> = self.wins.iter().map(Window::len).collect();
        let mut pieces = spread::split_lengths(out, &lengths);
        let (sim, wins) = (self.sim, self.wins);
        spread::each_mut(self.spread, &mut pieces, |i, o| {
            let w = &wins[i];
            let x0 = [x[G + 2 * i], x[G + 2 * i + 1]];
            window_residuals(sim, w, &p, &drives[w.flight], x0, o);
        });
        self.sims += 1.0;
    }

    fn step(&self, j: usize, v: f64) -> f64 {
        let (lo, hi, scale) = if j < G {
            let b = &self.bounds[j];
            (b.lo, b.hi, b.scale)
        } else {
            (self.pars[j].limit_low, self.pars[j].limit_up, 1.0)
        };
        let h = 1e-6 * v.abs().max(scale);
        if v + h > hi && v - h >= lo { -h } else { h }
    }

    /// Forward-difference Jacobian columns for the parameters `want` (full length `m`).
    fn jacobian_into(&mut self, x: &[f64], base: &[f64], want: &mut [Option<Vec<f64>>]) {
        let mut xp = x.to_vec();
        let mut tmp = vec![0.0; self.m];
        for j in 0..G {
            if let Some(col) = want[j].as_mut() {
                let h = self.step(j, x[j]);
                xp[j] = x[j] + h;
                self.residuals(&xp, &mut tmp);
                xp[j] = x[j];
                for ((c, a), b) in col.iter_mut().zip(&tmp).zip(base) {
                    *c = (a - b) / h;
                }
            }
        }
        // The nuisance columns: window i's two are zero outside its rows and cost one window's
        // simulation each; the windows spread over the cores.
        let p = self.rig(x);
        let drives = self.drives(&p);
        let m = self.m;
        let (sim, wins, offsets) = (self.sim, self.wins, &self.offsets);
        let mut pairs: Vec<&mut [Option<Vec<f64>>]> = want[G..].chunks_mut(2).collect();
        self.sims += pairs
            .iter()
            .zip(wins)
            .map(|(pair, w)| pair.iter().flatten().count() as f64 * w.len() as f64 / m as f64)
            .sum::<f64>();
        let step = |j: usize, v: f64| self.step(j, v);
        spread::each_mut(self.spread, &mut pairs, |i, pair| {
            let w = &wins[i];
            let (o, n) = (offsets[i], w.len());
            let mut tmp = vec![0.0; n];
            for (s, col) in pair.iter_mut().enumerate() {
                let Some(col) = col.as_mut() else { continue };
                let j = G + 2 * i + s;
                let h = step(j, x[j]);
                let mut x0 = [x[G + 2 * i], x[G + 2 * i + 1]];
                x0[s] += h;
                window_residuals(sim, w, &p, &drives[w.flight], x0, &mut tmp);
                col.iter_mut().for_each(|c| *c = 0.0);
                for (r, t) in tmp.iter().enumerate() {
                    col[o + r] = (t - base[o + r]) / h;
                }
            }
        });
    }
}

/// Residuals (simulated minus measured angle) of window `w` from `x0` into `out` (its rows).
fn window_residuals(
    sim: &Sim<'_>,
    w: &Window,
    p: &RigParams,
    d: &Drive,
    x0: [f64; 2],
    out: &mut [f64],
) {
    sim.window(p, d, w, x0, out, None);
    let th = &sim.flights()[w.flight].theta[w.k0..w.k1];
    for (o, m) in out.iter_mut().zip(th) {
        *o -= m;
    }
}

impl MPFitter for Problem<'_> {
    fn eval(&mut self, params: &[f64], deviates: &mut [f64]) -> MPResult<()> {
        self.residuals(params, deviates);
        Ok(())
    }

    fn number_of_points(&self) -> usize {
        self.m
    }

    fn config(&self) -> &MPConfig {
        &self.cfg
    }

    fn parameters(&self) -> &[MPPar] {
        &self.pars
    }

    fn jacobian(
        &mut self,
        params: &[f64],
        deviates: &mut [f64],
        derivs: &mut [Option<Vec<f64>>],
    ) -> MPResult<()> {
        self.residuals(params, deviates);
        let base = deviates.to_vec();
        self.jacobian_into(params, &base, derivs);
        Ok(())
    }
}

/// The result of one LM run.
#[derive(Debug, Clone)]
struct Solved {
    x: Vec<f64>,
    rss: f64,
    m: usize,
}

impl Solved {
    fn rms(&self) -> f64 {
        (self.rss / self.m.max(1) as f64).sqrt()
    }
}

/// Everything shared by the steps of the procedure.
struct Fitter<'a> {
    sim: Sim<'a>,
    wins: Vec<Window>,
    start: RigModel,
    ts: f64,
    /// Simulations run (a `Cell`: problems borrow the fitter while they count).
    sims: std::cell::Cell<f64>,
    log: Vec<String>,
    spread: Spread,
}

impl<'a> Fitter<'a> {
    fn new(flights: &'a [Flight], ts: f64, rows: usize, start: RigModel, spread: Spread) -> Self {
        Fitter {
            sim: Sim::new(flights, ts),
            wins: windows(flights, rows),
            start,
            ts,
            sims: std::cell::Cell::new(0.0),
            log: Vec::new(),
            spread,
        }
    }

    /// Initial nuisance values: the measured angle and a least-squares slope over the first
    /// rows of each window.
    fn nuisance_guess(&self) -> Vec<f64> {
        let mut x = Vec::with_capacity(2 * self.wins.len());
        for w in &self.wins {
            let f = &self.sim.flights()[w.flight];
            let n = w.len().min(8);
            let th = &f.theta[w.k0..w.k0 + n];
            let tm = (n as f64 - 1.0) / 2.0;
            let thm = th.iter().sum::<f64>() / n as f64;
            let (mut sxy, mut sxx) = (0.0, 0.0);
            for (i, v) in th.iter().enumerate() {
                sxy += (i as f64 - tm) * (v - thm);
                sxx += (i as f64 - tm) * (i as f64 - tm);
            }
            let slope = if sxx > 0.0 { sxy / sxx / self.ts } else { 0.0 };
            x.push(th[0]);
            x.push(slope.clamp(-1999.0, 1999.0));
        }
        x
    }

    fn count(&self, sims: f64) {
        self.sims.set(self.sims.get() + sims);
    }

    fn globals(m: &RigModel) -> Vec<f64> {
        FITTED.iter().map(|n| get(m, n)).collect()
    }

    fn problem(&self, template: &RigModel, free: [bool; G], x: &[f64], it: usize) -> Problem<'_> {
        Problem::new(self, template.clone(), free, x, it)
    }

    /// The criterion at `x` without fitting.
    fn cost(&mut self, template: &RigModel, x: &[f64]) -> Solved {
        let mut p = self.problem(template, [false; G], x, 0);
        let mut r = vec![0.0; p.m];
        p.residuals(x, &mut r);
        let sims = p.sims;
        let m = p.m;
        self.count(sims);
        Solved {
            x: x.to_vec(),
            rss: r.iter().map(|v| v * v).sum(),
            m,
        }
    }

    /// One LM run from `x` with the globals `free` varied (and every nuisance parameter).
    fn solve(
        &mut self,
        template: &RigModel,
        free: [bool; G],
        x: &[f64],
        it: usize,
    ) -> Result<Solved, FitError> {
        let mut p = self.problem(template, free, x, it);
        let mut xv = x.to_vec();
        for (i, v) in xv.iter_mut().enumerate() {
            let (lo, hi) = (p.pars[i].limit_low, p.pars[i].limit_up);
            if p.pars[i].limited_low && p.pars[i].limited_up {
                *v = v.clamp(lo, hi);
            }
        }
        let st = p
            .mpfit(&mut xv)
            .map_err(|e: MPError| FitError::Optimiser(format!("{e}")))?;
        self.count(p.sims);
        Ok(Solved {
            x: xv,
            rss: st.best_norm,
            m: p.m,
        })
    }

    fn model(&self, template: &RigModel, x: &[f64]) -> RigModel {
        let mut m = template.clone();
        for (i, name) in FITTED.iter().enumerate() {
            set(&mut m, name, x[i]);
        }
        m
    }
}

/// Identifies the rig model from `fit` flights, holding out `validate` flights. See the
/// module docs for the procedure; each of its steps is one function below.
pub fn identify(
    fit: &[Flight],
    validate: &[Flight],
    opts: &FitOptions,
) -> Result<Identification, FitError> {
    check_options(fit, opts)?;
    let all: Vec<Flight> = fit.iter().chain(validate).cloned().collect();
    let ts = flight::check_all(&all)?;
    let tries = |e: &str| opts.effects.iter().any(|x| x == e);

    // 1. The operating point.
    let (start, log, asym) = operating_point(fit, &opts.start, ts);
    let rows = (opts.window_s / ts).round().max(8.0) as usize;
    let mut fx = Fitter::new(fit, ts, rows, start.clone(), opts.spread);
    fx.log = log;
    // The start model's own linear part; the effects start at zero.
    let mut template = start.clone();
    for name in &FITTED[ALWAYS..] {
        if tries(name) {
            set(&mut template, name, 0.0);
        }
    }
    if tries("delay") {
        template.delay = 0;
    }
    let mut base_free = [false; G];
    for (i, name) in FITTED.iter().enumerate().take(BASE) {
        base_free[i] = i < ALWAYS || tries(name);
    }

    // 2. Multi-start over gain and pole.
    let (best, starts) = multi_start(&mut fx, &template, &start, base_free)?;
    let mut run = Run {
        fx,
        template,
        free: base_free,
        best,
        reasons: Vec::new(),
    };
    // 3. Every candidate effect, at delay 0; then the delay.
    run.free_effects(&tries, asym)?;
    let delays = if tries("delay") && opts.max_delay > 0 {
        run.delay_scan(opts.max_delay)?
    } else {
        Vec::new()
    };
    // 4. Backward elimination by significance.
    let mut cov = run.eliminate(opts.significance)?;
    // 5. Held-out flights.
    let mut validated_delay = None;
    if !validate.is_empty() {
        validated_delay = run.hold_out(validate)?;
        cov = covariance(&mut run.fx, &run.template, run.free, &run.best)?;
    }
    // 6. Gyro bias from the y_g residual.
    let mut model = run.fx.model(&run.template, &run.best.x);
    let bias = run.gyro_bias(&mut model, &cov, tries("gyro_bias"), opts.significance);
    for (i, name) in FITTED.iter().enumerate() {
        if run.free[i] {
            model.se.insert((*name).into(), cov.se[i]);
        }
    }
    model.source = format!(
        "identify: {}",
        fit.iter()
            .map(|f| f.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );

    let why = Why {
        run: &run,
        cov: &cov,
        tries: &tries,
        validated_delay,
        bias,
    };
    let estimates = rig_model::PARAMS
        .iter()
        .map(|p| {
            let (status, se, reason) = why.of(p.name, &model);
            ParamEstimate {
                name: p.name,
                value: (p.get)(&model),
                se,
                unit: p.unit,
                status,
                reason,
            }
        })
        .collect();
    let correlations = correlations(&run.free, &cov);
    let (flights, traces) = flight_fits(&run.fx, fit, validate, &model, &opts.start)?;
    Ok(Identification {
        model,
        estimates,
        correlations,
        flights,
        traces,
        starts,
        delays,
        window_s: opts.window_s,
        windows: run.fx.wins.len(),
        simulations: run.fx.sims.get(),
        log: run.fx.log,
        ts,
    })
}

/// Rejects options the procedure cannot run with, naming them.
fn check_options(fit: &[Flight], opts: &FitOptions) -> Result<(), FitError> {
    if fit.is_empty() {
        return Err(FitError::Options(
            "no flight to fit: give at least one --log".into(),
        ));
    }
    opts.start.validate()?;
    super::check(
        "window",
        opts.window_s,
        |v| (0.5..=600.0).contains(&v),
        "must be in [0.5, 600] s",
    )?;
    super::check(
        "significance",
        opts.significance,
        |v| v > 0.0 && v <= 100.0,
        "must be in (0, 100]",
    )?;
    for e in &opts.effects {
        if !FITTED[ALWAYS..].contains(&e.as_str()) && e != "delay" && e != "gyro_bias" {
            return Err(FitError::Options(format!(
                "unknown effect '{e}': expected one of {}, delay, gyro_bias",
                FITTED[ALWAYS..].join(", ")
            )));
        }
    }
    Ok(())
}

/// Step 1: the start model at the flights' period and u_nom (the median of (u_R + u_L)/2), the
/// log line saying so, and the share of rows whose commands are not symmetric about u_nom
/// (what decides whether the thrust curve's quadratic term can show).
fn operating_point(fit: &[Flight], start: &RigModel, ts: f64) -> (RigModel, Vec<String>, f64) {
    let mut start = start.clone();
    start.ts = ts;
    let mut log = Vec::new();
    let mut mean: Vec<f64> = fit
        .iter()
        .flat_map(|f| f.u_r.iter().zip(&f.u_l).map(|(r, l)| (r + l) / 2.0))
        .collect();
    mean.sort_by(f64::total_cmp);
    let u_nom = mean[mean.len() / 2];
    if (u_nom - start.u_nom).abs() > 1e-9 {
        log.push(format!(
            "u_nom = {u_nom} % from the flights (median of (u_R + u_L)/2; the start model had {})",
            start.u_nom
        ));
    }
    start.u_nom = u_nom;
    let asym = fit
        .iter()
        .flat_map(|f| {
            f.u_r
                .iter()
                .zip(&f.u_l)
                .map(|(r, l)| (r + l - 2.0 * u_nom).abs())
        })
        .filter(|d| *d > 0.5)
        .count() as f64
        / mean.len() as f64;
    (start, log, asym)
}

/// Step 2: a 3 x 3 grid of gain and pole around the start model, the best [`REFINED`] of them
/// refined with the linear terms; the best result and the report of every start.
fn multi_start(
    fx: &mut Fitter<'_>,
    template: &RigModel,
    start: &RigModel,
    base_free: [bool; G],
) -> Result<(Solved, Vec<Start>), FitError> {
    let nuis = fx.nuisance_guess();
    let mut starts = Vec::new();
    for kg in [0.6, 1.0, 1.6] {
        for kp in [0.5, 1.0, 2.0] {
            let mut m = template.clone();
            m.gain = start.gain * kg;
            m.motor_pole = (start.motor_pole * kp).min(19.0 / fx.ts);
            let mut x = Fitter::globals(&m);
            x.extend(&nuis);
            let c = fx.cost(template, &x);
            starts.push((c, m));
        }
    }
    let mut order: Vec<usize> = (0..starts.len()).collect();
    order.sort_by(|&a, &b| starts[a].0.rss.total_cmp(&starts[b].0.rss));
    let mut best: Option<Solved> = None;
    let mut refined = vec![None; starts.len()];
    for &i in order.iter().take(REFINED) {
        // Only a start for what follows: the linear terms alone cannot fit a rig with a dead
        // band or friction closely, so a few iterations find the basin.
        let s = fx.solve(template, base_free, &starts[i].0.x, 8)?;
        refined[i] = Some([s.x[0], s.x[1], s.rms()]);
        if best.as_ref().is_none_or(|b| s.rss < b.rss) {
            best = Some(s);
        }
    }
    let best = best.ok_or_else(|| FitError::Optimiser("no start converged".into()))?;
    let report: Vec<Start> = starts
        .iter()
        .zip(&refined)
        .map(|((c, m), r)| Start {
            gain: m.gain,
            motor_pole: m.motor_pole,
            rms: c.rms(),
            refined: *r,
        })
        .collect();
    fx.log.push(format!(
        "starts: {} evaluated, the best {REFINED} refined; linear fit RMS {:.4} deg (gain {:.4}, motor_pole {:.4})",
        starts.len(),
        best.rms(),
        best.x[0],
        best.x[1]
    ));
    Ok((best, report))
}

/// The state that steps 3 to 6 hand on: the fitter, the model template (the delay, and the
/// effects that are not fitted), which globals are free, the best solution so far, and why
/// each tried global that is not free was left out.
struct Run<'a> {
    fx: Fitter<'a>,
    template: RigModel,
    free: [bool; G],
    best: Solved,
    reasons: Vec<(usize, ParamStatus, String)>,
}

impl Run<'_> {
    /// Step 3a: every candidate effect freed and fitted, in two stages: first the torque terms
    /// (Coulomb friction, with the linear ones), then the input terms (the thrust curve and the
    /// dead band). Freed all at once from a poor linear fit, the input terms can hold the fit
    /// in a basin of its own (a rig with strong friction fitted by a fast motor pole and a
    /// large dead band); the torque terms first bring the gain and pole near their values. The
    /// quadratic thrust term is tried only when the commands are not symmetric about u_nom in
    /// at least 5 % of the rows.
    fn free_effects(&mut self, tries: &dyn Fn(&str) -> bool, asym: f64) -> Result<(), FitError> {
        let input_terms = FITTED
            .iter()
            .position(|n| *n == "thrust_quadratic")
            .unwrap_or(G);
        for (stage, range) in [("torque", BASE..input_terms), ("input", input_terms..G)] {
            let before = self.free;
            for i in range {
                let name = FITTED[i];
                if !tries(name) {
                    continue;
                }
                if name == "thrust_quadratic" && asym < 0.05 {
                    self.reasons.push((
                        i,
                        ParamStatus::NotIdentifiable,
                        format!(
                            "it cancels in T_R - T_L: the commands are symmetric about u_nom (|u_R + u_L - 2 u_nom| > 0.5 % in only {:.1} % of the rows)",
                            100.0 * asym
                        ),
                    ));
                    continue;
                }
                self.free[i] = true;
            }
            if self.free != before {
                self.best = self.fx.solve(&self.template, self.free, &self.best.x, 60)?;
                self.fx.log.push(format!(
                    "the {stage} effects free: RMS {:.4} deg",
                    self.best.rms()
                ));
            }
        }
        Ok(())
    }

    /// Step 3b: the delay, upwards from 0 while the error falls (the criterion is unimodal in
    /// the delay: too long a delay is as wrong as too short a one), each warm-started.
    fn delay_scan(&mut self, max_delay: u32) -> Result<Vec<DelayFit>, FitError> {
        let mut delays = vec![DelayFit {
            delay: 0,
            rms: self.best.rms(),
        }];
        for d in 1..=max_delay {
            let mut t = self.template.clone();
            t.delay = d;
            let s = self.fx.solve(&t, self.free, &self.best.x, 12)?;
            delays.push(DelayFit {
                delay: d,
                rms: s.rms(),
            });
            if s.rss >= self.best.rss {
                break;
            }
            self.template.delay = d;
            self.best = s;
        }
        self.fx.log.push(format!(
            "delay: {} periods gives the smallest error ({})",
            self.template.delay,
            delays
                .iter()
                .map(|x| format!("{}: {:.4} deg", x.delay, x.rms))
                .collect::<Vec<_>>()
                .join(", ")
        ));
        Ok(delays)
    }

    /// Step 4: one at a time, the effect least distinguishable from zero dropped and the rest
    /// refitted; the covariance of what is left.
    fn eliminate(&mut self, significance: f64) -> Result<Cov, FitError> {
        let mut cov = covariance(&mut self.fx, &self.template, self.free, &self.best)?;
        loop {
            let mut worst: Option<(usize, f64)> = None;
            for (i, name) in FITTED.iter().enumerate().skip(ALWAYS) {
                if !self.free[i] {
                    continue;
                }
                let b = bound(name, &self.fx.start, self.fx.ts);
                let v = self.best.x[i];
                let se = cov.se[i];
                let t = if v == b.lo && b.lo == 0.0 {
                    0.0
                } else if se > 0.0 {
                    v.abs() / se
                } else {
                    f64::INFINITY
                };
                if t < significance && worst.is_none_or(|w| t < w.1) {
                    worst = Some((i, t));
                }
            }
            let Some((i, t)) = worst else {
                return Ok(cov);
            };
            let v = self.best.x[i];
            let se = cov.se[i];
            self.free[i] = false;
            self.best.x[i] = 0.0;
            let why = if se.is_finite() && se > 0.0 {
                format!(
                    "not distinguishable from zero: {v:.4} +- {se:.2e} {} (|value|/se = {t:.2} < {significance})",
                    unit(FITTED[i]),
                )
            } else {
                format!("not distinguishable from zero: {v:.4} (at its bound)")
            };
            self.fx.log.push(format!("dropped {}: {why}", FITTED[i]));
            self.reasons.push((i, ParamStatus::Dropped, why));
            self.best = self.fx.solve(&self.template, self.free, &self.best.x, 40)?;
            cov = covariance(&mut self.fx, &self.template, self.free, &self.best)?;
        }
    }

    /// Step 5: each kept effect (then a non-zero delay) dropped if the model refitted without
    /// it predicts the held-out flights no worse. Returns why the delay went, if it did.
    fn hold_out(&mut self, validate: &[Flight]) -> Result<Option<String>, FitError> {
        let fx = &mut self.fx;
        let mut current = held_out_rms(fx, validate, &fx.model(&self.template, &self.best.x))?;
        fx.log.push(format!(
            "held-out RMS with every kept term: {current:.4} deg"
        ));
        let worse = |r: f64, current: f64| {
            format!(
                "does not lower the held-out error: {r:.4} deg without it, {current:.4} deg with it"
            )
        };
        let mut kept: Vec<usize> = (BASE..G).filter(|&i| self.free[i]).collect();
        kept.extend((ALWAYS..BASE).filter(|&i| self.free[i]));
        for i in kept {
            let mut f2 = self.free;
            f2[i] = false;
            let mut x2 = self.best.x.clone();
            x2[i] = 0.0;
            let s = fx.solve(&self.template, f2, &x2, 40)?;
            let r = held_out_rms(fx, validate, &fx.model(&self.template, &s.x))?;
            if r <= current {
                let why = worse(r, current);
                fx.log.push(format!("dropped {}: {why}", FITTED[i]));
                self.reasons.push((i, ParamStatus::Dropped, why));
                self.free = f2;
                self.best = s;
                current = r;
            } else {
                fx.log.push(format!(
                    "kept {}: the held-out error is {current:.4} deg with it, {r:.4} deg without",
                    FITTED[i]
                ));
            }
        }
        if self.template.delay == 0 {
            return Ok(None);
        }
        let mut t0 = self.template.clone();
        t0.delay = 0;
        let s = fx.solve(&t0, self.free, &self.best.x, 40)?;
        let r = held_out_rms(fx, validate, &fx.model(&t0, &s.x))?;
        if r > current {
            return Ok(None);
        }
        let why = worse(r, current);
        fx.log.push(format!(
            "dropped the delay of {} periods: {why}",
            self.template.delay
        ));
        self.template = t0;
        self.best = s;
        Ok(Some(why))
    }

    /// Step 6: the gyro bias (mean of y_g minus the simulated rate) set on `model` when it is
    /// tried and distinguishable from zero; its estimate, standard error and, if dropped, why.
    fn gyro_bias(
        &mut self,
        model: &mut RigModel,
        cov: &Cov,
        tried: bool,
        significance: f64,
    ) -> (f64, f64, Option<String>) {
        let (bias, se) = gyro_bias(&mut self.fx, model, &self.best.x, cov.lag);
        if !tried {
            return (bias, se, None);
        }
        if bias.abs() >= significance * se {
            model.gyro_bias = bias;
            model.se.insert("gyro_bias".into(), se);
            (bias, se, None)
        } else {
            model.gyro_bias = 0.0;
            let why = format!("not distinguishable from zero: {bias:.4} +- {se:.2e} deg/s");
            (bias, se, Some(why))
        }
    }
}

/// What the fit made of each parameter of the file, for the report's table.
struct Why<'a, 'r> {
    run: &'a Run<'r>,
    cov: &'a Cov,
    tries: &'a dyn Fn(&str) -> bool,
    validated_delay: Option<String>,
    /// The gyro bias: estimate, standard error, why it was dropped.
    bias: (f64, f64, Option<String>),
}

impl Why<'_, '_> {
    fn of(&self, name: &str, model: &RigModel) -> (ParamStatus, Option<f64>, String) {
        let not_tried = || {
            (
                ParamStatus::Given,
                None,
                "not tried (start model's value)".into(),
            )
        };
        if let Some(i) = FITTED.iter().position(|n| *n == name) {
            return if self.run.free[i] {
                (ParamStatus::Identified, Some(self.cov.se[i]), String::new())
            } else if let Some((_, s, r)) = self.run.reasons.iter().rev().find(|(j, _, _)| *j == i)
            {
                (*s, None, r.clone())
            } else {
                not_tried()
            };
        }
        let given = |why: &str| (ParamStatus::Given, None, why.to_string());
        match name {
            "delay" if !(self.tries)("delay") => not_tried(),
            "delay" => match &self.validated_delay {
                Some(r) => (ParamStatus::Dropped, None, r.clone()),
                None if model.delay == 0 => (
                    ParamStatus::Dropped,
                    None,
                    "no delay fits better than none".into(),
                ),
                None => (
                    ParamStatus::Identified,
                    None,
                    "smallest error of the delay scan".into(),
                ),
            },
            "gyro_bias" if !(self.tries)("gyro_bias") => not_tried(),
            "gyro_bias" => match &self.bias.2 {
                Some(r) => (ParamStatus::Dropped, None, r.clone()),
                None => (
                    ParamStatus::Identified,
                    Some(self.bias.1),
                    "mean of y_g minus the simulated rate".into(),
                ),
            },
            "ts" => given("the flights' period"),
            "u_nom" => given("median of (u_R + u_L)/2 of the flights"),
            "j" | "l" => {
                given("not identifiable from the angle (only gain = 2 l b / J is): as given")
            }
            _ => given("not fitted: as given"),
        }
    }
}

/// The correlations between free globals of at least 0.5 in magnitude, largest first.
fn correlations(free: &[bool; G], cov: &Cov) -> Vec<Correlation> {
    let mut out = Vec::new();
    for i in 0..G {
        for j in i + 1..G {
            if free[i] && free[j] {
                let r = cov.corr[(i, j)];
                if r.abs() >= 0.5 {
                    out.push(Correlation {
                        a: FITTED[i],
                        b: FITTED[j],
                        r,
                    });
                }
            }
        }
    }
    out.sort_by(|a, b| b.r.abs().total_cmp(&a.r.abs()));
    out
}

fn unit(name: &str) -> &'static str {
    rig_model::spec(name).map_or("", |s| s.unit)
}

/// Standard errors (sandwich), correlations, and the lag window used.
struct Cov {
    se: [f64; G],
    corr: DMatrix<f64>,
    lag: usize,
}

/// The Newey-West covariance of the free globals at `s`, with the window nuisance parameters
/// projected out (module docs).
fn covariance(
    fx: &mut Fitter<'_>,
    template: &RigModel,
    free: [bool; G],
    s: &Solved,
) -> Result<Cov, FitError> {
    let mut p = fx.problem(template, free, &s.x, 0);
    let m = p.m;
    let mut r = vec![0.0; m];
    p.residuals(&s.x, &mut r);
    let mut want: Vec<Option<Vec<f64>>> = (0..s.x.len())
        .map(|j| (j >= G || free[j]).then(|| vec![0.0; m]))
        .collect();
    p.jacobian_into(&s.x, &r, &mut want);
    fx.count(p.sims);
    let idx: Vec<usize> = (0..G).filter(|&j| free[j]).collect();
    let k = idx.len();
    // Profile out each window's (theta0, omega0).
    let mut jp = DMatrix::<f64>::zeros(m, k);
    for (c, &j) in idx.iter().enumerate() {
        if let Some(col) = &want[j] {
            for (row, v) in col.iter().enumerate() {
                jp[(row, c)] = *v;
            }
        }
    }
    for (w, win) in fx.wins.iter().enumerate() {
        let o = p.offsets[w];
        let n = win.len();
        let (Some(a), Some(b)) = (&want[G + 2 * w], &want[G + 2 * w + 1]) else {
            continue;
        };
        let jn = DMatrix::from_fn(n, 2, |i, c| if c == 0 { a[o + i] } else { b[o + i] });
        let ata = jn.transpose() * &jn;
        let Some(inv) = ata.try_inverse() else {
            continue;
        };
        let block = jp.rows(o, n).into_owned();
        let proj = &jn * (inv * (jn.transpose() * &block));
        jp.rows_mut(o, n).copy_from(&(block - proj));
    }
    let h = jp.transpose() * &jp;
    let hinv = h.clone().try_inverse().ok_or_else(|| {
        FitError::Optimiser(
            "the fitted parameters are not identifiable together (singular information matrix)"
                .into(),
        )
    })?;
    // The lag window from the residuals' autocorrelation within windows.
    let var: f64 = r.iter().map(|v| v * v).sum::<f64>() / m as f64;
    let max_lag = (fx.wins.iter().map(|w| w.len()).min().unwrap_or(2) / 2).clamp(1, 200);
    let mut lag = max_lag;
    for l in 1..=max_lag {
        let mut acc = 0.0;
        let mut cnt = 0usize;
        for (w, win) in fx.wins.iter().enumerate() {
            let o = p.offsets[w];
            for i in 0..win.len().saturating_sub(l) {
                acc += r[o + i] * r[o + i + l];
                cnt += 1;
            }
        }
        let rho = if cnt > 0 && var > 0.0 {
            acc / cnt as f64 / var
        } else {
            0.0
        };
        if rho < 0.1 {
            lag = (2 * l).min(max_lag);
            break;
        }
    }
    let mut meat = DMatrix::<f64>::zeros(k, k);
    let score = |row: usize| -> Vec<f64> { (0..k).map(|c| jp[(row, c)] * r[row]).collect() };
    for (w, win) in fx.wins.iter().enumerate() {
        let o = p.offsets[w];
        let n = win.len();
        let sc: Vec<Vec<f64>> = (o..o + n).map(score).collect();
        for l in 0..=lag.min(n.saturating_sub(1)) {
            let wt = if l == 0 {
                1.0
            } else {
                1.0 - l as f64 / (lag as f64 + 1.0)
            };
            for t in 0..n - l {
                for a in 0..k {
                    for b in 0..k {
                        let v = sc[t][a] * sc[t + l][b];
                        meat[(a, b)] += wt * v;
                        if l > 0 {
                            meat[(b, a)] += wt * v;
                        }
                    }
                }
            }
        }
    }
    let dof = m as f64 / (m as f64 - (k + 2 * fx.wins.len()) as f64).max(1.0);
    let c = &hinv * meat * &hinv * dof;
    let mut se = [0.0; G];
    let mut corr = DMatrix::<f64>::zeros(G, G);
    for (a, &i) in idx.iter().enumerate() {
        se[i] = c[(a, a)].max(0.0).sqrt();
        for (b, &j) in idx.iter().enumerate() {
            let d = (c[(a, a)] * c[(b, b)]).sqrt();
            corr[(i, j)] = if d > 0.0 { c[(a, b)] / d } else { 0.0 };
        }
    }
    Ok(Cov { se, corr, lag })
}

/// The gyro bias, mean of y_g minus the simulated rate over the fitted windows, and its
/// standard error with the same lag window.
fn gyro_bias(fx: &mut Fitter<'_>, model: &RigModel, x: &[f64], lag: usize) -> (f64, f64) {
    let p = model.rig_params();
    let mut res: Vec<Vec<f64>> = Vec::new();
    for (i, w) in fx.wins.iter().enumerate() {
        let d = fx.sim.drive(&p, w.flight);
        let mut th = vec![0.0; w.len()];
        let mut om = vec![0.0; w.len()];
        fx.sim.window(
            &p,
            &d,
            w,
            [x[G + 2 * i], x[G + 2 * i + 1]],
            &mut th,
            Some(&mut om),
        );
        let yg = &fx.sim.flights()[w.flight].y_g[w.k0..w.k1];
        res.push(yg.iter().zip(&om).map(|(g, o)| g - o).collect());
    }
    fx.count(1.0);
    let n: usize = res.iter().map(Vec::len).sum();
    let mean = res.iter().flatten().sum::<f64>() / n as f64;
    let mut lrv = 0.0;
    for r in &res {
        for l in 0..=lag.min(r.len().saturating_sub(1)) {
            let wt = if l == 0 {
                1.0
            } else {
                2.0 * (1.0 - l as f64 / (lag as f64 + 1.0))
            };
            let g: f64 = (0..r.len() - l)
                .map(|t| (r[t] - mean) * (r[t + l] - mean))
                .sum();
            lrv += wt * g;
        }
    }
    (mean, (lrv.max(0.0)).sqrt() / n as f64)
}

/// RMS of a model on held-out flights, their window nuisance parameters fitted alone.
fn held_out_rms(fx: &Fitter<'_>, flights: &[Flight], model: &RigModel) -> Result<f64, FitError> {
    let rows = fx.wins.first().map_or(200, Window::len);
    let mut v = Fitter::new(flights, fx.ts, rows, fx.start.clone(), fx.spread);
    let mut x = Fitter::globals(model);
    x.extend(v.nuisance_guess());
    let s = v.solve(model, [false; G], &x, 30)?;
    Ok(s.rms())
}

/// Per-flight fit figures and traces of the identified and the start model.
fn flight_fits(
    fx: &Fitter<'_>,
    fit: &[Flight],
    validate: &[Flight],
    model: &RigModel,
    start: &RigModel,
) -> Result<(Vec<FlightFit>, Vec<Trace>), FitError> {
    let rows = fx.wins.first().map_or(200, Window::len);
    let mut out = Vec::new();
    let mut traces = Vec::new();
    for (role, set) in [(FlightRole::Fit, fit), (FlightRole::Validate, validate)] {
        for f in set {
            let one = std::slice::from_ref(f);
            let mut v = Fitter::new(one, fx.ts, rows, fx.start.clone(), fx.spread);
            let guess = v.nuisance_guess();
            let sim_of = |m: &RigModel, v: &mut Fitter<'_>| -> Result<Vec<f64>, FitError> {
                let mut x = Fitter::globals(m);
                x.extend(&guess);
                let s = v.solve(m, [false; G], &x, 15)?;
                let p = m.rig_params();
                let d = v.sim.drive(&p, 0);
                let mut th = vec![0.0; f.len()];
                for (i, w) in v.wins.iter().enumerate() {
                    v.sim.window(
                        &p,
                        &d,
                        w,
                        [s.x[G + 2 * i], s.x[G + 2 * i + 1]],
                        &mut th[w.k0..w.k1],
                        None,
                    );
                }
                Ok(th)
            };
            let fitted = sim_of(model, &mut v)?;
            let st = sim_of(start, &mut v)?;
            fx.count(v.sims.get());
            let (rms, ex) = score(&f.theta, &fitted);
            let (rms0, ex0) = score(&f.theta, &st);
            out.push(FlightFit {
                name: f.name.clone(),
                role,
                n: f.len(),
                rms,
                explained_pct: ex,
                rms_start: rms0,
                explained_start_pct: ex0,
            });
            traces.push(Trace {
                name: f.name.clone(),
                role,
                t: f.t.clone(),
                theta: f.theta.clone(),
                fitted,
                start: st,
                window_starts: v.wins.iter().map(|w| w.k0).collect(),
            });
        }
    }
    Ok((out, traces))
}

/// RMS of `sim - meas` and the percent of the variance of `meas` it leaves unexplained.
pub fn score(meas: &[f64], sim: &[f64]) -> (f64, f64) {
    let n = meas.len().min(sim.len()).max(1) as f64;
    let rss: f64 = meas.iter().zip(sim).map(|(m, s)| (s - m) * (s - m)).sum();
    let mean = meas.iter().sum::<f64>() / n;
    let tss: f64 = meas.iter().map(|m| (m - mean) * (m - mean)).sum();
    let ex = if tss > 0.0 {
        100.0 * (1.0 - rss / tss)
    } else {
        0.0
    };
    ((rss / n).sqrt(), ex)
}
