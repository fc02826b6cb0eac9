//! Identification of the motor model (eq. (1): T' = -(a/J) T + b u_pwm per rotor) from a thrust
//! test, with the bar's J and l known: a and b, their standard errors and the fit's residuals.
//!
//! A thrust test holds both motors at a base PWM, then steps one of them; each row has the time,
//! both PWMs (held from that row's time to the next), the encoder angle, and optionally the gyro
//! and measured thrusts (a load cell). The rows must be uniformly spaced (every step within
//! [`TS_TOLERANCE`] of the median); Ts is their mean step.
//!
//! **With measured thrust** (`thrust_r` and/or `thrust_l`): the exact zero-order-hold form of
//! eq. (1) is T[k+1] = phi T[k] + gamma u[k] with phi = exp(-p Ts), p = a/J, and
//! gamma = b (1 - phi)/p. It is linear in (phi, gamma), so both motors' rows are stacked into one
//! least-squares problem; then a = -J ln(phi)/Ts and b = gamma p/(1 - phi), which makes the
//! steady thrust gamma u/(1 - phi) = (b J/a) u, i.e. [`RigParams::steady_thrust`]. The residual is
//! the one-step thrust prediction error (thrust units).
//!
//! **From the angle** (no thrust columns): only the thrust difference D = T_R - T_L moves the bar,
//! D' = -p D + b (u_R - u_L) and theta'' = (l/J) D, so the common PWM level drops out and both
//! motors may step. For a fixed pole p, the angle is linear in (b, theta0, omega0, D0): the ZOH of
//! the three-state model [theta, omega, D] (matrix exponential, so no integration error) gives
//! one column per linear parameter (the response to u = u_R - u_L with b = 1, a constant, a ramp,
//! the free response from D = 1). Variable projection: for each p the linear parameters are the
//! closed-form least-squares solution (column-scaled SVD), and the residual sum of squares is
//! minimized over ln p, first on a log-spaced grid over [`POLE_MIN`, `POLE_MAX_TS`/Ts], then by
//! Brent's method in the bracket of the best grid point. A minimum at either bound means the
//! record does not resolve the motor lag, and is refused. Only the encoder enters the fit: it is
//! far more precise than the gyro (0.025 deg of quantization against 1.1 deg/s of noise, which
//! integrates to tenths of a degree over a record), and the gyro would bring an unknown bias.
//! When a gyro column is given, its mean offset from the fitted rate (the bias) and the RMS
//! about it are reported as an independent check.
//!
//! Standard errors: s^2 (J^T J)^-1 with s^2 = RSS/(n - parameters), J the Jacobian of the model
//! in all parameters at the optimum (the pole column by central differences), mapped to a and b
//! by the delta method. They assume white residuals, which encoder quantization only roughly is:
//! a still bar reads the same count for the whole hold, one error shared by many rows, so on a
//! quantized record the true spread is up to about 1.5 times the standard error.
//!
//! Precision from the angle: the lag shows as a delay tau = J/a of the bar's parabola, so the
//! information grows with the angle reached and falls with the length of the step. With a
//! 4096-count encoder a step of about 1 s that swings the bar 50 deg gives a and b to about
//! 1 % (standard deviation); longer, gentler steps to the same angle do worse.

use super::plant::RigParams;
use super::{ConfigError, linalg, positive, sample_period};
use nalgebra::{DMatrix, DVector};

/// Fewest rows a record may have.
pub const MIN_SAMPLES: usize = 20;
/// Fewest rows after the first change of the PWM that drives the fit.
pub const MIN_AFTER_STEP: usize = 10;
/// Largest relative deviation of a time step from the median step.
pub const TS_TOLERANCE: f64 = 0.01;
/// Lower bound of the motor-pole search (rad/s): a 100 s time constant.
pub const POLE_MIN: f64 = 0.01;
/// Upper bound of the motor-pole search, times 1/Ts: beyond it the lag (Ts/20) is invisible.
pub const POLE_MAX_TS: f64 = 20.0;
/// Points of the coarse log-spaced grid over the pole.
const GRID: usize = 64;

/// A thrust-test record, one entry per row. Names in errors are the CSV columns'.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Record {
    /// Time (s), increasing at a uniform step.
    pub t: Vec<f64>,
    /// Right motor PWM held from this row to the next (percent).
    pub pwm_r: Vec<f64>,
    /// Left motor PWM held from this row to the next (percent).
    pub pwm_l: Vec<f64>,
    /// Encoder angle (deg).
    pub theta: Vec<f64>,
    /// Gyro rate (deg/s), if recorded.
    pub gyro: Option<Vec<f64>>,
    /// Measured right thrust (model units), if recorded.
    pub thrust_r: Option<Vec<f64>>,
    /// Measured left thrust (model units), if recorded.
    pub thrust_l: Option<Vec<f64>>,
}

/// The known bar parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdentConfig {
    /// Bar moment of inertia J (kg m^2).
    pub j: f64,
    /// Rotor-to-pivot distance l (m).
    pub l: f64,
}

impl Default for IdentConfig {
    fn default() -> Self {
        let p = RigParams::default();
        IdentConfig { j: p.j, l: p.l }
    }
}

/// Which data the fit used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// One-step least squares on the measured thrust columns.
    Thrust,
    /// Variable projection on the encoder angle.
    Angle,
}

/// The gyro against the fitted rate.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct GyroCheck {
    /// Mean of gyro minus fitted rate (deg/s): the gyro bias.
    pub bias: f64,
    /// RMS of gyro minus fitted rate minus the bias (deg/s).
    pub rms: f64,
}

/// The identified motor model.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Fit {
    /// The data the fit used.
    pub method: Method,
    /// Motor coefficient a.
    pub a: f64,
    /// Motor coefficient b.
    pub b: f64,
    /// Standard error of a.
    pub se_a: f64,
    /// Standard error of b.
    pub se_b: f64,
    /// Motor time constant J/a (s).
    pub time_constant: f64,
    /// Motor pole a/J (rad/s).
    pub pole: f64,
    /// RMS residual, in `residual_unit`.
    pub rms: f64,
    /// Largest absolute residual, in `residual_unit`.
    pub max_abs: f64,
    /// "deg" (angle) or "thrust" (one-step thrust prediction).
    pub residual_unit: &'static str,
    /// Coefficient of determination of the fitted channel.
    pub r2: f64,
    /// Rows of the record used.
    pub n: usize,
    /// Residuals in the fit: one per row for the angle, one per step and thrust column for
    /// the thrust.
    pub residuals: usize,
    /// Sample period, the mean step of t (s).
    pub ts: f64,
    /// J used (kg m^2).
    pub j: f64,
    /// l used (m).
    pub l: f64,
    /// Angle path: the fitted initial angle (deg), rate (deg/s) and thrust difference.
    pub initial: Option<[f64; 3]>,
    /// The gyro check, when a gyro column was given (angle path).
    pub gyro: Option<GyroCheck>,
}

/// A record that cannot be fitted, naming the column and the (0-based) data row.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IdentError {
    #[error("{0}")]
    Config(#[from] ConfigError),
    #[error("too few samples: {n}, need at least {min}")]
    TooFew { n: usize, min: usize },
    #[error("column '{column}' has {len} values, column 't_s' has {expected}")]
    Length {
        column: &'static str,
        len: usize,
        expected: usize,
    },
    #[error("column '{column}', data row {}: {value} is not a finite number", .row + 1)]
    NonFinite {
        column: &'static str,
        row: usize,
        value: f64,
    },
    #[error("column 't_s', data row {}: {msg}", .row + 1)]
    Time { row: usize, msg: String },
    #[error("unexcited: {0}")]
    Unexcited(String),
    #[error("fit failed: {0}")]
    Fit(String),
}

impl IdentError {
    /// The 0-based data row the error is about, if any.
    pub fn row(&self) -> Option<usize> {
        match self {
            IdentError::NonFinite { row, .. } | IdentError::Time { row, .. } => Some(*row),
            _ => None,
        }
    }
}

/// Fits a and b to a thrust test: from the measured thrust if the record has any, else from
/// the encoder angle. See the module docs for the method.
pub fn identify(rec: &Record, cfg: &IdentConfig) -> Result<Fit, IdentError> {
    positive("J", cfg.j)?;
    positive("l", cfg.l)?;
    let ts = validate(rec)?;
    if rec.thrust_r.is_some() || rec.thrust_l.is_some() {
        fit_thrust(rec, cfg, ts)
    } else {
        fit_angle(rec, cfg, ts)
    }
}

/// Checks lengths, finiteness and the time base; returns Ts.
fn validate(rec: &Record) -> Result<f64, IdentError> {
    let n = rec.t.len();
    let mut cols: Vec<(&'static str, &[f64])> = vec![
        ("t_s", rec.t.as_slice()),
        ("pwm_r", rec.pwm_r.as_slice()),
        ("pwm_l", rec.pwm_l.as_slice()),
        ("theta_deg", rec.theta.as_slice()),
    ];
    for (name, c) in [
        ("y_g_dps", &rec.gyro),
        ("thrust_r", &rec.thrust_r),
        ("thrust_l", &rec.thrust_l),
    ] {
        if let Some(c) = c {
            cols.push((name, c.as_slice()));
        }
    }
    for &(name, c) in &cols {
        if c.len() != n {
            return Err(IdentError::Length {
                column: name,
                len: c.len(),
                expected: n,
            });
        }
    }
    if n < MIN_SAMPLES {
        return Err(IdentError::TooFew {
            n,
            min: MIN_SAMPLES,
        });
    }
    for &(name, c) in &cols {
        if let Some(row) = c.iter().position(|v| !v.is_finite()) {
            return Err(IdentError::NonFinite {
                column: name,
                row,
                value: c[row],
            });
        }
    }
    let t = &rec.t;
    for k in 1..n {
        if t[k] <= t[k - 1] {
            return Err(IdentError::Time {
                row: k,
                msg: format!("{} does not follow {} (time must increase)", t[k], t[k - 1]),
            });
        }
    }
    // Steps are compared with their median, so that one missing row is reported at its own
    // row however short the record; Ts is then the mean step.
    let mut steps: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    steps.sort_by(f64::total_cmp);
    let median = steps[steps.len() / 2];
    for k in 1..n {
        let dt = t[k] - t[k - 1];
        if (dt - median).abs() > TS_TOLERANCE * median {
            return Err(IdentError::Time {
                row: k,
                msg: format!(
                    "step {dt:.6} s differs from the median step {median:.6} s by more than {} % \
                     (the fit needs uniform sampling; is a row missing?)",
                    TS_TOLERANCE * 100.0
                ),
            });
        }
    }
    let ts = (t[n - 1] - t[0]) / (n - 1) as f64;
    sample_period(ts)?;
    Ok(ts)
}

/// Index of the first row whose value differs from row 0's, looking at rows 0..n-1 only (the
/// last row's PWM acts after the record ends).
fn first_change(u: &[f64]) -> Option<usize> {
    let n = u.len().saturating_sub(1);
    let scale = u[..n].iter().fold(1.0f64, |m, v| m.max(v.abs()));
    u[..n].iter().position(|v| (v - u[0]).abs() > 1e-9 * scale)
}

/// Refuses a record whose driving PWM never changes or changes too late to see the response.
fn excitation(u: &[f64], what: &str) -> Result<(), IdentError> {
    let n = u.len();
    match first_change(u) {
        None => Err(IdentError::Unexcited(format!(
            "{what} is constant ({}) over all {n} rows: a and b cannot be identified without \
             a PWM step",
            u[0]
        ))),
        Some(k) if n - k < MIN_AFTER_STEP => Err(IdentError::Unexcited(format!(
            "{what} first changes at data row {}, leaving {} rows after it; need at least \
             {MIN_AFTER_STEP}",
            k + 1,
            n - k
        ))),
        Some(_) => Ok(()),
    }
}

/// Least squares x = argmin |A x - y| with columns scaled to unit norm, by SVD. Refuses a
/// rank-deficient design. Returns x and the covariance factor (A^T A)^-1.
fn least_squares(a: &DMatrix<f64>, y: &DVector<f64>) -> Option<(DVector<f64>, DMatrix<f64>)> {
    let m = a.ncols();
    let scale: Vec<f64> = (0..m).map(|j| a.column(j).norm()).collect();
    if scale.iter().any(|&s| !(s > 0.0 && s.is_finite())) {
        return None;
    }
    let mut s = a.clone();
    for (j, &sc) in scale.iter().enumerate() {
        s.column_mut(j).scale_mut(1.0 / sc);
    }
    let svd = s.svd(true, true);
    let sv = &svd.singular_values;
    let (hi, lo) = (sv.max(), sv.min());
    if lo.is_nan() || lo <= 1e-12 * hi {
        return None;
    }
    let x = svd.solve(y, 0.0).ok()?;
    let v_t = svd.v_t.as_ref()?;
    // (S^T S)^-1 = V diag(1/sigma^2) V^T, then undo the column scaling.
    let mut cov = DMatrix::<f64>::zeros(m, m);
    for i in 0..m {
        for j in 0..m {
            let mut c = 0.0;
            for k in 0..m {
                c += v_t[(k, i)] * v_t[(k, j)] / (sv[k] * sv[k]);
            }
            cov[(i, j)] = c / (scale[i] * scale[j]);
        }
    }
    let x = DVector::from_iterator(m, x.iter().zip(&scale).map(|(v, s)| v / s));
    Some((x, cov))
}

fn r_squared(rss: f64, tss: f64) -> f64 {
    if tss > 0.0 { 1.0 - rss / tss } else { f64::NAN }
}

fn fit_thrust(rec: &Record, cfg: &IdentConfig, ts: f64) -> Result<Fit, IdentError> {
    let n = rec.t.len();
    let motors: Vec<(&str, &str, &[f64], &[f64])> = [
        ("thrust_r", "pwm_r", &rec.thrust_r, &rec.pwm_r),
        ("thrust_l", "pwm_l", &rec.thrust_l, &rec.pwm_l),
    ]
    .into_iter()
    .filter_map(|(tn, un, t, u)| t.as_deref().map(|t| (tn, un, t, u.as_slice())))
    .collect();
    if !motors.iter().any(|m| first_change(m.3).is_some()) {
        let names: Vec<&str> = motors.iter().map(|m| m.1).collect();
        return Err(IdentError::Unexcited(format!(
            "{} never changes over the {n} rows (of the motors with a thrust column): \
             a and b cannot be identified without a PWM step",
            names.join(" and ")
        )));
    }
    let rows = motors.len() * (n - 1);
    let mut a = DMatrix::<f64>::zeros(rows, 2);
    let mut y = DVector::<f64>::zeros(rows);
    let mut tss = 0.0;
    for (m, (_, _, thr, u)) in motors.iter().enumerate() {
        let mean = thr[1..].iter().sum::<f64>() / (n - 1) as f64;
        for k in 0..n - 1 {
            let r = m * (n - 1) + k;
            a[(r, 0)] = thr[k];
            a[(r, 1)] = u[k];
            y[r] = thr[k + 1];
            tss += (thr[k + 1] - mean).powi(2);
        }
    }
    let (x, cov) = least_squares(&a, &y).ok_or_else(|| {
        IdentError::Fit("the thrust and PWM columns are collinear (constant thrust?)".into())
    })?;
    let (phi, gamma) = (x[0], x[1]);
    if !(phi > 0.0 && phi < 1.0) {
        return Err(IdentError::Fit(format!(
            "the thrust does not decay as a first-order lag: phi = {phi} is outside (0, 1)"
        )));
    }
    let res = &y - &a * &x;
    let rss = res.norm_squared();
    let s2 = rss / (rows - 2).max(1) as f64;
    let pole = -phi.ln() / ts;
    let a_m = cfg.j * pole;
    // b = gamma g(phi), g = -ln(phi) / (Ts (1 - phi)).
    let g = pole / (1.0 - phi);
    let dg = (-(1.0 - phi) / phi - phi.ln()) / (ts * (1.0 - phi).powi(2));
    let b_m = gamma * g;
    if b_m <= 0.0 {
        return Err(IdentError::Fit(format!(
            "b = {b_m} <= 0: the thrust falls when the PWM rises (columns swapped?)"
        )));
    }
    let grad = [gamma * dg, g];
    let var_b = s2
        * (grad[0] * grad[0] * cov[(0, 0)]
            + 2.0 * grad[0] * grad[1] * cov[(0, 1)]
            + grad[1] * grad[1] * cov[(1, 1)]);
    Ok(Fit {
        method: Method::Thrust,
        a: a_m,
        b: b_m,
        se_a: cfg.j / (ts * phi) * (s2 * cov[(0, 0)]).sqrt(),
        se_b: var_b.max(0.0).sqrt(),
        time_constant: 1.0 / pole,
        pole,
        rms: (rss / rows as f64).sqrt(),
        max_abs: res.amax(),
        residual_unit: "thrust",
        r2: r_squared(rss, tss),
        n,
        residuals: rows,
        ts,
        j: cfg.j,
        l: cfg.l,
        initial: None,
        gyro: None,
    })
}

/// The four model columns of the angle (and of the rate) for pole `p`: the response to
/// u = u_R - u_L with b = 1, a constant angle, a unit initial rate, a unit initial thrust
/// difference.
struct Basis {
    theta: DMatrix<f64>,
    omega: DMatrix<f64>,
}

fn basis(p: f64, k: f64, ts: f64, u: &[f64]) -> Basis {
    let n = u.len();
    #[rustfmt::skip]
    let a = DMatrix::from_row_slice(3, 3, &[
        0.0, 1.0, 0.0,
        0.0, 0.0, k,
        0.0, 0.0, -p,
    ]);
    let b = DMatrix::from_row_slice(3, 1, &[0.0, 0.0, 1.0]);
    let (phi, gam) = linalg::zoh(&a, &b, ts);
    let mut theta = DMatrix::<f64>::zeros(n, 4);
    let mut omega = DMatrix::<f64>::zeros(n, 4);
    let mut forced = [0.0; 3];
    let mut free = [0.0, 0.0, 1.0];
    let step = |x: &[f64; 3], u: f64| {
        let mut y = [0.0; 3];
        for (i, yi) in y.iter_mut().enumerate() {
            *yi = phi[(i, 0)] * x[0] + phi[(i, 1)] * x[1] + phi[(i, 2)] * x[2] + gam[(i, 0)] * u;
        }
        y
    };
    for i in 0..n {
        theta[(i, 0)] = forced[0];
        omega[(i, 0)] = forced[1];
        theta[(i, 1)] = 1.0;
        theta[(i, 2)] = i as f64 * ts;
        omega[(i, 2)] = 1.0;
        theta[(i, 3)] = free[0];
        omega[(i, 3)] = free[1];
        forced = step(&forced, u[i]);
        free = step(&free, 0.0);
    }
    Basis { theta, omega }
}

/// The projected fit at pole `p`: linear parameters, residual sum of squares.
fn project(
    p: f64,
    k: f64,
    ts: f64,
    u: &[f64],
    y: &DVector<f64>,
) -> Option<(Basis, DVector<f64>, f64)> {
    let bs = basis(p, k, ts, u);
    let (c, _) = least_squares(&bs.theta, y)?;
    let rss = (y - &bs.theta * &c).norm_squared();
    Some((bs, c, rss))
}

fn fit_angle(rec: &Record, cfg: &IdentConfig, ts: f64) -> Result<Fit, IdentError> {
    let n = rec.t.len();
    let u: Vec<f64> = rec
        .pwm_r
        .iter()
        .zip(&rec.pwm_l)
        .map(|(r, l)| r - l)
        .collect();
    excitation(&u, "pwm_r - pwm_l")?;
    let k = cfg.l / cfg.j;
    let y = DVector::from_column_slice(&rec.theta);
    let cost = |lp: f64| project(lp.exp(), k, ts, &u, &y).map_or(f64::INFINITY, |r| r.2);
    let (lo, hi) = (POLE_MIN.ln(), (POLE_MAX_TS / ts).ln());
    let grid: Vec<f64> = (0..GRID)
        .map(|i| lo + (hi - lo) * i as f64 / (GRID - 1) as f64)
        .collect();
    let costs: Vec<f64> = grid.iter().map(|&g| cost(g)).collect();
    let best = (0..GRID)
        .min_by(|&i, &j| costs[i].total_cmp(&costs[j]))
        .unwrap_or(0);
    if !costs[best].is_finite() {
        return Err(IdentError::Fit(
            "the angle model is degenerate for every motor pole (is the angle constant?)".into(),
        ));
    }
    let i = best.clamp(1, GRID - 2);
    let (lp, _) = brent(cost, grid[i - 1], grid[i + 1], 1e-10, 200);
    let margin = 1e-3 * (hi - lo);
    if lp < lo + margin || lp > hi - margin {
        return Err(IdentError::Fit(format!(
            "the best motor pole a/J = {:.4} rad/s is at the search bound [{POLE_MIN}, {:.1}]: \
             the record does not resolve the motor lag",
            lp.exp(),
            POLE_MAX_TS / ts
        )));
    }
    let p = lp.exp();
    let (bs, c, rss) = project(p, k, ts, &u, &y)
        .ok_or_else(|| IdentError::Fit("the angle model is degenerate at the optimum".into()))?;
    let b = c[0];
    if b <= 0.0 {
        return Err(IdentError::Fit(format!(
            "b = {b} <= 0: the angle turns against the thrust difference (encoder sign or \
             pwm_r/pwm_l swapped?)"
        )));
    }
    // Jacobian in (p, b, theta0, omega0, D0): the pole column by central differences.
    let h = 1e-5 * p;
    let (up, dn) = (basis(p + h, k, ts, &u), basis(p - h, k, ts, &u));
    let dp = (&up.theta * &c - &dn.theta * &c) / (2.0 * h);
    let mut jac = DMatrix::<f64>::zeros(n, 5);
    jac.column_mut(0).copy_from(&dp);
    jac.view_mut((0, 1), (n, 4)).copy_from(&bs.theta);
    let dof = n.saturating_sub(5).max(1) as f64;
    let s2 = rss / dof;
    let (se_p, se_b) = match least_squares(&jac, &DVector::zeros(n)) {
        Some((_, cov)) => ((s2 * cov[(0, 0)]).sqrt(), (s2 * cov[(1, 1)]).sqrt()),
        None => (f64::NAN, f64::NAN),
    };
    let model = &bs.theta * &c;
    let res = &y - &model;
    let mean = rec.theta.iter().sum::<f64>() / n as f64;
    let tss: f64 = rec.theta.iter().map(|v| (v - mean).powi(2)).sum();
    let gyro = rec.gyro.as_ref().map(|g| {
        let rate = &bs.omega * &c;
        let e: Vec<f64> = g.iter().zip(rate.iter()).map(|(g, r)| g - r).collect();
        let bias = e.iter().sum::<f64>() / n as f64;
        let rms = (e.iter().map(|v| (v - bias).powi(2)).sum::<f64>() / n as f64).sqrt();
        GyroCheck { bias, rms }
    });
    Ok(Fit {
        method: Method::Angle,
        a: cfg.j * p,
        b,
        se_a: cfg.j * se_p,
        se_b,
        time_constant: 1.0 / p,
        pole: p,
        rms: (rss / n as f64).sqrt(),
        max_abs: res.amax(),
        residual_unit: "deg",
        r2: r_squared(rss, tss),
        n,
        residuals: n,
        ts,
        j: cfg.j,
        l: cfg.l,
        initial: Some([c[1], c[2], c[3]]),
        gyro,
    })
}

/// Brent's minimization of `f` on [a, b] (golden section with parabolic steps) to absolute
/// tolerance `tol` in x. Returns (x, f(x)).
fn brent(f: impl Fn(f64) -> f64, mut a: f64, mut b: f64, tol: f64, max_iter: usize) -> (f64, f64) {
    const GOLD: f64 = 0.381_966_011_250_105_1; // (3 - sqrt 5) / 2
    let mut x = a + GOLD * (b - a);
    let (mut w, mut v) = (x, x);
    let mut fx = f(x);
    let (mut fw, mut fv) = (fx, fx);
    // d: the last step; e: the step before it (a parabolic step must be under half of it).
    let (mut d, mut e) = (0.0f64, 0.0f64);
    for _ in 0..max_iter {
        let m = 0.5 * (a + b);
        let tol2 = 2.0 * tol;
        if (x - m).abs() <= tol2 - 0.5 * (b - a) {
            break;
        }
        let mut golden = true;
        if e.abs() > tol {
            let r = (x - w) * (fx - fv);
            let q0 = (x - v) * (fx - fw);
            let mut p = (x - v) * q0 - (x - w) * r;
            let mut q = 2.0 * (q0 - r);
            if q > 0.0 {
                p = -p;
            } else {
                q = -q;
            }
            let e_prev = e;
            e = d;
            if p.abs() < (0.5 * q * e_prev).abs() && p > q * (a - x) && p < q * (b - x) {
                d = p / q;
                let u = x + d;
                if u - a < tol2 || b - u < tol2 {
                    d = tol.copysign(m - x);
                }
                golden = false;
            }
        }
        if golden {
            e = if x >= m { a - x } else { b - x };
            d = GOLD * e;
        }
        let u = if d.abs() >= tol {
            x + d
        } else {
            x + tol.copysign(d)
        };
        let fu = f(u);
        if fu <= fx {
            if u >= x {
                a = x;
            } else {
                b = x;
            }
            (v, fv) = (w, fw);
            (w, fw) = (x, fx);
            (x, fx) = (u, fu);
        } else {
            if u < x {
                a = u;
            } else {
                b = u;
            }
            if fu <= fw || w == x {
                (v, fv) = (w, fw);
                (w, fw) = (u, fu);
            } else if fu <= fv || v == x || v == w {
                (v, fv) = (u, fu);
            }
        }
    }
    (x, fx)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::Plant;
    use crate::rng::Rng;

    const TS: f64 = crate::TS_PAPER;

    /// Table 2 with a scaled by 1.3 and b by 0.8.
    fn truth() -> RigParams {
        let d = RigParams::default();
        RigParams {
            a: 1.3 * d.a,
            b: 0.8 * d.b,
            ..d
        }
    }

    /// A thrust test on the exact plant: `hold` s at `base`, then the PWM pair `step` added,
    /// `n` rows, starting at rig time `t0`. Unquantized, noiseless.
    fn record(p: RigParams, base: f64, step: [f64; 2], hold: f64, n: usize, t0: f64) -> Record {
        let mut pl = Plant::new(p, TS).expect("plant");
        let mut r = Record {
            thrust_r: Some(vec![]),
            thrust_l: Some(vec![]),
            gyro: Some(vec![]),
            ..Default::default()
        };
        for i in 0..n {
            let t = i as f64 * TS;
            let on = if t >= hold - 1e-9 { 1.0 } else { 0.0 };
            let u = [base + on * step[0], base + on * step[1]];
            let s = pl.state();
            r.t.push(t0 + t);
            r.pwm_r.push(u[0]);
            r.pwm_l.push(u[1]);
            r.theta.push(s.theta);
            for (col, v) in [
                (&mut r.gyro, s.omega),
                (&mut r.thrust_r, s.thrust_r),
                (&mut r.thrust_l, s.thrust_l),
            ] {
                if let Some(c) = col {
                    c.push(v);
                }
            }
            pl.step(u[0], u[1]);
        }
        r
    }

    fn angle_only(mut r: Record) -> Record {
        r.thrust_r = None;
        r.thrust_l = None;
        r
    }

    fn rel(x: f64, want: f64) -> f64 {
        (x / want - 1.0).abs()
    }

    #[test]
    fn angle_path_recovers_a_and_b_from_noiseless_data() {
        let p = truth();
        // One motor stepping, rig time far from zero; then both stepping at once (only the
        // difference moves the bar), from a base that is not u_nom.
        for (base, step, t0) in [(50.0, [4.0, 0.0], 123.4), (55.0, [3.0, -2.0], 0.0)] {
            let r = angle_only(record(p, base, step, 1.0, 124, t0));
            let f = identify(&r, &IdentConfig::default()).expect("fit");
            assert_eq!(f.method, Method::Angle);
            assert!(rel(f.a, p.a) < 1e-6, "a = {} want {}", f.a, p.a);
            assert!(rel(f.b, p.b) < 1e-6, "b = {} want {}", f.b, p.b);
            assert!(rel(f.time_constant, p.j / p.a) < 1e-6);
            assert_eq!(f.n, 124);
            assert!((f.ts - TS).abs() < 1e-12);
            assert!(f.rms < 1e-6 && f.max_abs < 1e-5, "rms {}", f.rms);
            assert!(f.r2 > 1.0 - 1e-12);
            let init = f.initial.expect("initial");
            assert!(init.iter().all(|v| v.abs() < 1e-6), "{init:?}");
            let g = f.gyro.expect("gyro check");
            assert!(g.bias.abs() < 1e-5 && g.rms < 1e-5, "{g:?}");
        }
    }

    #[test]
    fn angle_path_fits_a_moving_start_and_other_j_l() {
        // The bar already turning and the thrusts unequal at the first row: the initial state
        // is part of the fit. J and l other than Table 2's.
        let p = RigParams {
            j: 0.03,
            l: 0.2,
            ..truth()
        };
        let mut pl = Plant::new(p, TS).expect("plant");
        pl.set_raw_state([2.0, -5.0, 3.4, 3.0], [50.0; 2]);
        let mut r = Record::default();
        for i in 0..150 {
            let u = if i >= 30 { [50.0, 54.0] } else { [50.0, 50.0] };
            r.t.push(i as f64 * TS);
            r.pwm_r.push(u[0]);
            r.pwm_l.push(u[1]);
            r.theta.push(pl.state().theta);
            pl.step(u[0], u[1]);
        }
        let f = identify(&r, &IdentConfig { j: 0.03, l: 0.2 }).expect("fit");
        assert!(rel(f.a, p.a) < 1e-6 && rel(f.b, p.b) < 1e-6, "{f:?}");
        let init = f.initial.expect("initial");
        assert!((init[0] - 2.0).abs() < 1e-6 && (init[1] + 5.0).abs() < 1e-6);
        assert!((init[2] - 0.4).abs() < 1e-6, "{init:?}");
    }

    #[test]
    fn thrust_path_recovers_a_and_b_exactly() {
        let p = truth();
        let r = record(p, 50.0, [0.0, 6.0], 1.0, 100, 7.0);
        let f = identify(&r, &IdentConfig::default()).expect("fit");
        assert_eq!(f.method, Method::Thrust);
        assert!(rel(f.a, p.a) < 1e-9, "a = {} want {}", f.a, p.a);
        assert!(rel(f.b, p.b) < 1e-9, "b = {} want {}", f.b, p.b);
        assert_eq!((f.n, f.residuals), (100, 2 * 99));
        assert!(f.r2 > 1.0 - 1e-12);
        // The steady thrust of the identified model is the plant's.
        let fitted = RigParams {
            a: f.a,
            b: f.b,
            ..p
        };
        assert!(rel(fitted.steady_thrust(56.0), p.steady_thrust(56.0)) < 1e-9);
        // One column is enough when its motor steps...
        let mut one = r.clone();
        one.thrust_r = None;
        let f1 = identify(&one, &IdentConfig::default()).expect("fit");
        assert!(rel(f1.a, p.a) < 1e-9 && rel(f1.b, p.b) < 1e-9);
        // ...and refused when only the other motor does.
        let mut other = r;
        other.thrust_l = None;
        let e = identify(&other, &IdentConfig::default()).unwrap_err();
        assert!(matches!(e, IdentError::Unexcited(_)), "{e}");
        assert!(e.to_string().contains("pwm_r never changes"), "{e}");
    }

    #[test]
    fn thrust_standard_errors_match_the_spread_of_noisy_fits() {
        let p = truth();
        let clean = record(p, 50.0, [5.0, 0.0], 1.0, 120, 0.0);
        let mut rng = Rng::new(7);
        let (mut a, mut b, mut se_a, mut se_b) = (vec![], vec![], 0.0, 0.0);
        let runs = 40;
        for _ in 0..runs {
            let mut r = clean.clone();
            for c in [&mut r.thrust_r, &mut r.thrust_l].into_iter().flatten() {
                c.iter_mut().for_each(|v| *v += 0.01 * rng.gaussian());
            }
            let f = identify(&r, &IdentConfig::default()).expect("fit");
            a.push(f.a);
            b.push(f.b);
            se_a += f.se_a / runs as f64;
            se_b += f.se_b / runs as f64;
        }
        let sd = |x: &[f64]| {
            let m = x.iter().sum::<f64>() / x.len() as f64;
            (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (x.len() - 1) as f64).sqrt()
        };
        // Errors-in-variables bias aside, the predicted and the observed spread agree.
        let (ra, rb) = (sd(&a) / se_a, sd(&b) / se_b);
        assert!(
            (0.6..1.6).contains(&ra),
            "a: spread {} vs se {se_a}",
            sd(&a)
        );
        assert!(
            (0.6..1.6).contains(&rb),
            "b: spread {} vs se {se_b}",
            sd(&b)
        );
    }

    #[test]
    fn angle_standard_errors_match_the_spread_of_noisy_fits() {
        let p = truth();
        let clean = angle_only(record(p, 50.0, [4.0, 0.0], 1.0, 120, 0.0));
        let mut rng = Rng::new(11);
        let (mut a, mut b, mut se_a, mut se_b) = (vec![], vec![], 0.0, 0.0);
        let runs = 40;
        for _ in 0..runs {
            let mut r = clean.clone();
            r.theta.iter_mut().for_each(|v| *v += 0.05 * rng.gaussian());
            let f = identify(&r, &IdentConfig::default()).expect("fit");
            a.push(f.a);
            b.push(f.b);
            se_a += f.se_a / runs as f64;
            se_b += f.se_b / runs as f64;
            assert!((f.rms - 0.05).abs() < 0.01, "rms {}", f.rms);
        }
        let sd = |x: &[f64]| {
            let m = x.iter().sum::<f64>() / x.len() as f64;
            (x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (x.len() - 1) as f64).sqrt()
        };
        let (ra, rb) = (sd(&a) / se_a, sd(&b) / se_b);
        assert!(
            (0.6..1.6).contains(&ra),
            "a: spread {} vs se {se_a}",
            sd(&a)
        );
        assert!(
            (0.6..1.6).contains(&rb),
            "b: spread {} vs se {se_b}",
            sd(&b)
        );
        // And the estimates scatter about the truth.
        let mean_a = a.iter().sum::<f64>() / runs as f64;
        assert!(
            (mean_a - p.a).abs() < 4.0 * se_a,
            "mean a {mean_a} vs {}",
            p.a
        );
    }

    fn err(r: &Record) -> IdentError {
        identify(r, &IdentConfig::default()).unwrap_err()
    }

    #[test]
    fn bad_records_are_refused_naming_column_and_row() {
        let mut good = angle_only(record(truth(), 50.0, [4.0, 0.0], 1.0, 80, 0.0));
        good.gyro = None;
        let mut r = good.clone();
        r.theta[17] = f64::NAN;
        let e = err(&r);
        assert_eq!(e.row(), Some(17));
        assert_eq!(
            e.to_string(),
            "column 'theta_deg', data row 18: NaN is not a finite number"
        );
        let mut r = good.clone();
        r.pwm_l[3] = f64::INFINITY;
        assert!(
            err(&r)
                .to_string()
                .starts_with("column 'pwm_l', data row 4:")
        );
        let mut r = good.clone();
        r.t[40] = r.t[39];
        let e = err(&r);
        assert_eq!(e.row(), Some(40));
        assert!(e.to_string().contains("time must increase"), "{e}");
        let mut r = good.clone();
        r.t[40] += 0.3 * TS;
        let e = err(&r);
        assert!(e.to_string().contains("uniform sampling"), "{e}");
        // A missing row is a non-uniform step too.
        let mut r = good.clone();
        for v in [&mut r.t, &mut r.pwm_r, &mut r.pwm_l, &mut r.theta] {
            v.remove(50);
        }
        assert!(err(&r).to_string().contains("uniform sampling"));
        let mut r = good.clone();
        r.pwm_r.pop();
        assert_eq!(
            err(&r).to_string(),
            "column 'pwm_r' has 79 values, column 't_s' has 80"
        );
        let mut r = good.clone();
        for v in [&mut r.t, &mut r.pwm_r, &mut r.pwm_l, &mut r.theta] {
            v.truncate(MIN_SAMPLES - 1);
        }
        assert_eq!(err(&r), IdentError::TooFew { n: 19, min: 20 });
        let e = identify(&good, &IdentConfig { j: 0.0, l: 0.25 }).unwrap_err();
        assert!(e.to_string().starts_with("J = 0"), "{e}");
    }

    #[test]
    fn unexcited_records_are_refused() {
        // No step at all.
        let r = angle_only(record(truth(), 50.0, [0.0, 0.0], 1.0, 80, 0.0));
        let e = err(&r);
        assert!(matches!(e, IdentError::Unexcited(_)), "{e}");
        assert!(
            e.to_string().contains("pwm_r - pwm_l is constant (0)"),
            "{e}"
        );
        // Both motors stepping together: the bar feels nothing.
        let r = angle_only(record(truth(), 50.0, [5.0, 5.0], 1.0, 80, 0.0));
        assert!(matches!(err(&r), IdentError::Unexcited(_)));
        // A step too close to the end.
        let r = angle_only(record(truth(), 50.0, [5.0, 0.0], 75.0 * TS, 80, 0.0));
        assert!(
            err(&r).to_string().contains("need at least 10"),
            "{}",
            err(&r)
        );
        // Only the last row's PWM changes: it acts after the record.
        let mut r = angle_only(record(truth(), 50.0, [0.0, 0.0], 1.0, 80, 0.0));
        r.pwm_r[79] = 60.0;
        assert!(matches!(err(&r), IdentError::Unexcited(_)));
        // With thrust columns, no step either.
        let r = record(truth(), 50.0, [0.0, 0.0], 1.0, 80, 0.0);
        assert!(matches!(err(&r), IdentError::Unexcited(_)));
    }

    #[test]
    fn unresolved_lag_and_wrong_sign_are_refused() {
        // A pure double integrator of the PWM (thrust follows at once) has its optimum at the
        // upper pole bound.
        let mut r = Record::default();
        let (mut th, mut om) = (0.0, 0.0);
        for i in 0..100 {
            let u = if i >= 40 { 3.0 } else { 0.0 };
            r.t.push(i as f64 * TS);
            r.pwm_r.push(50.0 + u);
            r.pwm_l.push(50.0);
            r.theta.push(th);
            th += om * TS + 0.5 * 10.0 * u * TS * TS;
            om += 10.0 * u * TS;
        }
        let e = err(&r);
        assert!(e.to_string().contains("search bound"), "{e}");
        // The encoder counting the other way.
        let mut r = angle_only(record(truth(), 50.0, [4.0, 0.0], 1.0, 80, 0.0));
        r.theta.iter_mut().for_each(|v| *v = -*v);
        assert!(err(&r).to_string().contains("b = -"), "{}", err(&r));
    }

    #[test]
    fn brent_finds_a_parabola_minimum_and_a_kink() {
        let (x, fx) = brent(|x| (x - 1.234_567).powi(2) + 3.0, 0.0, 5.0, 1e-10, 200);
        assert!((x - 1.234_567).abs() < 1e-8 && (fx - 3.0).abs() < 1e-12);
        let (x, _) = brent(|x: f64| (x + 0.75).abs(), -2.0, 1.0, 1e-10, 200);
        assert!((x + 0.75).abs() < 1e-8, "{x}");
    }
}
