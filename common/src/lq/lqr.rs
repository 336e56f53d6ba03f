//! Linear-quadratic baselines: the discrete algebraic Riccati equation (DARE), the LQR gain,
//! and finite-horizon LQR by backward Riccati recursion.
//!
//! Cost convention: `Σ x'Qx + u'Ru` (thesis 4.8). The DARE
//! `P = Q + A'PA - A'PB (R + B'PB)⁻¹ B'PA` is solved by the structure-preserving doubling
//! algorithm (quadratic convergence, no eigen-decomposition); the result is checked by its
//! residual. These run at start-up, so they use dynamic matrices.
//!
//! Here, in `common`, because the controller (LQR / LQG laws, the DARE terminal cost), the
//! estimator (the filter DARE, the dual problem) and the plant (its `lqr` fallback) all need
//! them, and siblings do not import each other.

use crate::lq::discretize::Discrete;
use crate::scenario::QuadraticWeights;
use nalgebra::{DMatrix, DVector};

/// Why the DARE has no usable solution.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DareError {
    /// `R` (or an intermediate `I + G H`) is singular.
    #[error("singular matrix in the doubling iteration ({0})")]
    Singular(&'static str),
    /// The iteration did not converge (the pair is not stabilisable / detectable).
    #[error(
        "the doubling iteration did not converge in {iterations} steps (residual {residual:e})"
    )]
    NoConvergence {
        /// Steps taken.
        iterations: usize,
        /// Relative DARE residual.
        residual: f64,
    },
}

/// Relative residual of the DARE at `P` ([`dare_cross_residual`] with no cross term).
pub fn dare_residual(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> f64 {
    dare_cross_residual(a, b, q, r, &DMatrix::zeros(a.nrows(), b.ncols()), p)
}

/// Solves the DARE for the stabilising `P` (symmetric PSD).
pub fn dare(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DMatrix<f64>, DareError> {
    let n = a.nrows();
    let ri = r.clone().try_inverse().ok_or(DareError::Singular("R"))?;
    let mut ak = a.clone();
    let mut gk = b * ri * b.transpose();
    let mut hk = q.clone();
    let eye = DMatrix::<f64>::identity(n, n);
    for it in 0..200 {
        let w = &eye + &gk * &hk;
        let wi = w.try_inverse().ok_or(DareError::Singular("I + G H"))?;
        let a_next = &ak * &wi * &ak;
        let g_next = &gk + &ak * &wi * &gk * ak.transpose();
        let h_next = &hk + ak.transpose() * &hk * &wi * &ak;
        let change = (&h_next - &hk).amax() / h_next.amax().max(1e-300);
        ak = a_next;
        gk = (&g_next + g_next.transpose()) * 0.5;
        hk = (&h_next + h_next.transpose()) * 0.5;
        if change < 1e-15 || (it > 3 && change < 1e-13) {
            break;
        }
    }
    let residual = dare_residual(a, b, q, r, &hk);
    if !residual.is_finite() || residual > 1e-9 {
        return Err(DareError::NoConvergence {
            iterations: 200,
            residual,
        });
    }
    Ok(hk)
}

/// Solves the DARE of the cost `Σ x'Qx + 2 x'N u + u'Ru` (a state-input cross term `N`,
/// nx × nu) for the stabilising `P`:
/// `P = Q + A'PA - (A'PB + N)(R + B'PB)⁻¹(B'PA + N')`.
/// By the usual change of input `u = v - R⁻¹N'x` it is [`dare`] of `Ā = A - B R⁻¹ N'`,
/// `Q̄ = Q - N R⁻¹ N'` (the Schur complement of `R` in the joint weight, PSD when the joint
/// weight is); the residual is checked against the equation with `N` itself. With `N = 0` the
/// arithmetic is [`dare`]'s bit for bit.
pub fn dare_cross(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    n: &DMatrix<f64>,
) -> Result<DMatrix<f64>, DareError> {
    if n.iter().all(|v| *v == 0.0) {
        return dare(a, b, q, r);
    }
    let ri = r.clone().try_inverse().ok_or(DareError::Singular("R"))?;
    let a_bar = a - b * &ri * n.transpose();
    let q_bar = q - n * &ri * n.transpose();
    let q_bar = (&q_bar + q_bar.transpose()) * 0.5;
    let p = dare(&a_bar, b, &q_bar, r)?;
    let residual = dare_cross_residual(a, b, q, r, n, &p);
    if !residual.is_finite() || residual > 1e-9 {
        return Err(DareError::NoConvergence {
            iterations: 200,
            residual,
        });
    }
    Ok(p)
}

/// Relative residual at `P` of the DARE with cross term ([`dare_cross`]):
/// `‖Q + A'PA − G'(R + B'PB)⁻¹G − P‖_max / ‖P‖_max`, `G = B'PA + N'`.
pub fn dare_cross_residual(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    n: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> f64 {
    let g = b.transpose() * p * a + n.transpose();
    let s = r + b.transpose() * p * b;
    let Some(si) = s.try_inverse() else {
        return f64::INFINITY;
    };
    let rhs = q + a.transpose() * p * a - g.transpose() * si * &g;
    (rhs - p).amax() / p.amax().max(1e-300)
}

/// The LQR gain of the cost with cross term `Σ x'Qx + 2 x'N u + u'Ru`,
/// `K = (R + B'PB)⁻¹ (B'PA + N')` (control `u = −K x`), and its DARE solution `P`
/// ([`dare_cross`]).
pub fn lqr_cross(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    n: &DMatrix<f64>,
) -> Result<(DMatrix<f64>, DMatrix<f64>), DareError> {
    let p = dare_cross(a, b, q, r, n)?;
    let g = b.transpose() * &p * a + n.transpose();
    let k = (r + b.transpose() * &p * b)
        .try_inverse()
        .ok_or(DareError::Singular("R + B'PB"))?
        * g;
    Ok((k, p))
}

/// The LQR gain `K = (R + B'PB)⁻¹ B'PA` (control `u = -K x`) and the DARE solution `P`.
pub fn lqr(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<(DMatrix<f64>, DMatrix<f64>), DareError> {
    let p = dare(a, b, q, r)?;
    let btp = b.transpose() * &p;
    let s = (r + &btp * b)
        .try_inverse()
        .ok_or(DareError::Singular("R + B'PB"))?;
    Ok((s * btp * a, p))
}

/// The diagonal `Q`, `R` of `Σ x'Qx + u'Ru` from per-state and per-input weights.
pub fn diagonal_weights(w: &QuadraticWeights) -> (DMatrix<f64>, DMatrix<f64>) {
    (
        DMatrix::from_diagonal(&DVector::from_row_slice(&w.state_weights)),
        DMatrix::from_diagonal(&DVector::from_row_slice(&w.input_weights)),
    )
}

/// The infinite-horizon LQR gain `K` (`u = -K x`) of the diagonal weights `w` on the discrete
/// model `d`: the one function that turns weights into a gain (the `lqr` / `lqg` laws and the
/// plant's `lqr` fallback).
pub fn gain_from_weights(d: &Discrete, w: &QuadraticWeights) -> Result<DMatrix<f64>, DareError> {
    let (q, r) = diagonal_weights(w);
    lqr(&d.a, &d.b, &q, &r).map(|(k, _)| k)
}

/// The DARE solution `P` of the diagonal weights `w` on `d` (a `[terminal] kind = "dare"` cost).
pub fn dare_from_weights(d: &Discrete, w: &QuadraticWeights) -> Result<DMatrix<f64>, DareError> {
    let (q, r) = diagonal_weights(w);
    dare(&d.a, &d.b, &q, &r)
}

/// Finite-horizon LQR by backward Riccati recursion from `P_N = p_n`: returns the gains
/// `K_0..K_{N-1}` (`u_k = -K_k x_k`) and `P_0`.
pub fn finite_horizon_lqr(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p_n: &DMatrix<f64>,
    horizon: usize,
) -> (Vec<DMatrix<f64>>, DMatrix<f64>) {
    let mut p = p_n.clone();
    let mut gains = vec![DMatrix::zeros(b.ncols(), a.nrows()); horizon];
    for k in (0..horizon).rev() {
        let btp = b.transpose() * &p;
        let s = (r + &btp * b)
            .try_inverse()
            .expect("R + B'PB is invertible for R ≻ 0");
        let kk = s * &btp * a;
        p = q + a.transpose() * &p * a - a.transpose() * &p * b * &kk;
        p = (&p + p.transpose()) * 0.5;
        gains[k] = kk;
    }
    (gains, p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_dare_matches_its_closed_form() {
        // p = q + a²p - a²b²p²/(r + b²p)  ⇔  b²p² + (r - a²r - q b²) p - q r = 0.
        for (a, b, q, r) in [
            (1.2f64, 0.5, 1.0, 0.3),
            (0.9, 1.0, 2.0, 1.0),
            (3.0, 0.1, 0.01, 5.0),
        ] {
            let (qa, qb, qc) = (b * b, r - a * a * r - q * b * b, -q * r);
            let p_exact = (-qb + (qb * qb - 4.0 * qa * qc).sqrt()) / (2.0 * qa);
            let m = |v: f64| DMatrix::from_element(1, 1, v);
            let p = dare(&m(a), &m(b), &m(q), &m(r)).unwrap()[(0, 0)];
            assert!((p - p_exact).abs() < 1e-12 * p_exact, "{p} vs {p_exact}");
        }
    }

    /// The cross-term DARE against its own definition, iterated: the finite-horizon Riccati
    /// recursion with the cross term written out (`K = (R + B'PB)⁻¹(B'PA + N')`,
    /// `P ← Q + A'PA - (A'PB + N) K`), run to its fixed point, and the closed loop it gives
    /// stable. The weight is the joint `[c; e] w [c; e]'` of a linear form (rank one in
    /// `(x, u)`), plus a small input weight, as a COP term gives.
    #[test]
    fn the_cross_term_dare_is_the_fixed_point_of_the_recursion_with_the_cross_term() {
        let a = DMatrix::from_row_slice(2, 2, &[1.0, 0.01, 0.098, 1.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 0.01]);
        let (c, e, w) = ([0.3, 0.05], -0.2, 40.0);
        let q = DMatrix::from_fn(2, 2, |i, j| w * c[i] * c[j])
            + DMatrix::from_diagonal_element(2, 2, 1.0);
        let n = DMatrix::from_fn(2, 1, |i, _| w * c[i] * e);
        let r = DMatrix::from_element(1, 1, w * e * e + 1e-3);
        let p = dare_cross(&a, &b, &q, &r, &n).unwrap();
        let mut it = DMatrix::<f64>::zeros(2, 2);
        for _ in 0..200_000 {
            let g = b.transpose() * &it * &a + n.transpose();
            let k = (&r + b.transpose() * &it * &b).try_inverse().unwrap() * &g;
            let next = &q + a.transpose() * &it * &a - g.transpose() * &k;
            it = (&next + next.transpose()) * 0.5;
        }
        assert!((&p - &it).amax() < 1e-9 * p.amax(), "{p} vs {it}");
        assert!(dare_cross_residual(&a, &b, &q, &r, &n, &p) < 1e-12);
        // Without the cross term the answer differs (the test can tell them apart).
        let p0 = dare(&a, &b, &q, &r).unwrap();
        assert!((&p0 - &p).amax() > 1e-3 * p.amax());
        let g = b.transpose() * &p * &a + n.transpose();
        let k = (&r + b.transpose() * &p * &b).try_inverse().unwrap() * g;
        let ev = (&a - &b * k).complex_eigenvalues();
        assert!(ev.iter().all(|e| e.norm() < 1.0), "{ev}");
    }

    #[test]
    fn long_finite_horizon_riccati_converges_to_the_dare() {
        let a = DMatrix::from_row_slice(2, 2, &[1.0, 0.02, 0.196, 1.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 0.02]);
        let q = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![10.0, 1.0]));
        let r = DMatrix::from_element(1, 1, 0.1);
        let (k, p) = lqr(&a, &b, &q, &r).unwrap();
        let (gains, p0) = finite_horizon_lqr(&a, &b, &q, &r, &DMatrix::zeros(2, 2), 5000);
        assert!((&p0 - &p).amax() < 1e-9 * p.amax());
        assert!((&gains[0] - &k).amax() < 1e-9 * k.amax());
        // Stabilising: closed-loop spectral radius < 1.
        let acl = &a - &b * &k;
        let ev = acl.complex_eigenvalues();
        assert!(ev.iter().all(|e| e.norm() < 1.0), "{ev}");
    }
}
