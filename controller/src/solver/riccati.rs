//! One Newton step by a backward Riccati recursion.
//!
//! At the iterate `(x, u)` (a rollout, so the step keeps `dx_0 = 0` and the linear dynamics),
//! the Newton step minimises the quadratic model
//! `Σ_k ½[dx;du]'[[Q_k, S_k'], [S_k, R_k]][dx;du] + q_k'dx + r_k'du + ½dx_N'Q_N dx_N + q_N'dx_N`
//! subject to `dx_{k+1} = A dx_k + B du_k`, which is the KKT system (thesis 4.12 / 6.5)
//! solved stage by stage. With `P_N = Q_N`, `p_N = q_N`, for `k = N-1 … 0`:
//!
//! ```text
//! Quu = R_k + B'P B      Qux = S_k + B'P A      Qxx = Q_k + A'P A
//! qu  = r_k + B'p        qx  = q_k + A'p
//! K_k = -Quu⁻¹ Qux       k_k = -Quu⁻¹ qu
//! P   = Qxx + Qux' K_k   p   = qx + Qux' k_k
//! ```
//!
//! then forward `du_k = K_k dx_k + k_k`. Only `Quu ≻ 0` is needed (Cholesky), which an
//! `r u²` term on every input guarantees; `Q_k` may be singular (erratum 5).

use crate::problem::Problem;
use nalgebra::{SMatrix, SVector};

/// Per-stage gradient and gain storage, allocated once for the horizon (the Hessian blocks
/// are formed stage by stage in the backward pass and not kept).
pub struct Workspace<const NX: usize, const NU: usize> {
    q: Vec<SVector<f64, NX>>,
    r: Vec<SVector<f64, NU>>,
    /// The terminal Hessian.
    QN: SMatrix<f64, NX, NX>,
    /// Feedback gains `K_k` of the last step.
    pub K: Vec<SMatrix<f64, NU, NX>>,
    k: Vec<SVector<f64, NU>>,
}

impl<const NX: usize, const NU: usize> Workspace<NX, NU> {
    /// Allocates storage for `n` stages.
    pub fn new(n: usize) -> Self {
        Workspace {
            q: vec![SVector::zeros(); n + 1],
            r: vec![SVector::zeros(); n],
            QN: SMatrix::zeros(),
            K: vec![SMatrix::zeros(); n],
            k: vec![SVector::zeros(); n],
        }
    }
}

/// Computes the Newton step `(dx, du)` at `(x, u)`; returns `λ² = -∇J'Δ`.
///
/// # Panics
/// If the slices do not have N+1 (states) and N (inputs) entries.
#[track_caller]
pub fn newton_step<const NX: usize, const NU: usize>(
    pb: &Problem<NX, NU>,
    x: &[SVector<f64, NX>],
    u: &[SVector<f64, NU>],
    ws: &mut Workspace<NX, NU>,
    dx: &mut [SVector<f64, NX>],
    du: &mut [SVector<f64, NU>],
) -> f64 {
    let n = pb.horizon;
    assert!(
        x.len() == n + 1 && dx.len() == n + 1,
        "states: {} and {} entries, expected {}",
        x.len(),
        dx.len(),
        n + 1
    );
    assert!(
        u.len() == n && du.len() == n,
        "inputs: {} and {} entries, expected {n}",
        u.len(),
        du.len()
    );
    pb.terminal_derivatives(&x[n], &mut ws.q[n], &mut ws.QN);

    let (A, B) = (&pb.a, &pb.b);
    let mut P = ws.QN;
    let mut p = ws.q[n];
    let (mut Qk, mut Sk, mut Rk) = (
        SMatrix::<f64, NX, NX>::zeros(),
        SMatrix::<f64, NU, NX>::zeros(),
        SMatrix::<f64, NU, NU>::zeros(),
    );
    for k in (0..n).rev() {
        // The stage's derivatives are formed where they are used (the gradient is kept for
        // the forward pass's slope); then the fixed-size kernels (`kernels`): Cholesky of Quu,
        // ridged by a trace-relative amount when it is singular (only reachable without an
        // r·u² term).
        pb.stage_derivatives(
            &x[k],
            &u[k],
            &mut ws.q[k],
            &mut ws.r[k],
            &mut Qk,
            &mut Sk,
            &mut Rk,
        );
        let d = (&ws.q[k], &ws.r[k], &Qk, &Sk, &Rk);
        let (st, _) = super::kernels::stage(A, B, &P, &p, d, 0.0);
        ws.K[k] = st.K;
        ws.k[k] = st.k;
        P = st.P;
        p = st.p;
    }

    dx[0].fill(0.0);
    let mut slope = 0.0;
    for k in 0..n {
        du[k] = ws.K[k] * dx[k] + ws.k[k];
        dx[k + 1] = A * dx[k] + B * du[k];
        slope += ws.q[k].dot(&dx[k]) + ws.r[k].dot(&du[k]);
    }
    slope += ws.q[n].dot(&dx[n]);
    -slope
}

/// Seeds a cold start: the closed-loop rollout, from `x0`, of the time-invariant LQ regulator
/// whose weights are the cost's Hessian blocks at `(x0, 0)` (terminal block at `x0`).
///
/// Starting Newton from zero inputs on an unstable body lets the rollout grow like `e^{λT}`,
/// where a quartic term makes Newton contract the error by only 1/3 per step; this seed is
/// stabilising whenever the frozen weights detect the unstable modes. The caller keeps
/// whichever of the seed and the zero plan costs less, so the seed never makes a start worse.
pub fn lq_seed<const NX: usize, const NU: usize>(
    pb: &Problem<NX, NU>,
    x0: &SVector<f64, NX>,
    ws: &mut Workspace<NX, NU>,
    u: &mut [SVector<f64, NU>],
    x: &mut [SVector<f64, NX>],
) {
    let n = pb.horizon;
    let (mut q, mut r) = (SVector::<f64, NX>::zeros(), SVector::<f64, NU>::zeros());
    let (mut Qb, mut Sb, mut Rb) = (
        SMatrix::<f64, NX, NX>::zeros(),
        SMatrix::<f64, NU, NX>::zeros(),
        SMatrix::<f64, NU, NU>::zeros(),
    );
    pb.stage_derivatives(
        x0,
        &SVector::zeros(),
        &mut q,
        &mut r,
        &mut Qb,
        &mut Sb,
        &mut Rb,
    );
    let mut P = SMatrix::<f64, NX, NX>::zeros();
    pb.terminal_derivatives(x0, &mut q, &mut P);
    let (A, B) = (&pb.a, &pb.b);
    for k in (0..n).rev() {
        let BtP = B.transpose() * P;
        let Quu = Rb + BtP * B;
        let Qux = Sb + BtP * A;
        let Some(chol) = Quu.cholesky() else {
            ws.K[k].fill(0.0);
            P = Qb + A.transpose() * P * A;
            continue;
        };
        ws.K[k] = -chol.solve(&Qux);
        P = Qb + A.transpose() * P * A + Qux.transpose() * ws.K[k];
        P = (P + P.transpose()) * 0.5;
    }
    x[0] = *x0;
    for k in 0..n {
        u[k] = ws.K[k] * x[k];
        x[k + 1] = A * x[k] + B * u[k];
    }
}
