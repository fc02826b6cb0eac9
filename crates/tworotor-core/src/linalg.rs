//! Small linear-systems tools: exact zero-order-hold discretization, polynomials and their roots,
//! and step responses of rational transfer functions.
//!
//! Polynomials are coefficient vectors in ascending powers: `[c0, c1, ..., cn]` is
//! c0 + c1 s + ... + cn s^n.

use nalgebra::{Complex, DMatrix, DVector};

/// Exact ZOH discretization of x' = A x + B u over `dt`: returns (Phi, Gamma) with
/// x[k+1] = Phi x[k] + Gamma u[k], from the exponential of the augmented matrix [[A, B], [0, 0]].
pub fn zoh(a: &DMatrix<f64>, b: &DMatrix<f64>, dt: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = a.nrows();
    let m = b.ncols();
    let mut aug = DMatrix::<f64>::zeros(n + m, n + m);
    aug.view_mut((0, 0), (n, n)).copy_from(&(a * dt));
    aug.view_mut((0, n), (n, m)).copy_from(&(b * dt));
    let e = aug.exp();
    (
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    )
}

/// Product of two polynomials.
pub fn poly_mul(p: &[f64], q: &[f64]) -> Vec<f64> {
    if p.is_empty() || q.is_empty() {
        return Vec::new();
    }
    let mut r = vec![0.0; p.len() + q.len() - 1];
    for (i, &pi) in p.iter().enumerate() {
        for (j, &qj) in q.iter().enumerate() {
            r[i + j] += pi * qj;
        }
    }
    r
}

/// Sum of two polynomials.
pub fn poly_add(p: &[f64], q: &[f64]) -> Vec<f64> {
    let mut r = vec![0.0; p.len().max(q.len())];
    for (i, &v) in p.iter().enumerate() {
        r[i] += v;
    }
    for (i, &v) in q.iter().enumerate() {
        r[i] += v;
    }
    r
}

/// Drops leading (highest-power) zero coefficients.
fn trim(p: &[f64]) -> &[f64] {
    let mut n = p.len();
    while n > 1 && p[n - 1] == 0.0 {
        n -= 1;
    }
    &p[..n]
}

/// Value of a polynomial at a complex point.
pub fn poly_eval_c(p: &[f64], s: Complex<f64>) -> Complex<f64> {
    p.iter()
        .rev()
        .fold(Complex::new(0.0, 0.0), |acc, &c| acc * s + c)
}

/// Roots of a polynomial, as the eigenvalues of its companion matrix, sorted by modulus and then
/// imaginary part.
pub fn roots(p: &[f64]) -> Vec<Complex<f64>> {
    let p = trim(p);
    let n = p.len().saturating_sub(1);
    if n == 0 {
        return Vec::new();
    }
    let lead = p[n];
    let mut c = DMatrix::<f64>::zeros(n, n);
    for i in 1..n {
        c[(i, i - 1)] = 1.0;
    }
    for i in 0..n {
        c[(i, n - 1)] = -p[i] / lead;
    }
    let mut r: Vec<Complex<f64>> = c.complex_eigenvalues().iter().copied().collect();
    r.sort_by(|x, y| x.norm().total_cmp(&y.norm()).then(x.im.total_cmp(&y.im)));
    r
}

/// A strictly proper or biproper transfer function num(s)/den(s) in controllable canonical
/// state-space form (den normalized to monic). Returns (A, B, C, D).
pub fn tf_to_ss(num: &[f64], den: &[f64]) -> (DMatrix<f64>, DMatrix<f64>, DVector<f64>, f64) {
    let den = trim(den);
    let n = den.len() - 1;
    let lead = den[n];
    let d: Vec<f64> = den.iter().map(|c| c / lead).collect();
    let mut nm: Vec<f64> = num.iter().map(|c| c / lead).collect();
    nm.resize(n + 1, 0.0);
    let dff = nm[n];
    let mut a = DMatrix::<f64>::zeros(n, n);
    for i in 0..n.saturating_sub(1) {
        a[(i, i + 1)] = 1.0;
    }
    for j in 0..n {
        a[(n - 1, j)] = -d[j];
    }
    let mut b = DMatrix::<f64>::zeros(n, 1);
    b[(n - 1, 0)] = 1.0;
    let c = DVector::from_iterator(n, (0..n).map(|j| nm[j] - dff * d[j]));
    (a, b, c, dff)
}

/// Unit step response of num(s)/den(s), sampled exactly every `dt` for `n` samples (sample 0 is
/// t = 0).
pub fn step_response(num: &[f64], den: &[f64], dt: f64, n: usize) -> Vec<f64> {
    let (a, b, c, d) = tf_to_ss(num, den);
    let (phi, gam) = zoh(&a, &b, dt);
    let mut x = DVector::<f64>::zeros(a.nrows());
    let gam = gam.column(0).into_owned();
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        out.push(c.dot(&x) + d);
        x = &phi * &x + &gam;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zoh_of_an_integrator_chain_is_exact() {
        // x1' = x2, x2' = u: Phi = [[1, h], [0, 1]], Gamma = [h^2/2, h].
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let (phi, gam) = zoh(&a, &b, 0.1);
        assert!((phi[(0, 1)] - 0.1).abs() < 1e-15);
        assert!((gam[(0, 0)] - 0.005).abs() < 1e-15);
        assert!((gam[(1, 0)] - 0.1).abs() < 1e-15);
    }

    #[test]
    fn roots_of_known_polynomial() {
        // (s + 1)(s + 2)(s^2 + 2 s + 5) -> -1, -2, -1 +- 2j
        let p = poly_mul(&poly_mul(&[1.0, 1.0], &[2.0, 1.0]), &[5.0, 2.0, 1.0]);
        let r = roots(&p);
        assert_eq!(r.len(), 4);
        for want in [(-2.0, 0.0), (-1.0, -2.0), (-1.0, 0.0), (-1.0, 2.0)] {
            let w = Complex::new(want.0, want.1);
            let d = r
                .iter()
                .map(|z| (z - w).norm())
                .fold(f64::INFINITY, f64::min);
            assert!(d < 1e-9, "{w} not among {r:?}");
        }
    }

    #[test]
    fn step_response_of_first_order_lag() {
        // 3/(s + 3): y = 1 - exp(-3t)
        let y = step_response(&[3.0], &[3.0, 1.0], 0.01, 101);
        for (k, v) in y.iter().enumerate() {
            let t = k as f64 * 0.01;
            assert!((v - (1.0 - (-3.0 * t).exp())).abs() < 1e-12);
        }
    }
}
