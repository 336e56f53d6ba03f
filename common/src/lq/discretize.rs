//! Zero-order-hold discretisation by the block-matrix exponential (Van Loan).
//!
//! For `ẋ = A x + B u` with `u` held over `[kδ, (k+1)δ)`:
//! `x_{k+1} = Ā x_k + B̄ u_k`, `Ā = e^{Aδ}`, `B̄ = (∫_0^δ e^{Aλ} dλ) B`.
//! Both come from one exponential,
//! `exp([[A, B], [0, 0]] δ) = [[Ā, B̄], [0, I]]`,
//! which needs no inverse of `A` (thesis erratum 1: the printed `B̄ = A^{-1}(Ā - I)^{-1} B` is
//! wrong, and even the intended `A^{-1}(Ā - I) B` needs an invertible `A`).

use nalgebra::DMatrix;

/// A discretised linear model `x_{k+1} = a x_k + b u_k`.
#[derive(Clone, Debug, PartialEq)]
pub struct Discrete {
    /// `Ā = e^{Aδ}`.
    pub a: DMatrix<f64>,
    /// `B̄ = ∫_0^δ e^{Aλ} dλ · B`.
    pub b: DMatrix<f64>,
}

/// Discretises `(a, b)` with sampling interval `dt_s` (seconds) under a zero-order hold.
///
/// # Panics
/// If `a` is not square, `b` has a different number of rows, or `dt_s` is not finite and > 0.
#[track_caller]
pub fn discretize(a: &DMatrix<f64>, b: &DMatrix<f64>, dt_s: f64) -> Discrete {
    let nx = a.nrows();
    let nu = b.ncols();
    assert_eq!(a.ncols(), nx, "A must be square, got {}x{}", nx, a.ncols());
    assert_eq!(b.nrows(), nx, "B must have {} rows, got {}", nx, b.nrows());
    assert!(
        dt_s.is_finite() && dt_s > 0.0,
        "dt_s must be finite and > 0, got {dt_s}"
    );
    let n = nx + nu;
    let mut m = DMatrix::<f64>::zeros(n, n);
    m.view_mut((0, 0), (nx, nx)).copy_from(&(a * dt_s));
    m.view_mut((0, nx), (nx, nu)).copy_from(&(b * dt_s));
    let e = m.exp();
    Discrete {
        a: e.view((0, 0), (nx, nx)).into_owned(),
        b: e.view((0, nx), (nx, nu)).into_owned(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn double_integrator_matches_closed_form() {
        // A singular: the thesis's formula cannot even be evaluated here.
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let dt = 0.1;
        let d = discretize(&a, &b, dt);
        let ea = DMatrix::from_row_slice(2, 2, &[1.0, dt, 0.0, 1.0]);
        let eb = DMatrix::from_row_slice(2, 1, &[dt * dt / 2.0, dt]);
        assert!((d.a - ea).amax() < 1e-15);
        assert!((d.b - eb).amax() < 1e-15);
    }

    #[test]
    fn inverted_pendulum_matches_hyperbolic_closed_form() {
        // ẍ = w² x + u: Ā = [[cosh wδ, sinh(wδ)/w], [w sinh wδ, cosh wδ]],
        // B̄ = [(cosh wδ - 1)/w², sinh(wδ)/w].
        let w2: f64 = 9.82;
        let w = w2.sqrt();
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, w2, 0.0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        for dt in [1e-3, 0.02, 0.1, 0.5] {
            let d = discretize(&a, &b, dt);
            let (c, s) = ((w * dt).cosh(), (w * dt).sinh());
            let ea = DMatrix::from_row_slice(2, 2, &[c, s / w, w * s, c]);
            let eb = DMatrix::from_row_slice(2, 1, &[(c - 1.0) / w2, s / w]);
            assert!((d.a - &ea).amax() < 1e-13 * ea.amax(), "dt {dt}");
            assert!((d.b - &eb).amax() < 1e-13 * eb.amax().max(1e-3), "dt {dt}");
        }
    }
}
