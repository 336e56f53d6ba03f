//! The structured Newton-KKT solver.
//!
//! * [`riccati`]: one Newton step, i.e. the KKT system of the quadratic model under the linear
//!   dynamics, solved by a backward Riccati recursion with the stage cross terms `S_k`,
//!   O(N (nx+nu)^3). Needs only `R_k + B'P_{k+1}B ≻ 0` (erratum 5): singular state blocks
//!   (quartic terms at zero) are fine.
//! * [`line_search`]: Armijo backtracking on the true cost, one update per iteration
//!   (erratum 6).
//! * [`budget`]: the deadline gate consulted between iterations.
//!
//! Iterates are always rollouts of their inputs, so every plan is dynamically feasible.

pub mod budget;
mod kernels;
pub mod line_search;
pub mod riccati;
mod settings;
mod status;

pub use budget::{Budget, Unlimited};
pub use settings::{LineSearch, Settings, SettingsError};
pub use status::{SolveInfo, Status};

use crate::problem::Problem;
use nalgebra::SVector;
use std::time::Instant;

/// Where the iterations start.
#[derive(Clone, Copy, Debug)]
pub enum WarmStart<'a, const NU: usize> {
    /// No previous plan: the better of zero inputs and the LQ seed
    /// ([`riccati::lq_seed`]).
    Cold,
    /// All inputs zero.
    Zero,
    /// The previous plan shifted by one stage, its last input repeated.
    Shifted,
    /// The previous plan as it is (re-solve from a new state).
    Previous,
    /// These inputs (N of them).
    Given(&'a [SVector<f64, NU>]),
}

/// Newton-KKT solver for one `(model, horizon)`, owning all its workspace.
///
/// [`Solver::new`] allocates every buffer (O(N) fixed-size matrices); [`Solver::solve`]
/// allocates nothing.
pub struct Solver<const NX: usize, const NU: usize> {
    problem: Problem<NX, NU>,
    settings: Settings,
    /// Current plan: states x_0..x_N and inputs u_0..u_{N-1}.
    x: Vec<SVector<f64, NX>>,
    u: Vec<SVector<f64, NU>>,
    /// Line-search trial plan.
    x_trial: Vec<SVector<f64, NX>>,
    u_trial: Vec<SVector<f64, NU>>,
    /// Newton step.
    dx: Vec<SVector<f64, NX>>,
    du: Vec<SVector<f64, NU>>,
    ws: riccati::Workspace<NX, NU>,
}

impl<const NX: usize, const NU: usize> Solver<NX, NU> {
    /// Builds a solver for `problem`, allocating its workspace for the horizon.
    pub fn new(problem: Problem<NX, NU>, settings: Settings) -> Result<Self, SettingsError> {
        settings.validate()?;
        let n = problem.horizon;
        Ok(Solver {
            x: vec![SVector::zeros(); n + 1],
            u: vec![SVector::zeros(); n],
            x_trial: vec![SVector::zeros(); n + 1],
            u_trial: vec![SVector::zeros(); n],
            dx: vec![SVector::zeros(); n + 1],
            du: vec![SVector::zeros(); n],
            ws: riccati::Workspace::new(n),
            problem,
            settings,
        })
    }

    /// The problem being solved.
    pub fn problem(&self) -> &Problem<NX, NU> {
        &self.problem
    }
    /// The settings.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }
    /// Planned states x_0..x_N.
    pub fn states(&self) -> &[SVector<f64, NX>] {
        &self.x
    }
    /// Planned inputs u_0..u_{N-1}.
    pub fn inputs(&self) -> &[SVector<f64, NU>] {
        &self.u
    }

    /// Sets the plan to the rollout of `u` from `x0` (no optimisation).
    #[track_caller]
    pub fn set_plan(&mut self, x0: &SVector<f64, NX>, u: &[SVector<f64, NU>]) {
        self.u.copy_from_slice(u);
        self.problem.rollout(x0, &self.u, &mut self.x);
    }

    /// The last Newton direction `(dx, du)` ([`Solver::newton_step`] computes it).
    pub fn direction(&self) -> (&[SVector<f64, NX>], &[SVector<f64, NU>]) {
        (&self.dx, &self.du)
    }

    /// Computes the Newton step at the current plan; returns `λ²` (the squared Newton
    /// decrement, `-∇J'Δ`).
    pub fn newton_step(&mut self) -> f64 {
        riccati::newton_step(
            &self.problem,
            &self.x,
            &self.u,
            &mut self.ws,
            &mut self.dx,
            &mut self.du,
        )
    }

    /// Solves from `x0` with no deadline.
    pub fn solve(&mut self, x0: &SVector<f64, NX>, warm: WarmStart<'_, NU>) -> SolveInfo {
        self.solve_with_budget(x0, warm, &mut Unlimited)
    }

    /// Solves from `x0`, asking `budget` before each iteration whether one more fits.
    ///
    /// The returned plan is never worse than the warm start's rollout: each accepted step
    /// decreases the true cost (Armijo), and a stopped solve keeps its last accepted iterate.
    pub fn solve_with_budget(
        &mut self,
        x0: &SVector<f64, NX>,
        warm: WarmStart<'_, NU>,
        budget: &mut impl Budget,
    ) -> SolveInfo {
        let t0 = Instant::now();
        let n = self.problem.horizon;
        match warm {
            WarmStart::Cold | WarmStart::Zero => self.u.iter_mut().for_each(|u| u.fill(0.0)),
            WarmStart::Shifted => {
                self.u.copy_within(1..n, 0);
            }
            WarmStart::Previous => {}
            WarmStart::Given(u) => {
                assert_eq!(
                    u.len(),
                    n,
                    "warm start has {} inputs, horizon is {n}",
                    u.len()
                );
                self.u.copy_from_slice(u);
            }
        }
        if !x0.iter().all(|v| v.is_finite()) {
            self.u.iter_mut().for_each(|u| u.fill(0.0));
            self.x.iter_mut().for_each(|x| x.fill(0.0));
            return SolveInfo {
                status: Status::InvalidInput,
                iterations: 0,
                decrement: f64::NAN,
                objective: f64::NAN,
                solve_ns: elapsed_ns(t0),
            };
        }
        self.problem.rollout(x0, &self.u, &mut self.x);
        let mut objective = self.problem.objective(&self.x, &self.u);
        if let WarmStart::Cold = warm {
            riccati::lq_seed(
                &self.problem,
                x0,
                &mut self.ws,
                &mut self.u_trial,
                &mut self.x_trial,
            );
            let seeded = self.problem.objective(&self.x_trial, &self.u_trial);
            if seeded < objective {
                std::mem::swap(&mut self.u, &mut self.u_trial);
                std::mem::swap(&mut self.x, &mut self.x_trial);
                objective = seeded;
            }
        }
        let mut decrement = f64::INFINITY;
        let mut iterations = 0;
        budget.start();
        let status = loop {
            if iterations >= self.settings.max_iterations {
                break Status::IterationLimit;
            }
            if !budget.allows_iteration(iterations) {
                break if iterations == 0 {
                    Status::Fallback
                } else {
                    Status::BudgetExhausted
                };
            }
            let lambda2 = self.newton_step();
            decrement = 0.5 * lambda2;
            if decrement
                <= self.settings.tolerance * objective.abs().max(self.settings.tolerance_floor)
            {
                budget.iteration_done(iterations);
                break Status::Converged;
            }
            iterations += 1;
            let exact = match self.settings.line_search {
                LineSearch::Exact => line_search::exact(
                    &self.problem,
                    &self.settings,
                    x0,
                    objective,
                    -lambda2,
                    &self.x,
                    &self.u,
                    &self.dx,
                    &self.du,
                    &mut self.u_trial,
                    &mut self.x_trial,
                ),
                LineSearch::Armijo => None,
            };
            let accepted = exact.or_else(|| {
                line_search::armijo(
                    &self.problem,
                    &self.settings,
                    x0,
                    objective,
                    -lambda2,
                    &self.u,
                    &self.du,
                    &mut self.u_trial,
                    &mut self.x_trial,
                )
            });
            budget.iteration_done(iterations - 1);
            match accepted {
                Some(j) => {
                    std::mem::swap(&mut self.u, &mut self.u_trial);
                    std::mem::swap(&mut self.x, &mut self.x_trial);
                    objective = j;
                }
                None => break Status::LineSearchStalled,
            }
        };
        SolveInfo {
            status,
            iterations,
            decrement,
            objective,
            solve_ns: elapsed_ns(t0),
        }
    }
}

fn elapsed_ns(t0: Instant) -> u64 {
    t0.elapsed().as_nanos().min(u64::MAX as u128) as u64
}
