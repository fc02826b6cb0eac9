//! Attitude estimators that fuse the accelerometer inclination y_a (deg) with the gyro rate y_g
//! (deg/s), all behind the [`Estimator`] trait, sampled at a fixed period Ts.
//!
//! Discretizations (each documented in ARCHITECTURE.md too):
//! - **Complementary filter** (paper 3.1), G_c = a_c/(s + a_c): the pole is matched,
//!   phi = exp(-a_c Ts), and the gyro path integrates by backward Euler:
//!   theta_k = phi (theta_{k-1} + Ts y_g,k) + (1 - phi) y_a,k. With y_g the backward difference
//!   of the truth, the error obeys e_k = phi e_{k-1}: the two paths are exactly complementary.
//! - **Kalman filter** (paper 3.2), x = [theta, theta'], theta'' white with continuous intensity
//!   Q ((deg/s^2)^2 s): F = [[1, Ts], [0, 1]], Qd = Q [[Ts^3/3, Ts^2/2], [Ts^2/2, Ts]], H = I,
//!   R = diag(R_a, R_g) as per-sample variances (that is how Fig. 7 measured them).
//! - **Indirect Kalman filter** (paper 3.3, Fig. 9): the gyro integral theta_i is corrected by a
//!   constant gain K on z = theta_i - y_a. The error delta theta is a random walk driven by the
//!   integrated gyro noise (variance q = R_g Ts^2 per sample) and z measures it with variance
//!   R_a, so K is the scalar steady-state Kalman gain: P- = (q + sqrt(q^2 + 4 q R_a))/2,
//!   K = P-/(P- + R_a). Written in the error-state-reset form, which is algebraically Fig. 9.
//! - **Bias Kalman filter** (ours, Foxlin's separate-bias form), x = [theta, b]:
//!   theta_k = theta_{k-1} + Ts (y_g,k - b_{k-1}), b_k = b_{k-1}; Qd = diag(R_g Ts^2, q_bias Ts),
//!   H = [1, 0], R = R_a. Default q_bias = R_g / 100 s: the bias may wander by about one gyro
//!   noise standard deviation in 100 s. The initial bias variance is `bias_p0`.
//!
//! The Kalman filters propagate their covariance (starting from diag(R_a, R_g) or
//! diag(R_a, bias_p0)), so their gains converge to the discrete Riccati solution.
//! `update` never fails: a non-finite y_a skips the accelerometer correction; a non-finite y_g is
//! replaced by the last finite one in the filters that integrate the gyro (and skips the rate
//! correction in the Kalman filter, which predicts the rate itself). Both are reported in
//! [`Estimate::rejected`].

use super::{ConfigError, check, sample_period};

/// Which estimator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FilterKind {
    /// Complementary filter.
    Cf,
    /// The paper's Kalman filter.
    Kf,
    /// The paper's indirect Kalman filter.
    Ikf,
    /// Our bias-estimating Kalman filter.
    Bkf,
}

impl FilterKind {
    /// All kinds, in their integer-code order.
    pub const ALL: [FilterKind; 4] = [
        FilterKind::Cf,
        FilterKind::Kf,
        FilterKind::Ikf,
        FilterKind::Bkf,
    ];

    /// The short name used by the CLI (`cf`, `kf`, `ikf`, `bkf`).
    pub fn name(self) -> &'static str {
        match self {
            FilterKind::Cf => "cf",
            FilterKind::Kf => "kf",
            FilterKind::Ikf => "ikf",
            FilterKind::Bkf => "bkf",
        }
    }

    /// The integer code used by the FMU's `filter` parameter.
    pub fn code(self) -> i32 {
        self as i32
    }

    /// The long name (`complementary`, `kalman`, `indirect-kalman`, `bias-kalman`; the proto's
    /// enum names, read by [`crate::names::normalize`]).
    pub fn long_name(self) -> &'static str {
        match self {
            FilterKind::Cf => "complementary",
            FilterKind::Kf => "kalman",
            FilterKind::Ikf => "indirect-kalman",
            FilterKind::Bkf => "bias-kalman",
        }
    }

    /// Parses any name of [`crate::names::FILTER_NAMES`].
    pub fn parse(s: &str) -> Result<Self, ConfigError> {
        crate::names::lookup(&crate::names::FILTER_NAMES, s).ok_or_else(|| {
            ConfigError::Invalid(format!("unknown filter '{s}': expected cf, kf, ikf or bkf"))
        })
    }

    /// From the FMU's integer code.
    pub fn from_code(c: i32) -> Result<Self, ConfigError> {
        FilterKind::ALL
            .get(usize::try_from(c).unwrap_or(usize::MAX))
            .copied()
            .ok_or_else(|| {
                ConfigError::Invalid(format!(
                    "filter = {c} is out of range: must be 0, 1, 2 or 3"
                ))
            })
    }
}

/// Every tunable of every filter; a filter reads the ones it uses.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct FilterParams {
    /// Complementary filter corner a_c (rad/s).
    pub a_c: f64,
    /// Kalman filter process noise intensity Q ((deg/s^2)^2 s).
    pub q: f64,
    /// Accelerometer noise variance R_a (deg^2).
    pub r_a: f64,
    /// Gyro noise variance R_g ((deg/s)^2).
    pub r_g: f64,
    /// Bias random-walk intensity ((deg/s)^2/s); `None` means the default R_g / 100 s.
    pub q_bias: Option<f64>,
    /// Initial bias variance of the bias filter ((deg/s)^2).
    pub bias_p0: f64,
}

impl Default for FilterParams {
    fn default() -> Self {
        FilterParams {
            a_c: 5.3,
            q: 50_000.0,
            r_a: crate::paper::R_A,
            r_g: crate::paper::R_G,
            q_bias: None,
            bias_p0: 10.0,
        }
    }
}

impl FilterParams {
    /// The bias random-walk intensity in force.
    pub fn q_bias(&self) -> f64 {
        self.q_bias.unwrap_or(self.r_g / 100.0)
    }
}

/// A validated filter choice: the kind and its parameters.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FilterConfig {
    /// Which filter.
    pub kind: FilterKind,
    /// Its parameters.
    pub params: FilterParams,
}

impl FilterConfig {
    /// A filter from the CLI's options (`--filter`, `--a-c`, `--q`, `--r-a`, `--r-g`,
    /// `--q-bias`; the Python module's keywords of the same names), unset ones at their
    /// defaults, validated.
    pub fn from_options(
        kind: &str,
        a_c: Option<f64>,
        q: Option<f64>,
        r_a: Option<f64>,
        r_g: Option<f64>,
        q_bias: Option<f64>,
    ) -> Result<Self, ConfigError> {
        let d = FilterParams::default();
        let cfg = FilterConfig {
            kind: FilterKind::parse(kind)?,
            params: FilterParams {
                a_c: a_c.unwrap_or(d.a_c),
                q: q.unwrap_or(d.q),
                r_a: r_a.unwrap_or(d.r_a),
                r_g: r_g.unwrap_or(d.r_g),
                q_bias,
                bias_p0: d.bias_p0,
            },
        };
        cfg.validate()?;
        Ok(cfg)
    }

    /// The kind with its documented defaults.
    pub fn default_for(kind: FilterKind) -> Self {
        FilterConfig {
            kind,
            params: FilterParams::default(),
        }
    }

    /// Checks the parameters this kind uses.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let p = &self.params;
        // Lower bounds keep the Kalman arithmetic away from subnormal numbers, which the fuzzer
        // showed can make a gain infinite; no sensor has a variance below 1e-9 deg^2.
        let var = |name, v| {
            check(
                name,
                v,
                |v| (1e-9..=1e9).contains(&v),
                "must be in [1e-9, 1e9]",
            )
        };
        match self.kind {
            FilterKind::Cf => {
                check(
                    "a_c",
                    p.a_c,
                    |v| (1e-6..=1e4).contains(&v),
                    "must be in [1e-6, 1e4] rad/s",
                )?;
            }
            FilterKind::Kf => {
                check(
                    "kf_q",
                    p.q,
                    |v| (1e-9..=1e12).contains(&v),
                    "must be in [1e-9, 1e12]",
                )?;
                var("r_a", p.r_a)?;
                var("r_g", p.r_g)?;
            }
            FilterKind::Ikf => {
                var("r_a", p.r_a)?;
                var("r_g", p.r_g)?;
            }
            FilterKind::Bkf => {
                var("r_a", p.r_a)?;
                var("r_g", p.r_g)?;
                if let Some(q) = p.q_bias {
                    check(
                        "q_bias",
                        q,
                        |v| (0.0..=1e6).contains(&v),
                        "must be in [0, 1e6]",
                    )?;
                }
                check(
                    "bias_p0",
                    p.bias_p0,
                    |v| (0.0..=1e9).contains(&v),
                    "must be in [0, 1e9]",
                )?;
            }
        }
        Ok(())
    }

    /// Builds the filter for sample period `ts`, at rest at zero.
    pub fn build(&self, ts: f64) -> Result<Filter, ConfigError> {
        self.validate()?;
        sample_period(ts)?;
        let p = &self.params;
        Ok(match self.kind {
            FilterKind::Cf => Filter::Fusion(Fusion::new(*self, ts, 1.0 - (-p.a_c * ts).exp())),
            FilterKind::Ikf => {
                let q = p.r_g * ts * ts;
                let pm = (q + (q * q + 4.0 * q * p.r_a).sqrt()) / 2.0;
                Filter::Fusion(Fusion::new(*self, ts, pm / (pm + p.r_a)))
            }
            FilterKind::Kf => Filter::Kalman(Kalman::new(*self, ts)),
            FilterKind::Bkf => Filter::Bias(BiasKalman::new(*self, ts)),
        })
    }
}

/// Bit of [`Estimate::rejected`]: y_a was not finite.
pub const REJECTED_ACCEL: u8 = 1;
/// Bit of [`Estimate::rejected`]: y_g was not finite.
pub const REJECTED_GYRO: u8 = 2;

/// An estimator's output.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Estimate {
    /// Angle (deg).
    pub theta: f64,
    /// Rate (deg/s): the bias-corrected gyro, or the Kalman filter's rate state.
    pub rate: f64,
    /// Gyro bias (deg/s); 0 for filters that do not estimate it.
    pub bias: f64,
    /// Which inputs of this update were rejected as non-finite ([`REJECTED_ACCEL`],
    /// [`REJECTED_GYRO`]).
    pub rejected: u8,
}

/// The common interface of the estimators.
pub trait Estimator {
    /// Folds in one sample and returns the new estimate. Never fails.
    fn update(&mut self, y_a: f64, y_g: f64) -> Estimate;
    /// The current estimate.
    fn estimate(&self) -> Estimate;
    /// Restarts from `e` (angle, rate, bias): this is how switching filters stays bumpless.
    fn start_from(&mut self, e: Estimate);
    /// The configuration it was built from.
    fn config(&self) -> FilterConfig;
}

/// First-order fusion theta_k = (1 - g)(theta_{k-1} + Ts y_g) + g y_a: the complementary filter
/// (g = 1 - exp(-a_c Ts)) and the indirect Kalman filter (g = K).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Fusion {
    cfg: FilterConfig,
    ts: f64,
    g: f64,
    theta: f64,
    last_g: f64,
    rejected: u8,
}

impl Fusion {
    fn new(cfg: FilterConfig, ts: f64, g: f64) -> Self {
        Fusion {
            cfg,
            ts,
            g,
            theta: 0.0,
            last_g: 0.0,
            rejected: 0,
        }
    }

    /// The weight of the accelerometer in each update (1 - phi, or K).
    pub fn gain(&self) -> f64 {
        self.g
    }
}

impl Estimator for Fusion {
    #[inline]
    fn update(&mut self, y_a: f64, y_g: f64) -> Estimate {
        self.rejected = 0;
        if y_g.is_finite() {
            self.last_g = y_g;
        } else {
            self.rejected |= REJECTED_GYRO;
        }
        let pred = self.theta + self.ts * self.last_g;
        self.theta = if y_a.is_finite() {
            pred + self.g * (y_a - pred)
        } else {
            self.rejected |= REJECTED_ACCEL;
            pred
        };
        self.estimate()
    }

    fn estimate(&self) -> Estimate {
        Estimate {
            theta: self.theta,
            rate: self.last_g,
            bias: 0.0,
            rejected: self.rejected,
        }
    }

    fn start_from(&mut self, e: Estimate) {
        self.theta = e.theta;
        self.last_g = e.rate + e.bias;
    }

    fn config(&self) -> FilterConfig {
        self.cfg
    }
}

/// The paper's two-state Kalman filter, state [theta, theta'].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Kalman {
    cfg: FilterConfig,
    ts: f64,
    qd: [f64; 3],
    r: [f64; 2],
    x: [f64; 2],
    /// Covariance [p00, p01, p11].
    p: [f64; 3],
    k: [[f64; 2]; 2],
    last_g: f64,
    rejected: u8,
}

impl Kalman {
    fn new(cfg: FilterConfig, ts: f64) -> Self {
        let q = cfg.params.q;
        let (r_a, r_g) = (cfg.params.r_a, cfg.params.r_g);
        Kalman {
            cfg,
            ts,
            qd: [q * ts.powi(3) / 3.0, q * ts * ts / 2.0, q * ts],
            r: [r_a, r_g],
            x: [0.0; 2],
            p: [r_a, 0.0, r_g],
            k: [[0.0; 2]; 2],
            last_g: 0.0,
            rejected: 0,
        }
    }

    /// The gain of the last update, K[i][j] from measurement j to state i.
    pub fn gain(&self) -> [[f64; 2]; 2] {
        self.k
    }

    /// The covariance after the last update, [p00, p01, p11].
    pub fn covariance(&self) -> [f64; 3] {
        self.p
    }
}

impl Estimator for Kalman {
    #[inline]
    fn update(&mut self, y_a: f64, y_g: f64) -> Estimate {
        let h = self.ts;
        let [p00, p01, p11] = self.p;
        // Predict: F P F' + Qd with F = [[1, h], [0, 1]].
        let m00 = p00 + 2.0 * h * p01 + h * h * p11 + self.qd[0];
        let m01 = p01 + h * p11 + self.qd[1];
        let m11 = p11 + self.qd[2];
        let x0 = self.x[0] + h * self.x[1];
        let x1 = self.x[1];
        self.rejected = 0;
        let ya_ok = y_a.is_finite();
        let yg_ok = y_g.is_finite();
        if yg_ok {
            self.last_g = y_g;
        }
        match (ya_ok, yg_ok) {
            (true, true) => {
                let s00 = m00 + self.r[0];
                let s11 = m11 + self.r[1];
                let det = s00 * s11 - m01 * m01;
                let (i00, i01, i11) = (s11 / det, -m01 / det, s00 / det);
                // K = M S^-1
                let k00 = m00 * i00 + m01 * i01;
                let k01 = m00 * i01 + m01 * i11;
                let k10 = m01 * i00 + m11 * i01;
                let k11 = m01 * i01 + m11 * i11;
                let (e0, e1) = (y_a - x0, y_g - x1);
                self.x = [x0 + k00 * e0 + k01 * e1, x1 + k10 * e0 + k11 * e1];
                // P = (I - K) M
                self.p = [
                    (1.0 - k00) * m00 - k01 * m01,
                    (1.0 - k00) * m01 - k01 * m11,
                    -k10 * m01 + (1.0 - k11) * m11,
                ];
                self.k = [[k00, k01], [k10, k11]];
            }
            (true, false) => {
                self.rejected = REJECTED_GYRO;
                let s = m00 + self.r[0];
                let (k0, k1) = (m00 / s, m01 / s);
                let e = y_a - x0;
                self.x = [x0 + k0 * e, x1 + k1 * e];
                self.p = [(1.0 - k0) * m00, (1.0 - k0) * m01, m11 - k1 * m01];
            }
            (false, true) => {
                self.rejected = REJECTED_ACCEL;
                let s = m11 + self.r[1];
                let (k0, k1) = (m01 / s, m11 / s);
                let e = y_g - x1;
                self.x = [x0 + k0 * e, x1 + k1 * e];
                self.p = [m00 - k0 * m01, (1.0 - k1) * m01, (1.0 - k1) * m11];
            }
            (false, false) => {
                self.rejected = REJECTED_ACCEL | REJECTED_GYRO;
                self.x = [x0, x1];
                self.p = [m00, m01, m11];
            }
        }
        self.estimate()
    }

    fn estimate(&self) -> Estimate {
        Estimate {
            theta: self.x[0],
            rate: self.x[1],
            bias: 0.0,
            rejected: self.rejected,
        }
    }

    fn start_from(&mut self, e: Estimate) {
        self.x = [e.theta, e.rate];
        self.last_g = e.rate + e.bias;
    }

    fn config(&self) -> FilterConfig {
        self.cfg
    }
}

/// Our bias-estimating Kalman filter, state [theta, gyro bias].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BiasKalman {
    cfg: FilterConfig,
    ts: f64,
    q: [f64; 2],
    r: f64,
    x: [f64; 2],
    p: [f64; 3],
    k: [f64; 2],
    last_g: f64,
    rejected: u8,
}

impl BiasKalman {
    fn new(cfg: FilterConfig, ts: f64) -> Self {
        let p = &cfg.params;
        BiasKalman {
            cfg,
            ts,
            q: [p.r_g * ts * ts, p.q_bias() * ts],
            r: p.r_a,
            x: [0.0; 2],
            p: [p.r_a, 0.0, p.bias_p0],
            k: [0.0; 2],
            last_g: 0.0,
            rejected: 0,
        }
    }

    /// The gain of the last update from y_a to [theta, bias].
    pub fn gain(&self) -> [f64; 2] {
        self.k
    }

    /// The covariance after the last update, [p00, p01, p11].
    pub fn covariance(&self) -> [f64; 3] {
        self.p
    }
}

impl Estimator for BiasKalman {
    #[inline]
    fn update(&mut self, y_a: f64, y_g: f64) -> Estimate {
        let h = self.ts;
        self.rejected = 0;
        if y_g.is_finite() {
            self.last_g = y_g;
        } else {
            self.rejected |= REJECTED_GYRO;
        }
        let [p00, p01, p11] = self.p;
        // Predict with F = [[1, -h], [0, 1]].
        let m00 = p00 - 2.0 * h * p01 + h * h * p11 + self.q[0];
        let m01 = p01 - h * p11;
        let m11 = p11 + self.q[1];
        let x0 = self.x[0] + h * (self.last_g - self.x[1]);
        let x1 = self.x[1];
        if y_a.is_finite() {
            let s = m00 + self.r;
            let (k0, k1) = (m00 / s, m01 / s);
            let e = y_a - x0;
            self.x = [x0 + k0 * e, x1 + k1 * e];
            self.p = [(1.0 - k0) * m00, (1.0 - k0) * m01, m11 - k1 * m01];
            self.k = [k0, k1];
        } else {
            self.rejected |= REJECTED_ACCEL;
            self.x = [x0, x1];
            self.p = [m00, m01, m11];
        }
        self.estimate()
    }

    fn estimate(&self) -> Estimate {
        Estimate {
            theta: self.x[0],
            rate: self.last_g - self.x[1],
            bias: self.x[1],
            rejected: self.rejected,
        }
    }

    fn start_from(&mut self, e: Estimate) {
        self.x = [e.theta, e.bias];
        self.last_g = e.rate + e.bias;
    }

    fn config(&self) -> FilterConfig {
        self.cfg
    }
}

/// Any of the estimators, dispatched without a vtable.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Filter {
    /// Complementary or indirect Kalman filter.
    Fusion(Fusion),
    /// The paper's Kalman filter.
    Kalman(Kalman),
    /// The bias Kalman filter.
    Bias(BiasKalman),
}

impl Filter {
    /// Replaces this filter by one built from `cfg`, started from the current estimate
    /// (bumpless). On a bad configuration the current filter is kept.
    pub fn switch_to(&mut self, cfg: FilterConfig, ts: f64) -> Result<(), ConfigError> {
        let mut next = cfg.build(ts)?;
        next.start_from(self.estimate());
        *self = next;
        Ok(())
    }
}

impl Estimator for Filter {
    #[inline]
    fn update(&mut self, y_a: f64, y_g: f64) -> Estimate {
        match self {
            Filter::Fusion(f) => f.update(y_a, y_g),
            Filter::Kalman(f) => f.update(y_a, y_g),
            Filter::Bias(f) => f.update(y_a, y_g),
        }
    }
    fn estimate(&self) -> Estimate {
        match self {
            Filter::Fusion(f) => f.estimate(),
            Filter::Kalman(f) => f.estimate(),
            Filter::Bias(f) => f.estimate(),
        }
    }
    fn start_from(&mut self, e: Estimate) {
        match self {
            Filter::Fusion(f) => f.start_from(e),
            Filter::Kalman(f) => f.start_from(e),
            Filter::Bias(f) => f.start_from(e),
        }
    }
    fn config(&self) -> FilterConfig {
        match self {
            Filter::Fusion(f) => f.config(),
            Filter::Kalman(f) => f.config(),
            Filter::Bias(f) => f.config(),
        }
    }
}

/// Runs a filter over a whole log, starting from the first sample's readings (angle y_a, rate
/// y_g, zero bias), and returns the estimated angles.
pub fn run_log(filter: &mut Filter, y_a: &[f64], y_g: &[f64]) -> Vec<Estimate> {
    if let (Some(&a), Some(&g)) = (y_a.first(), y_g.first())
        && a.is_finite()
        && g.is_finite()
    {
        filter.start_from(Estimate {
            theta: a,
            rate: g,
            bias: 0.0,
            rejected: 0,
        });
    }
    y_a.iter()
        .zip(y_g)
        .map(|(&a, &g)| filter.update(a, g))
        .collect()
}

#[cfg(test)]
mod tests {

    #[test]
    fn subnormal_variances_are_refused_and_the_smallest_allowed_stay_finite() {
        // The fuzzer found that a variance of 1e-310 made a Kalman gain infinite.
        for kind in [FilterKind::Kf, FilterKind::Ikf, FilterKind::Bkf] {
            let mut c = FilterConfig::default_for(kind);
            c.params.r_a = 1e-310;
            let e = c.validate().expect_err("subnormal r_a");
            assert!(e.to_string().contains("r_a"), "{e}");
            // At the bounds, over a rough run with large inputs, every estimate is finite.
            let mut c = FilterConfig::default_for(kind);
            c.params.r_a = 1e-9;
            c.params.r_g = 1e-9;
            c.params.q = 1e-9;
            c.params.bias_p0 = 1e9;
            let mut f = c.build(1e-4).expect("build at the bounds");
            for k in 0..2000 {
                let x = if k % 2 == 0 { 1e6 } else { -1e6 };
                let e = f.update(x, -x);
                assert!(
                    e.theta.is_finite() && e.rate.is_finite() && e.bias.is_finite(),
                    "{kind:?} step {k}: {e:?}"
                );
            }
        }
    }

    use super::*;

    fn build(kind: FilterKind) -> Filter {
        FilterConfig::default_for(kind)
            .build(0.0243)
            .expect("filter")
    }

    #[test]
    fn every_filter_tracks_a_constant_angle_from_clean_sensors() {
        for kind in FilterKind::ALL {
            let mut f = build(kind);
            let mut e = Estimate::default();
            for _ in 0..20_000 {
                e = f.update(10.0, 0.0);
            }
            assert!((e.theta - 10.0).abs() < 1e-6, "{kind:?}: {}", e.theta);
        }
    }

    #[test]
    fn bias_filter_learns_a_constant_bias() {
        let mut f = build(FilterKind::Bkf);
        let mut e = Estimate::default();
        for _ in 0..20_000 {
            e = f.update(0.0, 3.0);
        }
        assert!((e.bias - 3.0).abs() < 1e-3, "bias {}", e.bias);
        assert!(e.theta.abs() < 1e-3);
        assert!(e.rate.abs() < 1e-3);
    }

    #[test]
    fn switching_is_bumpless() {
        let mut f = build(FilterKind::Cf);
        for k in 0..100 {
            f.update(5.0 + 0.1 * k as f64, 4.1);
        }
        let before = f.estimate();
        for kind in FilterKind::ALL {
            let mut g = f.clone();
            g.switch_to(FilterConfig::default_for(kind), 0.0243)
                .expect("switch");
            assert_eq!(g.estimate().theta, before.theta, "{kind:?}");
            assert_eq!(g.config().kind, kind);
        }
    }

    #[test]
    fn non_finite_inputs_are_flagged_and_never_propagate() {
        for kind in FilterKind::ALL {
            let mut f = build(kind);
            f.update(1.0, 1.0);
            let e = f.update(f64::NAN, f64::INFINITY);
            assert_eq!(e.rejected, REJECTED_ACCEL | REJECTED_GYRO, "{kind:?}");
            assert!(e.theta.is_finite() && e.rate.is_finite(), "{kind:?}");
            let e = f.update(1.0, 1.0);
            assert_eq!(e.rejected, 0);
            assert!(e.theta.is_finite());
        }
    }

    #[test]
    fn bad_configurations_name_the_parameter() {
        let mut c = FilterConfig::default_for(FilterKind::Cf);
        c.params.a_c = f64::NAN;
        assert!(c.build(0.01).unwrap_err().to_string().contains("a_c"));
        let mut c = FilterConfig::default_for(FilterKind::Kf);
        c.params.r_g = 0.0;
        assert!(c.build(0.01).unwrap_err().to_string().contains("r_g"));
        assert!(FilterKind::from_code(4).is_err());
        assert_eq!(FilterKind::from_code(3).ok(), Some(FilterKind::Bkf));
        assert!(
            FilterKind::parse("xyz")
                .unwrap_err()
                .to_string()
                .contains("xyz")
        );
    }
}
