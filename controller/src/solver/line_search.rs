//! The step along the Newton direction.
//!
//! * [`armijo`]: backtracking on the true cost (thesis Alg. 4.2, corrected per erratum 6):
//!   shrink `ρ` until `J(s + ρΔ) ≤ J(s) + μ ρ ∇J'Δ`, then make the one update `s ← s + ρΔ`.
//! * [`exact`]: with linear dynamics the cost along the direction is a polynomial in the step
//!   ([`cost_polynomial`]), convex, minimised exactly on `[0, max_step]` ([`minimise_on`]);
//!   far from the optimum a quartic term makes the full Newton step too short (for `x⁴` alone
//!   it moves `x` to `2x/3`), which the exact step corrects.
//!
//! Armijo's trial plans are rollouts of `u + ρ du`; the exact step moves the plan to
//! `x + α dx`, that rollout to rounding, and the solver rolls its final plan out once, so every
//! plan a solve returns is dynamically feasible.

use super::costs::Polynomial;
use super::{Costs, Settings};
use crate::problem::{MAX_POWER, Problem};
use nalgebra::SVector;

/// The trial plan `u + step·du`, rolled out into the trial buffers; returns its true cost.
fn trial<const NX: usize, const NU: usize>(
    pb: &Problem<NX, NU>,
    costs: &Costs<NX, NU>,
    x0: &SVector<f64, NX>,
    u: &[SVector<f64, NU>],
    du: &[SVector<f64, NU>],
    step: f64,
    u_trial: &mut [SVector<f64, NU>],
    x_trial: &mut [SVector<f64, NX>],
) -> f64 {
    for ((t, u), d) in u_trial.iter_mut().zip(u).zip(du) {
        *t = u + d * step;
    }
    pb.rollout(x0, u_trial, x_trial);
    costs.objective(x_trial, u_trial)
}

/// Backtracks along `du`; on success the trial buffers hold the accepted plan and its cost is
/// returned. `None` when no step length gives sufficient decrease (or the slope is not a
/// descent direction).
pub fn armijo<const NX: usize, const NU: usize>(
    pb: &Problem<NX, NU>,
    costs: &Costs<NX, NU>,
    settings: &Settings,
    x0: &SVector<f64, NX>,
    j0: f64,
    slope: f64,
    u: &[SVector<f64, NU>],
    du: &[SVector<f64, NU>],
    u_trial: &mut [SVector<f64, NU>],
    x_trial: &mut [SVector<f64, NX>],
) -> Option<f64> {
    if slope.is_nan() || slope >= 0.0 {
        return None;
    }
    let mut rho = 1.0;
    for _ in 0..=settings.max_backtracks {
        let j = trial(pb, costs, x0, u, du, rho, u_trial, x_trial);
        if j <= j0 + settings.armijo * rho * slope {
            return Some(j);
        }
        rho *= settings.backtrack;
    }
    None
}

/// The cost along the Newton direction as a polynomial in the step `α`: with linear dynamics
/// the plan `u + α du` rolls out to `x + α dx`, so every term `w (v + α d)^p` and the
/// terminal `(x + α dx)' P (x + α dx)` is a polynomial in `α`. Coefficients, lowest first,
/// from one pass over the stages (no rollout).
pub fn cost_polynomial<const NX: usize, const NU: usize>(
    costs: &Costs<NX, NU>,
    x: &[SVector<f64, NX>],
    u: &[SVector<f64, NU>],
    dx: &[SVector<f64, NX>],
    du: &[SVector<f64, NU>],
) -> [f64; MAX_POWER + 1] {
    let mut c = Polynomial::new();
    let n = u.len();
    for k in 0..n {
        costs.add_stage_polynomial(&x[k], &u[k], &dx[k], &du[k], &mut c);
    }
    costs.add_terminal_polynomial(&x[n], &dx[n], &mut c);
    c.finish()
}

/// `Σ c_i α^i` and its derivative, by Horner.
pub fn eval(c: &[f64], a: f64) -> (f64, f64) {
    let (mut f, mut df) = (0.0, 0.0);
    for ci in c.iter().rev() {
        df = df * a + f;
        f = f * a + ci;
    }
    (f, df)
}

/// `Σ c_i α^i` and its first two derivatives, by Horner.
fn eval2(c: &[f64], a: f64) -> (f64, f64, f64) {
    let (mut f, mut df, mut d2f) = (0.0, 0.0, 0.0);
    for ci in c.iter().rev() {
        d2f = d2f * a + 2.0 * df;
        df = df * a + f;
        f = f * a + ci;
    }
    (f, df, d2f)
}

/// The minimiser of the convex polynomial `c` on `[0, hi]`: `hi` if it still descends there,
/// else the root of its derivative (increasing: every term is an even power of a linear
/// function of `α` with weight ≥ 0), by Newton's method from `α = 1` kept inside a shrinking
/// bracket (a bisection step whenever Newton would leave it), until the step is below
/// `1e-12 max(α, 1)`: the cost there is within `~f''·1e-24` of the minimum, far below its
/// rounding.
pub fn minimise_on(c: &[f64], hi: f64) -> f64 {
    let deg = c.iter().rposition(|v| *v != 0.0).unwrap_or(0);
    let c = &c[..=deg];
    if eval(c, hi).1 <= 0.0 {
        return hi;
    }
    let (mut lo, mut up) = (0.0, hi);
    let mut a = 1.0f64.min(hi);
    for _ in 0..100 {
        let (_, d1, d2) = eval2(c, a);
        if d1 > 0.0 {
            up = a;
        } else {
            lo = a;
        }
        let newton = a - d1 / d2;
        let next = if d2 > 0.0 && newton > lo && newton < up {
            newton
        } else {
            0.5 * (lo + up)
        };
        if (next - a).abs() <= 1e-12 * a.abs().max(1.0) || up - lo <= 1e-12 * up.max(1.0) {
            return next;
        }
        a = next;
    }
    a
}

/// The exact line search: the step `α` minimising the cost along the Newton direction, whose
/// polynomial `c` is given ([`cost_polynomial`], or
/// [`super::riccati::newton_step_unless_converged`]'s), exactly (steps up to `settings.max_step`, so
/// longer than 1 where a quartic term slows Newton). The plan moves to `(x + α dx, u + α du)`
/// in the trial buffers: with linear dynamics that is the rollout of `u + α du` to rounding, so
/// no rollout is made (the solver rolls the final plan out once, [`super::Solver`]); its cost
/// is evaluated once. Safeguards: `None` (the caller falls back to [`armijo`]) when the
/// direction does not descend, when the polynomial's slope at 0 disagrees with the slope it was
/// built for (numerically doubtful), or when the cost at `α` misses Armijo's sufficient
/// decrease.
pub fn exact<const NX: usize, const NU: usize>(
    costs: &Costs<NX, NU>,
    settings: &Settings,
    j0: f64,
    slope: f64,
    c: &[f64; MAX_POWER + 1],
    x: &[SVector<f64, NX>],
    u: &[SVector<f64, NU>],
    dx: &[SVector<f64, NX>],
    du: &[SVector<f64, NU>],
    u_trial: &mut [SVector<f64, NU>],
    x_trial: &mut [SVector<f64, NX>],
) -> Option<f64> {
    if slope.is_nan() || slope >= 0.0 {
        return None;
    }
    let doubtful = !c.iter().all(|v| v.is_finite()) || (c[1] - slope).abs() > 1e-6 * slope.abs();
    if doubtful {
        return None;
    }
    let alpha = minimise_on(c, settings.max_step);
    for ((t, u), d) in u_trial.iter_mut().zip(u).zip(du) {
        *t = u + d * alpha;
    }
    for ((t, x), d) in x_trial.iter_mut().zip(x).zip(dx) {
        *t = x + d * alpha;
    }
    // Accepted on the cost itself: the polynomial only chooses the step, so rounding in its
    // coefficients cannot accept a worse plan.
    let j = costs.objective(x_trial, u_trial);
    (j <= j0 + settings.armijo * alpha * slope).then_some(j)
}
