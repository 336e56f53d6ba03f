//! Armijo backtracking on the true cost (thesis Alg. 4.2, corrected per erratum 6): shrink
//! `ρ` until `J(s + ρΔ) ≤ J(s) + μ ρ ∇J'Δ`, then make the one update `s ← s + ρΔ`.
//! Trial plans are rollouts of `u + ρ du`, so they are dynamically feasible.

use super::Settings;
use crate::problem::Problem;
use nalgebra::SVector;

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
        for ((t, u), d) in u_trial.iter_mut().zip(u).zip(du) {
            *t = u + d * rho;
        }
        pb.rollout(x0, u_trial, x_trial);
        let j = pb.objective(x_trial, u_trial);
        if j <= j0 + settings.armijo * rho * slope {
            return Some(j);
        }
        rho *= settings.backtrack;
    }
    None
}
