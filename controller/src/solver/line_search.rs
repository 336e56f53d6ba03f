//! The step along the Newton direction.
//!
//! * [`armijo`]: backtracking on the true cost (thesis Alg. 4.2, corrected per erratum 6):
//!   shrink `ρ` until `J(s + ρΔ) ≤ J(s) + μ ρ ∇J'Δ`, then make the one update `s ← s + ρΔ`.
//! * [`exact`]: with linear dynamics the cost along the direction is a polynomial in the step
//!   ([`cost_polynomial`]), convex, minimised exactly on `[0, max_step]` ([`minimise_on`]);
//!   far from the optimum a quartic term makes the full Newton step too short (for `x⁴` alone
//!   it moves `x` to `2x/3`), which the exact step corrects. Where Newton converges
//!   quadratically the exact search first tries the unit step ([`unit_step`]), taken where the
//!   quadratic model predicts its cost, without the direction's polynomial.
//!
//! Every trial plan, Armijo's and the exact step's, is the step's closed-loop rollout
//! ([`closed_loop_trial`]): a rollout of its inputs bit for bit, so every plan a solve returns is
//! dynamically feasible, and one that stays the intended plan on an unstable body over a long
//! horizon, whatever the start.

use super::costs::Polynomial;
use super::kernels::affine;
use super::{Costs, Settings};
use crate::problem::{MAX_POWER, Problem};
use nalgebra::{SMatrix, SVector};

/// The plan `step` along the Newton direction, rolled out in closed loop with the step's gains
/// (`riccati::Workspace::gains`): `ũ_k = u_k + step·k_k + K_k (x̃_k − x_k)`, `x̃_{k+1} = A x̃_k +
/// B ũ_k`, into the trial buffers; returns its true cost (summed in the same pass, beside the
/// rollout's dependent chain).
///
/// With linear dynamics this is the plan `(x + step·dx, u + step·du)` (the step's
/// `du_k = K_k dx_k + k_k`, its `dx` the rollout of `du`), and it is a rollout of its inputs bit
/// for bit ([`Problem::next_state`]). The feedback is what keeps it that plan in floating point,
/// from any start: an open-loop rollout of `u + step·du`, or the sum `x + step·dx` where the
/// start's states are huge (an open-loop warm start), carries the rounding of the inputs
/// amplified by the unstable body's growth over the horizon (about 1e28 for the ankle-hip
/// model over N = 160 stages of 0.1 s); the closed loop damps it.
pub fn closed_loop_trial<const NX: usize, const NU: usize>(
    pb: &Problem<NX, NU>,
    costs: &Costs<NX, NU>,
    (gain, feedforward): (&[SMatrix<f64, NU, NX>], &[SVector<f64, NU>]),
    (x, u): (&[SVector<f64, NX>], &[SVector<f64, NU>]),
    step: f64,
    u_trial: &mut [SVector<f64, NU>],
    x_trial: &mut [SVector<f64, NX>],
) -> f64 {
    // The ankle-hip sizes on AVX2: the chain in registers (`kernels::avx2::trial_4x2`, the
    // same plan and cost bit for bit), the cost summed as each input is made.
    #[cfg(target_arch = "x86_64")]
    if NX == 4 && NU == 2 && std::arch::is_x86_feature_detected!("avx2") {
        let mut j = 0.0;
        // SAFETY: the CPU has AVX2 (detected); NX = 4, NU = 2; the lengths are asserted there.
        unsafe {
            super::kernels::avx2::trial_4x2(
                &pb.a,
                &pb.b,
                (gain, feedforward),
                (x, u),
                step,
                u_trial,
                x_trial,
                |xk, uk| j += costs.stage_cost(xk, uk),
            )
        };
        return j + costs.terminal_cost(&x_trial[u.len()]);
    }
    generic_trial(
        pb,
        costs,
        (gain, feedforward),
        (x, u),
        step,
        u_trial,
        x_trial,
    )
}

/// [`closed_loop_trial`] on the generic kernels.
fn generic_trial<const NX: usize, const NU: usize>(
    pb: &Problem<NX, NU>,
    costs: &Costs<NX, NU>,
    (gain, feedforward): (&[SMatrix<f64, NU, NX>], &[SVector<f64, NU>]),
    (x, u): (&[SVector<f64, NX>], &[SVector<f64, NU>]),
    step: f64,
    u_trial: &mut [SVector<f64, NU>],
    x_trial: &mut [SVector<f64, NX>],
) -> f64 {
    // The stage cost is summed as each input is made (its state is known then), beside the
    // rollout's dependent chain.
    let mut j = 0.0;
    pb.rollout_closed_loop(
        &x[0],
        |k, xk| {
            let uk = affine(&gain[k], &(xk - x[k]), &(u[k] + feedforward[k] * step));
            j += costs.stage_cost(xk, &uk);
            uk
        },
        u_trial,
        x_trial,
    );
    j + costs.terminal_cost(&x_trial[u.len()])
}

/// Backtracks along the Newton direction; on success the trial buffers hold the accepted plan and its cost is
/// returned. `None` when no step length gives sufficient decrease (or the slope is not a
/// descent direction).
pub fn armijo<const NX: usize, const NU: usize>(
    pb: &Problem<NX, NU>,
    costs: &Costs<NX, NU>,
    gains: (&[SMatrix<f64, NU, NX>], &[SVector<f64, NU>]),
    settings: &Settings,
    j0: f64,
    slope: f64,
    plan: (&[SVector<f64, NX>], &[SVector<f64, NU>]),
    u_trial: &mut [SVector<f64, NU>],
    x_trial: &mut [SVector<f64, NX>],
) -> Option<f64> {
    if slope.is_nan() || slope >= 0.0 {
        return None;
    }
    let mut rho = 1.0;
    for _ in 0..=settings.max_backtracks {
        let j = closed_loop_trial(pb, costs, gains, plan, rho, u_trial, x_trial);
        if j <= j0 + settings.armijo * rho * slope {
            return Some(j);
        }
        rho *= settings.backtrack;
    }
    None
}

/// The Newton step itself (`α = 1`), for the exact search where Newton converges quadratically
/// (`Solver::solve_with_budget`): the closed-loop trial at 1, its cost returned if it meets
/// Armijo's test and the quadratic model's prediction. Along the Newton direction the model is
/// `J0 − λ² α + λ² α²/2` (the direction's curvature is `λ²`, the reduced Hessian being exact
/// with linear dynamics and no ridge), so it predicts a decrease of `λ²/2` at the unit step; the
/// terms of third and fourth order are what it leaves out, and they are what moves the
/// minimiser away from the unit step. Accepted when the actual decrease is within
/// `UNIT_MODEL_TOL` of `λ²/2`; `None` (the caller makes the exact search) otherwise.
pub fn unit_step<const NX: usize, const NU: usize>(
    pb: &Problem<NX, NU>,
    costs: &Costs<NX, NU>,
    gains: (&[SMatrix<f64, NU, NX>], &[SVector<f64, NU>]),
    settings: &Settings,
    j0: f64,
    lambda2: f64,
    plan: (&[SVector<f64, NX>], &[SVector<f64, NU>]),
    u_trial: &mut [SVector<f64, NU>],
    x_trial: &mut [SVector<f64, NX>],
) -> Option<f64> {
    if lambda2.is_nan() || lambda2 <= 0.0 {
        return None;
    }
    let j = closed_loop_trial(pb, costs, gains, plan, 1.0, u_trial, x_trial);
    let predicted = 0.5 * lambda2;
    let sufficient = j <= j0 - settings.armijo * lambda2;
    (sufficient && ((j0 - j) - predicted).abs() <= UNIT_MODEL_TOL * predicted).then_some(j)
}

/// How far the unit step's decrease may be from the quadratic model's for [`unit_step`] to take
/// it (relative).
const UNIT_MODEL_TOL: f64 = 0.1;

/// Armijo's shortest trial, `backtrack^max_backtracks` (its loop's last, by repeated
/// multiplication: exact for the default factor 0.5): a shorter step is no step, and the exact
/// search refuses one.
fn shortest_step(settings: &Settings) -> f64 {
    settings.backtrack.powi(settings.max_backtracks as i32)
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
/// function of `α` with weight ≥ 0), by Newton's method kept inside a shrinking bracket (a
/// bisection step whenever Newton would leave it), until the step is below
/// `1e-12 max(α, 1)`: the cost there is within `~f''·1e-24` of the minimum, far below its
/// rounding.
///
/// Newton starts at the root itself where the derivative is a cubic or less (the thesis's
/// powers, 2 and 4; [`quartic_minimiser`]), so it only polishes it (one or two steps); from
/// `α = 1` otherwise. From `α = 1` a dominant quartic term makes Newton on the derivative
/// contract by only 2/3 per step (22 steps where the minimiser is 1e-3, as along the first
/// step from an LQ seed on an unstable body).
pub fn minimise_on(c: &[f64], hi: f64) -> f64 {
    minimise_counting(c, hi).0
}

/// [`minimise_on`] and the Newton or bisection steps it took.
fn minimise_counting(c: &[f64], hi: f64) -> (f64, usize) {
    let deg = c.iter().rposition(|v| *v != 0.0).unwrap_or(0);
    let c = &c[..=deg];
    if eval(c, hi).1 <= 0.0 {
        return (hi, 0);
    }
    let (mut lo, mut up) = (0.0, hi);
    let start = match quartic_minimiser(c) {
        Some(a) if a > 0.0 && a < hi => a,
        _ => 1.0,
    };
    let mut a = start.min(hi);
    for steps in 1..=100 {
        let (_, d1, d2) = eval2(c, a);
        if d1 > 0.0 {
            up = a;
        } else {
            lo = a;
        }
        let newton = a - d1 / d2;
        let tol = 1e-12 * a.abs().max(1.0);
        // Converged: checked before the bracket, which a Newton step of a rounding's size can
        // leave (`a` itself is the bracket's end when `d1` is a tiny positive rounding), and
        // the bisection taken then would throw the closed-form root away (33 steps back to it,
        // seen along the first step from a small lean).
        if d2 > 0.0 && (newton - a).abs() <= tol {
            return (newton.clamp(0.0, hi), steps);
        }
        let next = if d2 > 0.0 && newton > lo && newton < up {
            newton
        } else {
            0.5 * (lo + up)
        };
        if (next - a).abs() <= tol || up - lo <= 1e-12 * up.max(1.0) {
            return (next, steps);
        }
        a = next;
    }
    (a, 100)
}

/// The real root of the derivative of a convex polynomial of degree 2 to 4 (`c`, lowest
/// first, trimmed), in closed form: `−c1 / 2c2` for a quadratic; for a quartic the one real
/// root of the increasing cubic `4c4 α³ + 3c3 α² + 2c2 α + c1` (Cardano's formula on the
/// depressed cubic `s³ + P s + Q`, `P ≥ 0` for an increasing cubic, in the form without
/// cancellation: `s = w − P/(3w)`, `w = −sign(Q) ∛(|Q|/2 + √((Q/2)² + (P/3)³))`). `None` for
/// other degrees or where the formula is not finite; a starting point only (its rounding is
/// polished by [`minimise_on`]'s Newton steps).
fn quartic_minimiser(c: &[f64]) -> Option<f64> {
    let root = match c.len() {
        3 => -c[1] / (2.0 * c[2]),
        5 => {
            let (a, b, cc, d) = (4.0 * c[4], 3.0 * c[3], 2.0 * c[2], c[1]);
            let shift = b / (3.0 * a);
            let p = (3.0 * a * cc - b * b) / (3.0 * a * a);
            let q = (2.0 * b * b * b - 9.0 * a * b * cc + 27.0 * a * a * d) / (27.0 * a * a * a);
            let disc = (0.5 * q) * (0.5 * q) + (p / 3.0) * (p / 3.0) * (p / 3.0);
            // Negative (rounding in a nearly double root) or NaN: no closed form.
            if disc.is_nan() || disc < 0.0 {
                return None;
            }
            let w = -(0.5 * q.abs() + disc.sqrt()).cbrt() * q.signum();
            let s = if w == 0.0 { 0.0 } else { w - p / (3.0 * w) };
            s - shift
        }
        _ => return None,
    };
    root.is_finite().then_some(root)
}

/// The exact line search: the step `α` minimising the cost along the Newton direction, whose
/// polynomial `c` is given ([`cost_polynomial`], or
/// [`super::riccati::newton_step_unless_converged`]'s), exactly (steps up to `settings.max_step`,
/// so longer than 1 where a quartic term slows Newton). The plan `α` along the direction is
/// rolled out into the trial buffers ([`closed_loop_trial`], as Armijo's trials) and its cost
/// evaluated once.
/// Safeguards: `None` (the caller falls back to [`armijo`]) when the direction does not descend,
/// when the polynomial's slope at 0 disagrees with the slope it was built for (numerically
/// doubtful), when `α` is shorter than Armijo's shortest trial (`backtrack^max_backtracks`),
/// or when the cost at `α` misses Armijo's sufficient decrease.
pub fn exact<const NX: usize, const NU: usize>(
    pb: &Problem<NX, NU>,
    costs: &Costs<NX, NU>,
    gains: (&[SMatrix<f64, NU, NX>], &[SVector<f64, NU>]),
    settings: &Settings,
    j0: f64,
    slope: f64,
    c: &[f64; MAX_POWER + 1],
    plan: (&[SVector<f64, NX>], &[SVector<f64, NU>]),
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
    // A step shorter than Armijo's shortest trial is no step: accepted, it would leave the plan
    // where it is, the next iteration would find the same direction, and the solve would stall
    // there until its iteration cap instead of turning to the ridged step that a failed line
    // search brings (`Solver::solve_with_budget`). Seen where the direction's tail states are
    // huge (ankle-hip, N = 160, from (0.2, 0.1, 0.1, −0.1): |dx_N| ≈ 1e12, the polynomial's
    // fourth coefficient 4.5e49 and its minimiser 8e-18).
    if alpha < shortest_step(settings) {
        return None;
    }
    // Accepted on the cost itself: the polynomial only chooses the step, so rounding in its
    // coefficients cannot accept a worse plan.
    let j = closed_loop_trial(pb, costs, gains, plan, alpha, u_trial, x_trial);
    (j <= j0 + settings.armijo * alpha * slope).then_some(j)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx2_trial_is_the_generic_trial_bit_for_bit() {
        if !super::super::kernels::avx2::cpu_has_avx2() {
            return;
        }
        // The ankle-hip problem, its LQ seed and the first Newton step's gains from there.
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../scenarios/ankle-hip-ankle-strategy.toml");
        let sc = stance_common::Scenario::load(&path).unwrap();
        let pb = crate::from_scenario::problem::<4, 2>(&sc, sc.dt_s, 40).unwrap();
        let costs = Costs::new(&pb);
        let mut ws = super::super::riccati::Workspace::new(&pb);
        let (mut u, mut x) = (vec![SVector::zeros(); 40], vec![SVector::zeros(); 41]);
        let x0 = SVector::<f64, 4>::from_column_slice(&sc.initial_state());
        super::super::riccati::lq_seed(&pb, &x0, &mut ws, &mut u, &mut x);
        super::super::riccati::newton_gains_unless_converged(
            &pb,
            &x,
            &u,
            &mut ws,
            f64::NEG_INFINITY,
        )
        .unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for step in [0.0, 0.25, 1.0, 2.7] {
            let (mut ut, mut xt) = (u.clone(), x.clone());
            let (mut ug, mut xg) = (u.clone(), x.clone());
            let j = closed_loop_trial(&pb, &costs, ws.gains(), (&x, &u), step, &mut ut, &mut xt);
            let jg = generic_trial(&pb, &costs, ws.gains(), (&x, &u), step, &mut ug, &mut xg);
            assert_eq!(j.to_bits(), jg.to_bits(), "step {step}: cost");
            for k in 0..40 {
                assert_eq!(
                    bits(ut[k].as_slice()),
                    bits(ug[k].as_slice()),
                    "step {step}: u_{k}"
                );
            }
            for k in 0..=40 {
                assert_eq!(
                    bits(xt[k].as_slice()),
                    bits(xg[k].as_slice()),
                    "step {step}: x_{k}"
                );
            }
            // A rollout of its inputs, and not the plan it started from (but at step 0).
            let mut xr = vec![SVector::zeros(); 41];
            pb.rollout(&x0, &ut, &mut xr);
            assert_eq!(xr, xt, "step {step}: the rollout of its inputs");
            assert_eq!(step == 0.0, ut == u, "step {step}");
        }
    }

    /// `Σ_t w_t (v_t + α d_t)^p_t`, lowest coefficient first.
    fn convex(terms: &[(f64, f64, f64, u32)]) -> [f64; 5] {
        let mut c = [0.0; 5];
        for &(w, v, d, p) in terms {
            let binom: &[f64] = if p == 2 {
                &[1.0, 2.0, 1.0]
            } else {
                &[1.0, 4.0, 6.0, 4.0, 1.0]
            };
            for (i, b) in binom.iter().enumerate() {
                c[i] += w * b * v.powi(p as i32 - i as i32) * d.powi(i as i32);
            }
        }
        c
    }

    /// The root of the increasing derivative on `[0, hi]` by bisection to the last bit.
    fn bisect(c: &[f64], hi: f64) -> f64 {
        let (mut lo, mut up) = (0.0f64, hi);
        for _ in 0..200 {
            let mid = 0.5 * (lo + up);
            if eval(c, mid).1 > 0.0 {
                up = mid;
            } else {
                lo = mid;
            }
        }
        0.5 * (lo + up)
    }

    #[test]
    fn the_closed_form_start_is_the_root_and_the_minimiser_matches_bisection() {
        let mut s = 7u64;
        let mut next = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        let mut cases: Vec<[f64; 5]> = (0..200)
            .map(|_| {
                let terms: Vec<_> = (0..6)
                    .map(|i| {
                        let scale = 10f64.powf(3.0 * next());
                        (
                            scale * next().abs(),
                            next().abs(),
                            -next().abs() * 2.0,
                            if i % 2 == 0 { 4 } else { 2 },
                        )
                    })
                    .collect();
                convex(&terms)
            })
            .collect();
        // Along the first step from an LQ seed on the unstable ankle-hip body (a quartic
        // term dominating: from α = 1 Newton needed 22 steps).
        cases.push([
            0.004818832608708711,
            -0.00185505320158943,
            0.0009275266007947151,
            -9.717099908926503,
            327114.67108235235,
        ]);
        // Descent directions only (the exact line search is not made otherwise).
        assert!(cases.iter().all(|c| c[1] < 0.0));
        // A pure quadratic.
        cases.push([1.0, -3.0, 2.0, 0.0, 0.0]);
        // Along the first step from a small lean (ankle-hip, (0.02, 0.01, 0, 0)): at the
        // closed-form root the derivative rounds to +6.8e-21; a bracket checked before
        // convergence bisected away from it and took 33 steps back.
        cases.push([
            0.004803982769797857,
            -3.463213762642177e-5,
            1.7316068813210906e-5,
            0.0009357531007432572,
            0.020671978007192546,
        ]);
        let mut most_steps = 0;
        for c in &cases {
            let want = bisect(c, 8.0);
            let (got, steps) = minimise_counting(c, 8.0);
            if want < 8.0 {
                most_steps = most_steps.max(steps);
            }
            assert!(
                (got - want).abs() <= 1e-12 * want.max(1.0),
                "{c:?}: {got} vs bisection {want}"
            );
            if want < 8.0 {
                let deg = c.iter().rposition(|v| *v != 0.0).unwrap();
                let start = quartic_minimiser(&c[..=deg]).expect("degree 2 or 4");
                assert!(
                    (start - want).abs() <= 1e-6 * want.max(1e-3),
                    "{c:?}: closed form {start} vs {want}"
                );
            }
        }
        // From the closed-form root Newton only polishes.
        assert!(most_steps <= 3, "{most_steps} steps from the closed form");
    }
}
