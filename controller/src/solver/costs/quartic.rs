//! A symmetric quartic form `Σ_ijkl T_ijkl x_i x_j x_k x_l`, `T = Σ w g⊗g⊗g⊗g`: the fourth
//! powers `w (g·x)⁴` of linear forms of one vector gathered into one tensor of NX⁴ entries, so
//! its value, gradient, Hessian and polynomial along a direction cost NX⁴ each whatever the
//! number of forms (a `tail` terminal has hundreds of them).

use nalgebra::{SMatrix, SVector};

/// The gathered form; empty (and free to evaluate) until a term is added.
#[derive(Clone, Debug, Default)]
pub(super) struct QuarticForm<const NX: usize> {
    /// `T[((i NX + j) NX + k) NX + l]`, or nothing.
    t: Vec<f64>,
}

impl<const NX: usize> QuarticForm<NX> {
    /// Adds `w (g·x)⁴` (allocates the tensor on the first term: at set-up only).
    pub(super) fn add(&mut self, w: f64, g: &SVector<f64, NX>) {
        if self.t.is_empty() {
            self.t = vec![0.0; NX * NX * NX * NX];
        }
        let mut m = 0;
        for i in 0..NX {
            for j in 0..NX {
                let gij = w * g[i] * g[j];
                for k in 0..NX {
                    for l in 0..NX {
                        self.t[m] += gij * g[k] * g[l];
                        m += 1;
                    }
                }
            }
        }
    }

    /// `M = T(·, ·, a, b)`: `M_ij = Σ_kl T_ijkl a_k b_l`.
    #[inline]
    fn contract(&self, a: &SVector<f64, NX>, b: &SVector<f64, NX>) -> SMatrix<f64, NX, NX> {
        let mut ab = [[0.0; NX]; NX];
        for k in 0..NX {
            for l in 0..NX {
                ab[k][l] = a[k] * b[l];
            }
        }
        let mut m = SMatrix::<f64, NX, NX>::zeros();
        let mut idx = 0;
        for i in 0..NX {
            for j in 0..NX {
                let mut s = 0.0;
                for row in &ab {
                    for v in row {
                        s += self.t[idx] * v;
                        idx += 1;
                    }
                }
                m[(i, j)] = s;
            }
        }
        m
    }

    /// `T(x, x, x, x)`.
    #[inline]
    pub(super) fn value(&self, x: &SVector<f64, NX>) -> f64 {
        if self.t.is_empty() {
            return 0.0;
        }
        (x.transpose() * self.contract(x, x) * x)[0]
    }

    /// Adds the gradient `4 T(·, x, x, x)` to `q` and the Hessian `12 T(·, ·, x, x)` to `Q`.
    #[inline]
    pub(super) fn add_derivatives(
        &self,
        x: &SVector<f64, NX>,
        q: &mut SVector<f64, NX>,
        Q: &mut SMatrix<f64, NX, NX>,
    ) {
        if self.t.is_empty() {
            return;
        }
        let m = self.contract(x, x);
        q.gemv(4.0, &m, x, 1.0);
        *Q += m * 12.0;
    }

    /// Adds the Hessian of the quadratic that matches the form's value at `x0`,
    /// `2 T(·, ·, x0, x0)` (a sixth of the tangent one, as for every fourth power).
    pub(super) fn add_matched_hessian(&self, x0: &SVector<f64, NX>, Q: &mut SMatrix<f64, NX, NX>) {
        if !self.t.is_empty() {
            *Q += self.contract(x0, x0) * 2.0;
        }
    }

    /// Adds `T(x + α d)⁴ = Σ_m C(4, m) α^m T(x^{4−m}, d^m)` to the polynomial `c` in `α`
    /// (coefficients lowest first, at least five).
    #[inline]
    pub(super) fn add_polynomial(&self, x: &SVector<f64, NX>, d: &SVector<f64, NX>, c: &mut [f64]) {
        if self.t.is_empty() {
            return;
        }
        let (mxx, mdd) = (self.contract(x, x), self.contract(d, d));
        c[0] += (x.transpose() * mxx * x)[0];
        c[1] += 4.0 * (d.transpose() * mxx * x)[0];
        c[2] += 6.0 * (d.transpose() * mxx * d)[0];
        c[3] += 4.0 * (d.transpose() * mdd * x)[0];
        c[4] += (d.transpose() * mdd * d)[0];
    }
}
