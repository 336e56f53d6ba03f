//! The step along the Newton direction.
//!
//! * [`armijo`]: backtracking on the true cost (thesis Alg. 4.2, corrected per erratum 6):
//!   shrink `ρ` until `J(s + ρΔ) ≤ J(s) + μ ρ ∇J'Δ`, then make the one update `s ← s + ρΔ`.
//! * [`exact`]: with linear dynamics the cost along the direction is a polynomial in the step
//!   ([`cost_polynomial`]), convex, minimised exactly on `[0, max_step]` ([`minimise_on`]);
//!   far from the optimum a quartic term makes the full Newton step too short (for `x⁴` alone
//!   it moves `x` to `2x/3`), which the exact step corrects.
//!
//! Trial plans are rollouts of `u + ρ du`, so they are dynamically feasible.

use super::Settings;
use crate::problem::Problem;
use nalgebra::SVector;

/// The trial plan `u + step·du`, rolled out into the trial buffers; returns its true cost.
fn trial<const NX: usize, const NU: usize>(
    pb: &Problem<NX, NU>,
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
    pb.objective(x_trial, u_trial)
}

/// Backtracks along `du`; on success the trial buffers hold the accepted plan and its cost is
/// returned. `None` when no step length gives sufficient decrease (or the slope is not a
/// descent direction).
pub fn armijo<const NX: usize, const NU: usize>(
    pb: &Problem<NX, NU>,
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
        let j = trial(pb, x0, u, du, rho, u_trial, x_trial);
        if j <= j0 + settings.armijo * rho * slope {
            return Some(j);
        }
        rho *= settings.backtrack;
    }
    None
}

/// Highest power a cost term may have (the scenario validates even powers to 16).
const MAX_DEGREE: usize = 16;

/// The cost along the Newton direction as a polynomial in the step `α`: with linear dynamics
/// the plan `u + α du` rolls out to `x + α dx`, so every term `w (v + α d)^p` and the
/// terminal `(x + α dx)' P (x + α dx)` is a polynomial in `α`. Coefficients, lowest first,
/// from one pass over the stages (no rollout).
pub fn cost_polynomial<const NX: usize, const NU: usize>(
    pb: &Problem<NX, NU>,
    x: &[SVector<f64, NX>],
    u: &[SVector<f64, NU>],
    dx: &[SVector<f64, NX>],
    du: &[SVector<f64, NU>],
) -> [f64; MAX_DEGREE + 1] {
    let mut c = [0.0f64; MAX_DEGREE + 1];
    let mut add = |w: f64, v: f64, d: f64, p: u32| {
        // w Σ_i C(p, i) v^{p-i} d^i α^i; the thesis's powers 2 and 4 written out.
        if p == 2 {
            c[0] += w * v * v;
            c[1] += 2.0 * w * v * d;
            c[2] += w * d * d;
            return;
        }
        if p == 4 {
            let (v2, d2) = (v * v, d * d);
            c[0] += w * v2 * v2;
            c[1] += 4.0 * w * v2 * v * d;
            c[2] += 6.0 * w * v2 * d2;
            c[3] += 4.0 * w * v * d2 * d;
            c[4] += w * d2 * d2;
            return;
        }
        let p = (p as usize).min(MAX_DEGREE);
        let (mut vp, mut dp) = ([1.0f64; MAX_DEGREE + 1], [1.0f64; MAX_DEGREE + 1]);
        for j in 1..=p {
            vp[j] = vp[j - 1] * v;
            dp[j] = dp[j - 1] * d;
        }
        let mut binom = w;
        for i in 0..=p {
            c[i] += binom * vp[p - i] * dp[i];
            binom = binom * (p - i) as f64 / (i + 1) as f64;
        }
    };
    let n = pb.horizon;
    for k in 0..n {
        for t in &pb.terms {
            if let (Some(v), Some(d)) = (
                t.value_of(&x[k], Some(&u[k])),
                t.value_of(&dx[k], Some(&du[k])),
            ) {
                add(t.weight, v, d, t.power);
            }
        }
    }
    for t in &pb.terms {
        if let (Some(v), Some(d)) = (t.value_of(&x[n], None), t.value_of(&dx[n], None)) {
            add(t.weight, v, d, t.power);
        }
    }
    if let Some(p) = &pb.terminal {
        let (xn, dn) = (&x[n], &dx[n]);
        c[0] += (xn.transpose() * p * xn)[0];
        c[1] += 2.0 * (dn.transpose() * p * xn)[0];
        c[2] += (dn.transpose() * p * dn)[0];
    }
    c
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
/// bracket (a bisection step whenever Newton would leave it), to machine precision.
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
        if (next - a).abs() <= 4.0 * f64::EPSILON * a.abs().max(f64::MIN_POSITIVE)
            || up - lo <= f64::EPSILON * up
        {
            return next;
        }
        a = next;
    }
    a
}

/// The exact line search: the step minimising the cost along `du` exactly (steps up to
/// `settings.max_step`, so longer than 1 where a quartic term slows Newton), then one
/// rollout of it. Safeguards: `None` (the caller falls back to [`armijo`]) when the direction
/// does not descend, when the polynomial's slope at 0 disagrees with `slope` (numerically
/// doubtful), or when the rolled-out plan misses Armijo's sufficient decrease.
pub fn exact<const NX: usize, const NU: usize>(
    pb: &Problem<NX, NU>,
    settings: &Settings,
    x0: &SVector<f64, NX>,
    j0: f64,
    slope: f64,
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
    let c = cost_polynomial(pb, x, u, dx, du);
    if !c.iter().all(|v| v.is_finite()) || (c[1] - slope).abs() > 1e-6 * slope.abs().max(1e-300) {
        return None;
    }
    let alpha = minimise_on(&c, settings.max_step);
    let j = trial(pb, x0, u, du, alpha, u_trial, x_trial);
    (j <= j0 + settings.armijo * alpha * slope).then_some(j)
}
