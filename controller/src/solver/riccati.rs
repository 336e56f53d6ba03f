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

use super::Costs;
use super::costs::Polynomial;
use super::kernels::affine;
use crate::problem::{MAX_POWER, Problem, StageDerivatives};
use nalgebra::{SMatrix, SVector};

/// A problem's cost in the solver's form ([`Costs`]) and per-stage gradient and gain storage,
/// allocated once for the horizon (the Hessian blocks are formed stage by stage in the
/// backward pass and not kept).
pub struct Workspace<const NX: usize, const NU: usize> {
    /// The cost of the problem the workspace was made for.
    pub costs: Costs<NX, NU>,
    q: Vec<SVector<f64, NX>>,
    r: Vec<SVector<f64, NU>>,
    /// The terminal Hessian.
    QN: SMatrix<f64, NX, NX>,
    /// Feedback gains `K_k` of the last step.
    pub K: Vec<SMatrix<f64, NU, NX>>,
    k: Vec<SVector<f64, NU>>,
    /// Each stage's `Quu = L D L'` of the last backward pass ([`super::kernels::Stage::factor`]).
    factor: Vec<SMatrix<f64, NU, NU>>,
    /// Whether the last backward pass factored the cost's own Hessian at its plan: no state
    /// ridge, every stage's `Quu` positive definite as it is (what [`decrement_bound`] needs).
    plain: bool,
    /// The proximal weights added to every stage's state Hessian, if any: the solver's
    /// Levenberg-Marquardt safeguard ([`Workspace::set_state_ridge`]).
    ridge: Option<[f64; NX]>,
}

impl<const NX: usize, const NU: usize> Workspace<NX, NU> {
    /// The workspace of `pb` (its cost gathered, storage for its horizon): use it with `pb`
    /// only.
    pub fn new(pb: &Problem<NX, NU>) -> Self {
        let n = pb.horizon;
        Workspace {
            costs: Costs::new(pb),
            q: vec![SVector::zeros(); n + 1],
            r: vec![SVector::zeros(); n],
            QN: SMatrix::zeros(),
            K: vec![SMatrix::zeros(); n],
            k: vec![SVector::zeros(); n],
            factor: vec![SMatrix::zeros(); n],
            plain: false,
            ridge: None,
        }
    }

    /// The last step's feedback gains `K_k` and feedforward terms `k_k` (`du_k = K_k dx_k +
    /// k_k`).
    pub fn gains(&self) -> (&[SMatrix<f64, NU, NX>], &[SVector<f64, NU>]) {
        (&self.K, &self.k)
    }

    /// Adds `ridge_i dx_i²/2` to every stage's quadratic model (state Hessians `Q_k + diag
    /// ridge`, the terminal one too) in the steps that follow; `None` is the plain Newton
    /// step. A proximal (Levenberg-Marquardt) term: the step stays a descent direction and
    /// shortens as the ridge grows. It is what makes a step where the quartic terms' Hessians
    /// vanish: along a plan whose states are near zero over the horizon's tail, those stages'
    /// model is flat, the step leaves them without feedback, and an unstable body's rollout of
    /// it grows like `e^{λ t}` (the ankle-hip model from its LQ seed at N ≥ 120: `|dx_N|` ≈ 1e10).
    pub fn set_state_ridge(&mut self, ridge: Option<[f64; NX]>) {
        self.ridge = ridge;
    }

    /// Per state, the largest diagonal entry of the cost's Hessian over the stages of the plan
    /// `(x, u)` (the terminal one included): the scale of the ridge ([`Self::set_state_ridge`]).
    /// A state that no term weighs anywhere on the plan takes the largest over the states.
    pub fn state_hessian_scale(&self, x: &[SVector<f64, NX>], u: &[SVector<f64, NU>]) -> [f64; NX] {
        let mut scale = [0.0f64; NX];
        let mut d = StageDerivatives::default();
        for (xk, uk) in x.iter().zip(u) {
            self.costs.stage_derivatives(xk, uk, &mut d);
            for (i, s) in scale.iter_mut().enumerate() {
                *s = s.max(d.Q[(i, i)]);
            }
        }
        let (mut q, mut Q) = (SVector::zeros(), SMatrix::zeros());
        if let Some(xn) = x.get(u.len()) {
            self.costs.terminal_derivatives(xn, &mut q, &mut Q);
            for (i, s) in scale.iter_mut().enumerate() {
                *s = s.max(Q[(i, i)]);
            }
        }
        let top = scale.iter().fold(0.0f64, |a, b| a.max(*b));
        for s in &mut scale {
            // Not positive (or NaN): no term weighs this state on the plan.
            if (*s).partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
                *s = top;
            }
        }
        scale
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
    newton_step_unless_converged(pb, x, u, ws, dx, du, None, f64::NEG_INFINITY)
        .unwrap_or_else(|b| b)
}

/// The Newton step unless the iterate has converged: the squared decrement is known after the
/// backward pass (`λ² = Σ_k qu_k' Quu_k⁻¹ qu_k`, the quadratic model's minimum being `−λ²/2`),
/// so when `λ²/2 ≤ stop` the forward pass is skipped and `Err(λ²)` returned (the direction
/// buffers are then stale). Otherwise [`newton_step`], and with `polynomial` the cost along the
/// step as a polynomial in its length (coefficients lowest first, as
/// [`super::line_search::cost_polynomial`] makes them), formed in the forward pass, whose
/// dependent chain its additions fill: `Ok(λ²)` from the forward pass's slope.
#[track_caller]
pub fn newton_step_unless_converged<const NX: usize, const NU: usize>(
    pb: &Problem<NX, NU>,
    x: &[SVector<f64, NX>],
    u: &[SVector<f64, NU>],
    ws: &mut Workspace<NX, NU>,
    dx: &mut [SVector<f64, NX>],
    du: &mut [SVector<f64, NU>],
    polynomial: Option<&mut [f64; MAX_POWER + 1]>,
    stop: f64,
) -> Result<f64, f64> {
    match polynomial {
        Some(c) => step::<NX, NU, true, true, true>(pb, x, u, ws, dx, du, c, stop),
        None => {
            step::<NX, NU, false, true, true>(pb, x, u, ws, dx, du, &mut [0.0; MAX_POWER + 1], stop)
        }
    }
}

/// The backward pass only: the step's gains into `ws` ([`Workspace::gains`]) and `Ok(λ²)`, the
/// squared decrement it sums (`Err(λ²)` when `λ²/2 ≤ stop`, as
/// [`newton_step_unless_converged`]). What backtracking needs: its trials are the gains'
/// closed-loop rollouts ([`super::line_search::closed_loop_trial`]) and its slope is `−λ²`
/// (equal to the forward pass's `∇J'Δ` to rounding: `controller/tests/newton.rs`), so the
/// forward pass that forms `(dx, du)` is not made.
#[track_caller]
pub fn newton_gains_unless_converged<const NX: usize, const NU: usize>(
    pb: &Problem<NX, NU>,
    x: &[SVector<f64, NX>],
    u: &[SVector<f64, NU>],
    ws: &mut Workspace<NX, NU>,
    stop: f64,
) -> Result<f64, f64> {
    gains_pass::<NX, NU, false>(pb, x, u, ws, stop)
}

/// [`newton_gains_unless_converged`], keeping the stages' gradients for a forward pass that may
/// follow ([`direction`]).
#[track_caller]
pub fn newton_gains_keeping_gradient_unless_converged<const NX: usize, const NU: usize>(
    pb: &Problem<NX, NU>,
    x: &[SVector<f64, NX>],
    u: &[SVector<f64, NU>],
    ws: &mut Workspace<NX, NU>,
    stop: f64,
) -> Result<f64, f64> {
    gains_pass::<NX, NU, true>(pb, x, u, ws, stop)
}

/// [`step`]'s backward pass alone, the gradients kept with `KEEP`.
#[track_caller]
fn gains_pass<const NX: usize, const NU: usize, const KEEP: bool>(
    pb: &Problem<NX, NU>,
    x: &[SVector<f64, NX>],
    u: &[SVector<f64, NU>],
    ws: &mut Workspace<NX, NU>,
    stop: f64,
) -> Result<f64, f64> {
    let no_polynomial = &mut [0.0; MAX_POWER + 1];
    step::<NX, NU, false, KEEP, false>(pb, x, u, ws, &mut [], &mut [], no_polynomial, stop)
}

/// The forward pass after [`newton_gains_keeping_gradient_unless_converged`] at the same plan:
/// the step `(dx, du)`, with `polynomial` the cost along it; returns `λ²` from the forward
/// pass's slope. Together the two are [`newton_step_unless_converged`], the same numbers bit
/// for bit.
///
/// Compiled for AVX2 as well, as [`newton_step`].
#[multiversion::multiversion(targets("x86_64+avx2+avx"))]
pub fn direction<const NX: usize, const NU: usize>(
    pb: &Problem<NX, NU>,
    x: &[SVector<f64, NX>],
    u: &[SVector<f64, NU>],
    ws: &mut Workspace<NX, NU>,
    dx: &mut [SVector<f64, NX>],
    du: &mut [SVector<f64, NU>],
    polynomial: Option<&mut [f64; MAX_POWER + 1]>,
) -> f64 {
    let n = pb.horizon;
    assert!(x.len() == n + 1 && dx.len() == n + 1 && u.len() == n && du.len() == n);
    let stop = f64::NEG_INFINITY;
    let done = match polynomial {
        Some(c) => forward::<NX, NU, true, true>(pb, x, u, ws, dx, du, c, stop, 0.0),
        None => forward::<NX, NU, false, true>(
            pb,
            x,
            u,
            ws,
            dx,
            du,
            &mut [0.0; MAX_POWER + 1],
            stop,
            0.0,
        ),
    };
    done.unwrap_or_else(|l| l)
}

/// An upper bound on the squared Newton decrement `λ²(x, u) = g'H⁻¹g` at the plan `(x, u)`
/// (`g`, `H` the reduced gradient and Hessian of the cost over the inputs), from the factors of
/// the last backward pass, made at the plan `(xp, up)`, without another factorisation.
///
/// With the pass's `H_p = H(xp, up)` (unridged: [`Workspace`] records whether it was), every
/// term convex and each term's Hessian at `(x, u)` at least `c` times its Hessian at
/// `(xp, up)` ([`Costs::curvature_ratio`], `0 < c ≤ 1`), the dynamics being linear,
/// `H ⪰ c H_p`, so `λ² ≤ g'H_p⁻¹g / c`. `g'H_p⁻¹g` is the pass's recursion on vectors only,
/// with its stored gains and `L D L'` factors and the gradient at `(x, u)`: for `k = N−1 … 0`,
/// `h = r_k + B'p`, `λ² += h'Quu_k⁻¹h`, `p ← q_k + A'p + K_k'h` (`p_N = q_N`), which is
/// `qx + Qux'k_k` of the full stage (module docs) with `Qux'k_k = K_k'h`.
///
/// `None` where the last pass was ridged (its factors are not of `H_p`) or `c` is 0 or NaN.
/// After an accepted Newton step near the optimum, `c` is near 1 and the bound near the
/// decrement a new pass would find: where it meets the tolerance the plan has converged, and
/// the pass that would only have said so is not made (`Solver::solve_with_budget`).
///
/// Compiled for AVX2 as well, as [`newton_step`].
#[multiversion::multiversion(targets("x86_64+avx2+avx"))]
pub fn decrement_bound<const NX: usize, const NU: usize>(
    pb: &Problem<NX, NU>,
    (x, u): (&[SVector<f64, NX>], &[SVector<f64, NU>]),
    (xp, up): (&[SVector<f64, NX>], &[SVector<f64, NU>]),
    ws: &Workspace<NX, NU>,
) -> Option<f64> {
    let n = pb.horizon;
    assert!(
        x.len() == n + 1 && xp.len() == n + 1 && u.len() == n && up.len() == n,
        "plans of {}/{} states and {}/{} inputs for a horizon of {n}",
        x.len(),
        xp.len(),
        u.len(),
        up.len()
    );
    if !ws.plain {
        return None;
    }
    let c = ws.costs.curvature_ratio((x, u), (xp, up));
    // 0 or NaN: no bound.
    if c.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let (At, Bt) = (pb.a.transpose(), pb.b.transpose());
    let (mut p, mut QN) = (SVector::<f64, NX>::zeros(), SMatrix::<f64, NX, NX>::zeros());
    ws.costs.terminal_derivatives(&x[n], &mut p, &mut QN);
    let mut lambda2 = 0.0;
    for k in (0..n).rev() {
        let (q, r) = ws.costs.stage_gradient(&x[k], &u[k]);
        let h = r + Bt * p;
        // y = L⁻¹ h; h'Quu⁻¹h = Σ_i D⁻¹_i y_i².
        let f = &ws.factor[k];
        let mut y = h;
        for i in 0..NU {
            for j in 0..i {
                y[i] -= f[(i, j)] * y[j];
            }
            lambda2 += f[(i, i)] * y[i] * y[i];
        }
        p = q + At * p + ws.K[k].transpose() * h;
    }
    lambda2.is_finite().then(|| lambda2 / c)
}

/// The step's two passes, compiled twice: for the baseline x86-64 and for AVX2, picked at run
/// time by the CPU (`multiversion`). Both do the same operations in the same order (no
/// fused multiply-add is allowed to form), so they give the same numbers, bit for bit.
#[multiversion::multiversion(targets("x86_64+avx2+avx"))]
fn step<
    const NX: usize,
    const NU: usize,
    const POLY: bool,
    const STORE: bool,
    const FORWARD: bool,
>(
    pb: &Problem<NX, NU>,
    x: &[SVector<f64, NX>],
    u: &[SVector<f64, NU>],
    ws: &mut Workspace<NX, NU>,
    dx: &mut [SVector<f64, NX>],
    du: &mut [SVector<f64, NU>],
    polynomial: &mut [f64; MAX_POWER + 1],
    stop: f64,
) -> Result<f64, f64> {
    let n = pb.horizon;
    assert!(
        x.len() == n + 1 && (!FORWARD || dx.len() == n + 1),
        "states: {} and {} entries, expected {}",
        x.len(),
        dx.len(),
        n + 1
    );
    assert!(
        u.len() == n && (!FORWARD || du.len() == n),
        "inputs: {} and {} entries, expected {n}",
        u.len(),
        du.len()
    );
    assert_eq!(ws.K.len(), n, "workspace made for another horizon");
    ws.plain = ws.ridge.is_none();
    ws.costs
        .terminal_derivatives(&x[n], &mut ws.q[n], &mut ws.QN);
    if let Some(ridge) = &ws.ridge {
        for i in 0..NX {
            ws.QN[(i, i)] += ridge[i];
        }
    }

    let (A, B) = (&pb.a, &pb.b);
    let mut P = ws.QN;
    let mut p = ws.q[n];
    // The ankle-hip sizes on AVX2: the pass in registers (`kernels::avx2`, the same numbers bit
    // for bit), unless a stage's input block is not positive definite (then the pass below).
    #[cfg(target_arch = "x86_64")]
    if NX == 4 && NU == 2 && multiversion::target::target_cfg_f!(target_feature = "avx2") {
        let (costs, ridge, q, r) = (&ws.costs, &ws.ridge, &mut ws.q, &mut ws.r);
        let (mut P, mut p) = (P, p);
        // SAFETY: this is the clone compiled for AVX2, which the dispatch runs only on a CPU
        // that has it; NX = 4, NU = 2; the gains have n entries (asserted above).
        let pass = unsafe {
            super::kernels::avx2::backward_4x2(
                A,
                B,
                &mut P,
                &mut p,
                n,
                |k, d| {
                    costs.stage_derivatives(&x[k], &u[k], d);
                    if let Some(ridge) = ridge {
                        for i in 0..NX {
                            d.Q[(i, i)] += ridge[i];
                        }
                    }
                    if STORE {
                        q[k] = d.q;
                        r[k] = d.r;
                    }
                },
                &mut ws.K,
                &mut ws.k,
                &mut ws.factor,
            )
        };
        if let Some(lambda2) = pass {
            return forward::<NX, NU, POLY, FORWARD>(
                pb, x, u, ws, dx, du, polynomial, stop, lambda2,
            );
        }
    }
    let mut d = StageDerivatives::default();
    let mut lambda2 = 0.0;
    for k in (0..n).rev() {
        // The stage's derivatives are formed where they are used (the gradient is kept for
        // the forward pass's slope); then the fixed-size kernels (`kernels`): LDL' of Quu,
        // ridged by a trace-relative amount when it is singular (only reachable without an
        // r·u² term).
        ws.costs.stage_derivatives(&x[k], &u[k], &mut d);
        if let Some(ridge) = &ws.ridge {
            for i in 0..NX {
                d.Q[(i, i)] += ridge[i];
            }
        }
        let (st, _) = super::kernels::stage(A, B, &P, &p, &d);
        lambda2 += st.decrement;
        ws.plain &= st.plain;
        ws.factor[k] = st.factor;
        if STORE {
            // The gradient, for the forward pass's slope.
            ws.q[k] = d.q;
            ws.r[k] = d.r;
        }
        ws.K[k] = st.K;
        ws.k[k] = st.k;
        P = st.P;
        p = st.p;
    }
    forward::<NX, NU, POLY, FORWARD>(pb, x, u, ws, dx, du, polynomial, stop, lambda2)
}

/// The rest of [`step`] after its backward pass: the stop, then the forward pass.
#[inline(always)]
fn forward<const NX: usize, const NU: usize, const POLY: bool, const FORWARD: bool>(
    pb: &Problem<NX, NU>,
    x: &[SVector<f64, NX>],
    u: &[SVector<f64, NU>],
    ws: &mut Workspace<NX, NU>,
    dx: &mut [SVector<f64, NX>],
    du: &mut [SVector<f64, NU>],
    polynomial: &mut [f64; MAX_POWER + 1],
    stop: f64,
    lambda2: f64,
) -> Result<f64, f64> {
    let n = pb.horizon;
    let (A, B) = (&pb.a, &pb.b);
    if 0.5 * lambda2 <= stop {
        return Err(lambda2);
    }
    if !FORWARD {
        return Ok(lambda2);
    }

    // Forward: dx is the linear rollout of du (as the rollout of u + α du will be), so the slope
    // and the polynomial are those of the plans the line search tries, even where an unstable
    // A amplifies rounding over a long horizon.
    dx[0].fill(0.0);
    let (mut slope_x, mut slope_u) = (0.0, 0.0);
    let mut poly = Polynomial::<NX, NU>::new();
    for k in 0..n {
        du[k] = affine(&ws.K[k], &dx[k], &ws.k[k]);
        dx[k + 1] = A * dx[k] + B * du[k];
        slope_x += ws.q[k].dot(&dx[k]);
        slope_u += ws.r[k].dot(&du[k]);
        if POLY {
            ws.costs
                .add_stage_polynomial(&x[k], &u[k], &dx[k], &du[k], &mut poly);
        }
    }
    if POLY {
        ws.costs.add_terminal_polynomial(&x[n], &dx[n], &mut poly);
        *polynomial = poly.finish();
    }
    Ok(-(slope_x + slope_u + ws.q[n].dot(&dx[n])))
}

/// Relative change of the LQ seed's gain from one stage to the next below which the seed's
/// recursion stops (`lq_seed`). Measured here (`stance solve`, ankle-hip, from Table 6.2's
/// state, four other starts and the COP model, with the matched-quadratic weights): the Newton
/// iterations are the same with the whole recursion (tolerance 0), and it stops early.
const SEED_GAIN_TOL: f64 = 1e-4;

/// Seeds a cold start: the closed-loop rollout, from `x0`, of the time-invariant LQ regulator
/// whose weights are the Hessian blocks of the quadratic matching the cost at `(x0, 0)`
/// (`Costs::matched_quadratic`: `w v^p` → `w |v0|^{p−2} v²`, terminal block likewise). The
/// tangent Hessian there, `p (p−1) w v0^{p−2}` (six times the matched one for a fourth power),
/// over-weights a plan whose states decay from `x0`;
/// with the matched one the Newton iterations from a cold start fall (`stance solve`, ankle-hip,
/// five starts: Armijo 15/6/9/9/8 → 15/4/7/8/7, exact 9/4/8/8/7 → 9/4/5/6/6; at N = 160 from
/// Table 6.2's state 21 → 10 and 14 → 6; `ch6-hip-strategy` 12 → 8 and 10 → 9).
///
/// Starting Newton from zero inputs on an unstable body lets the rollout grow like `e^{λT}`,
/// where a quartic term makes Newton contract the error by only 1/3 per step; this seed is
/// stabilising whenever the frozen weights detect the unstable modes. The caller keeps
/// whichever of the seed and the zero plan costs less, so the seed never makes a start worse.
///
/// Compiled for AVX2 as well, as [`newton_step`].
#[multiversion::multiversion(targets("x86_64+avx2+avx"))]
pub fn lq_seed<const NX: usize, const NU: usize>(
    pb: &Problem<NX, NU>,
    x0: &SVector<f64, NX>,
    ws: &mut Workspace<NX, NU>,
    u: &mut [SVector<f64, NU>],
    x: &mut [SVector<f64, NX>],
) {
    let n = pb.horizon;
    // The gains below are the seed's: the workspace holds no Newton pass's factors.
    ws.plain = false;
    // The frozen weights: the Hessian blocks of the quadratic matching the cost at (x0, 0)
    // (`Costs::matched_quadratic`), with zero gradients (only the gains and P of the kernels'
    // stage are used).
    let mut d = StageDerivatives::default();
    let mut P = SMatrix::<f64, NX, NX>::zeros();
    ws.costs.matched_quadratic(x0, &mut d, &mut P);
    let (A, B) = (&pb.a, &pb.b);
    let zx = SVector::<f64, NX>::zeros();
    // The weights do not change over the stages, so the gains converge (backwards) to the
    // stationary LQ gain; once a stage's gain is within SEED_GAIN_TOL of the next one's, the
    // earlier stages take it (a starting plan needs no more digits: the iterations do not
    // depend on them, only on the plan being close).
    let mut k = n;
    while k > 0 {
        k -= 1;
        let (st, _) = super::kernels::stage(A, B, &P, &zx, &d);
        let stationary = k + 1 < n && {
            let (mut change, mut size) = (0.0f64, 0.0f64);
            for (a, b) in st.K.iter().zip(ws.K[k + 1].iter()) {
                change = change.max((a - b).abs());
                size = size.max(a.abs());
            }
            change <= SEED_GAIN_TOL * size
        };
        ws.K[k] = st.K;
        P = st.P;
        if stationary {
            let gain = ws.K[k];
            ws.K[..k].fill(gain);
            break;
        }
    }
    pb.rollout_closed_loop(x0, |k, xk| ws.K[k] * xk, u, x);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::kernels;

    /// The LQ seed's gains as its docs state them, stage by stage with the generic kernel: the
    /// matched-quadratic weights, zero gradients, back from the terminal block until a gain is
    /// within `SEED_GAIN_TOL` of the next stage's, which the earlier stages then take.
    fn seed_gains(pb: &Problem<4, 2>, x0: &SVector<f64, 4>) -> Vec<SMatrix<f64, 2, 4>> {
        let costs = Costs::new(pb);
        let mut d = StageDerivatives::default();
        let mut P = SMatrix::zeros();
        costs.matched_quadratic(x0, &mut d, &mut P);
        let n = pb.horizon;
        let mut gains = vec![SMatrix::<f64, 2, 4>::zeros(); n];
        for k in (0..n).rev() {
            let (st, ok) = kernels::stage(&pb.a, &pb.b, &P, &SVector::zeros(), &d);
            assert!(ok);
            let stationary = k + 1 < n && {
                let change = (st.K - gains[k + 1]).amax();
                change <= SEED_GAIN_TOL * st.K.amax()
            };
            gains[k] = st.K;
            P = st.P;
            if stationary {
                let g = gains[k];
                gains[..k].fill(g);
                break;
            }
        }
        gains
    }

    /// The Newton step's gains and decrement stage by stage with the generic kernel, as the
    /// module docs state the recursion (the terminal block as `Costs` gives it, mirrored from
    /// its lower triangle).
    fn generic_gains(
        pb: &Problem<4, 2>,
        x: &[SVector<f64, 4>],
        u: &[SVector<f64, 2>],
    ) -> (Vec<SMatrix<f64, 2, 4>>, f64) {
        let costs = Costs::new(pb);
        let n = pb.horizon;
        let (mut p, mut P) = (SVector::zeros(), SMatrix::zeros());
        costs.terminal_derivatives(&x[n], &mut p, &mut P);
        assert_eq!(P, P.transpose(), "Costs gives the terminal block symmetric");
        let mut d = StageDerivatives::default();
        let (mut gains, mut lambda2) = (vec![SMatrix::zeros(); n], 0.0);
        for k in (0..n).rev() {
            costs.stage_derivatives(&x[k], &u[k], &mut d);
            let (st, ok) = kernels::stage(&pb.a, &pb.b, &P, &p, &d);
            assert!(ok);
            gains[k] = st.K;
            (P, p) = (st.P, st.p);
            lambda2 += st.decrement;
        }
        (gains, lambda2)
    }

    #[test]
    fn the_steps_gains_are_the_stated_recursion_bit_for_bit_with_an_unsymmetric_terminal_block() {
        // The COP model (its COP term a linear form of states and inputs: Hessian blocks from
        // outer products) with a terminal P whose triangles differ (a numerically computed P
        // differs in its last bits; here by 1e-6, so that it shows in the gains): the passes
        // take the terminal block's lower triangle.
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../scenarios/thesis/ch7-cop-transient-0.1.toml");
        let sc = stance_common::Scenario::load(&path).unwrap();
        let mut pb = crate::from_scenario::problem::<4, 2>(&sc, sc.dt_s, 40).unwrap();
        let m = SMatrix::<f64, 4, 4>::from_fn(|r, c| 0.3 + 0.1 * (r * 4 + c) as f64 / 7.0);
        let mut PN = m * m.transpose();
        PN[(0, 1)] *= 1.0 + 1e-6;
        PN[(2, 3)] *= 1.0 - 1e-6;
        pb.terminal = Some(PN);
        let mut ws = Workspace::new(&pb);
        let x0 = SVector::<f64, 4>::from_column_slice(&sc.initial_state());
        let (mut u, mut x) = (vec![SVector::zeros(); 40], vec![SVector::zeros(); 41]);
        lq_seed(&pb, &x0, &mut ws, &mut u, &mut x);
        let lambda2 = newton_gains_unless_converged(&pb, &x, &u, &mut ws, f64::NEG_INFINITY)
            .expect("no stop asked");
        // What the test is about: a terminal block whose triangles differ (the problem's own,
        // term by term).
        let (mut q, mut QN) = (SVector::zeros(), SMatrix::zeros());
        pb.terminal_derivatives(&x[40], &mut q, &mut QN);
        assert_ne!(
            QN,
            QN.transpose(),
            "the terminal block is exactly symmetric"
        );
        let (want, want_l2) = generic_gains(&pb, &x, &u);
        assert_eq!(lambda2.to_bits(), want_l2.to_bits(), "decrement");
        for k in 0..40 {
            let bits = |m: &SMatrix<f64, 2, 4>| m.map(f64::to_bits);
            assert_eq!(bits(&ws.K[k]), bits(&want[k]), "K_{k}");
        }
    }

    #[test]
    fn the_lq_seed_is_its_stated_recursion_bit_for_bit() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../scenarios/ankle-hip-ankle-strategy.toml");
        let sc = stance_common::Scenario::load(&path).unwrap();
        let pb = crate::from_scenario::problem::<4, 2>(&sc, sc.dt_s, 40).unwrap();
        let mut ws = Workspace::new(&pb);
        let (mut u, mut x) = (vec![SVector::zeros(); 40], vec![SVector::zeros(); 41]);
        for x0 in [
            SVector::<f64, 4>::from_column_slice(&sc.initial_state()),
            SVector::<f64, 4>::new(0.02, 0.01, 0.0, 0.0),
            SVector::<f64, 4>::new(-0.2, 0.1, 0.0, 0.3),
        ] {
            lq_seed(&pb, &x0, &mut ws, &mut u, &mut x);
            let want = seed_gains(&pb, &x0);
            for k in 0..40 {
                let bits = |m: &SMatrix<f64, 2, 4>| m.map(f64::to_bits);
                assert_eq!(bits(&ws.K[k]), bits(&want[k]), "x0 {x0:?}: K_{k}");
            }
            // The recursion stopped early (the stationary gain copied) and the gains vary.
            assert_eq!(want[0], want[1]);
            assert_ne!(want[0], want[39]);
            // The seed is the closed-loop rollout of those gains.
            let mut xr = vec![SVector::zeros(); 41];
            pb.rollout_closed_loop(&x0, |k, xk| want[k] * xk, &mut u.clone(), &mut xr);
            assert_eq!(xr, x);
        }
    }
}
