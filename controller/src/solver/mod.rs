//! The structured Newton-KKT solver.
//!
//! * [`riccati`]: one Newton step, i.e. the KKT system of the quadratic model under the linear
//!   dynamics, solved by a backward Riccati recursion with the stage cross terms `S_k`,
//!   O(N (nx+nu)^3). Needs only `R_k + B'P_{k+1}B ≻ 0` (erratum 5): singular state blocks
//!   (quartic terms at zero) are fine.
//! * [`line_search`]: Armijo backtracking on the true cost, one update per iteration
//!   (erratum 6), or the exact minimiser along the direction (a polynomial in the step).
//! * [`budget`]: the deadline gate consulted between iterations.
//!
//! Convergence is judged on the Newton decrement `λ²/2`, from the backward pass at the plan, or,
//! after a step that nearly met the tolerance, from a bound on it by the last pass's factors
//! ([`riccati::decrement_bound`]), which saves the pass that would only have confirmed it.
//!
//! Every plan a solve returns is a rollout of its inputs, bit for bit, so it is dynamically
//! feasible: every trial of either line search is the step's closed-loop rollout
//! ([`line_search::closed_loop_trial`]), which also keeps it the intended plan where an
//! open-loop rollout of an unstable body would amplify rounding beyond use (long horizons).

pub mod budget;
mod costs;
pub(crate) mod kernels;
pub mod line_search;
pub mod riccati;
mod settings;
mod status;

pub use budget::{Budget, Unlimited};
pub use costs::Costs;
pub use settings::{LineSearch, Settings, SettingsError};
pub use status::{SolveInfo, Status};

use crate::problem::{MAX_POWER, Problem};
use nalgebra::{SMatrix, SVector};
use std::time::Instant;

/// Where the iterations start.
#[derive(Clone, Copy, Debug)]
pub enum WarmStart<'a, const NU: usize> {
    /// No previous plan: the better of zero inputs and the LQ seed
    /// ([`riccati::lq_seed`]).
    Cold,
    /// All inputs zero.
    Zero,
    /// The previous plan shifted by one stage, its last input repeated, rolled out in closed
    /// loop with the last step's gains (`Solver::warm_in_closed_loop`).
    Shifted,
    /// The previous plan as it is (re-solve from a new state), rolled out the same way.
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
    /// The cost along the Newton direction, as a polynomial in the step (exact line search).
    polynomial: [f64; MAX_POWER + 1],
    ws: riccati::Workspace<NX, NU>,
    /// Warm starts dropped for a cold start (a non-finite plan or cost).
    dropped_warm_starts: u64,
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
            polynomial: [0.0; MAX_POWER + 1],
            ws: riccati::Workspace::new(&problem),
            problem,
            settings,
            dropped_warm_starts: 0,
        })
    }

    /// Warm starts dropped for a cold start so far: a previous plan (or given inputs) whose
    /// rollout from the new state is not finite, or whose cost overflows.
    pub fn dropped_warm_starts(&self) -> u64 {
        self.dropped_warm_starts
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

    /// The last Newton direction `(dx, du)` ([`Solver::newton_step`] computes it; a solve only
    /// with the exact line search: backtracking needs the step's gains alone).
    pub fn direction(&self) -> (&[SVector<f64, NX>], &[SVector<f64, NU>]) {
        (&self.dx, &self.du)
    }

    /// Computes the Newton step at the current plan; returns `λ²` (the squared Newton
    /// decrement, `-∇J'Δ`). With the exact line search, the cost along it too.
    pub fn newton_step(&mut self) -> f64 {
        let exact = self.settings.line_search == LineSearch::Exact;
        riccati::newton_step_unless_converged(
            &self.problem,
            &self.x,
            &self.u,
            &mut self.ws,
            &mut self.dx,
            &mut self.du,
            Some(&mut self.polynomial).filter(|_| exact),
            f64::NEG_INFINITY,
        )
        .unwrap_or_else(|l| l)
    }

    /// The plan's local feedback gain `K_0` (`du_0 = K_0 dx_0`): the first stage's gain of a
    /// Newton step's Riccati pass at the current plan. At a solution (gradient zero) it is the
    /// derivative of the solved first input with respect to the initial state (the implicit
    /// function theorem on the KKT conditions), so `A + B K_0` is the MPC's closed loop
    /// linearised about the plan's initial state. Runs one backward pass (no allocation).
    pub fn feedback_gain(&mut self) -> SMatrix<f64, NU, NX> {
        riccati::newton_gains_unless_converged(
            &self.problem,
            &self.x,
            &self.u,
            &mut self.ws,
            f64::NEG_INFINITY,
        )
        .unwrap_or_else(|l| l);
        self.ws.gains().0[0]
    }

    /// Solves from `x0` with no deadline.
    pub fn solve(&mut self, x0: &SVector<f64, NX>, warm: WarmStart<'_, NU>) -> SolveInfo {
        self.solve_with_budget(x0, warm, &mut Unlimited)
    }

    /// Solves from `x0`, asking `budget` before each iteration whether one more fits.
    ///
    /// The returned plan is never worse than the warm start's rollout: each accepted step
    /// decreases the true cost (Armijo's test) and a stopped solve keeps its last accepted
    /// iterate. Its steps: [`Solver::start`] (the warm start, or the cold one), then
    /// [`Solver::stop_before_iteration`] and [`Solver::iterate`] in turn, and the check of what
    /// is returned.
    pub fn solve_with_budget(
        &mut self,
        x0: &SVector<f64, NX>,
        warm: WarmStart<'_, NU>,
        budget: &mut impl Budget,
    ) -> SolveInfo {
        let t0 = Instant::now();
        if !x0.iter().all(|v| v.is_finite()) {
            return self.refuse(Status::InvalidInput, t0);
        }
        // A state whose cost overflows even with no torque is no body's: nothing can be
        // judged from it (every decrement would be NaN).
        let Some(objective) = self.start(x0, warm) else {
            return self.refuse(Status::InvalidInput, t0);
        };
        let mut it = Iterate {
            objective,
            decrement: f64::INFINITY,
            iterations: 0,
            ridge: 0.0,
            bound_due: false,
            last_lambda2: None,
        };
        self.set_ridge(it.ridge);
        budget.start();
        let status = loop {
            if let Some(status) = self.stop_before_iteration(&mut it, budget) {
                break status;
            }
            if let Some(status) = self.iterate(&mut it, budget) {
                break status;
            }
        };
        // What a solve returns is checked: a non-finite objective or plan is never reported
        // as a usable one.
        if !(it.objective.is_finite() && self.plan_is_finite()) {
            return SolveInfo {
                iterations: it.iterations,
                ..self.refuse(Status::NumericalFailure, t0)
            };
        }
        SolveInfo {
            status,
            iterations: it.iterations,
            decrement: it.decrement,
            objective: it.objective,
            solve_ns: elapsed_ns(t0),
        }
    }

    /// Sets the plan to the start `warm` names from `x0` and returns its objective: the warm
    /// start's, or, where that is no plan (a NaN or an infinity in it, or a cost that
    /// overflows: the plan of an absurd state, or gains of a failed solve), the cold start's,
    /// the warm one dropped and counted. The cold start is the better of zero inputs and the
    /// LQ seed. `None` when even zero inputs give no finite cost.
    fn start(&mut self, x0: &SVector<f64, NX>, warm: WarmStart<'_, NU>) -> Option<f64> {
        let n = self.problem.horizon;
        match warm {
            WarmStart::Cold | WarmStart::Zero => self.zero_plan(x0),
            WarmStart::Shifted => self.warm_in_closed_loop(x0, 1),
            WarmStart::Previous => self.warm_in_closed_loop(x0, 0),
            WarmStart::Given(u) => {
                assert_eq!(
                    u.len(),
                    n,
                    "warm start has {} inputs, horizon is {n}",
                    u.len()
                );
                self.u.copy_from_slice(u);
                self.problem.rollout(x0, &self.u, &mut self.x);
            }
        }
        let mut objective = self.ws.costs.objective(&self.x, &self.u);
        let warm = match warm {
            WarmStart::Shifted | WarmStart::Previous | WarmStart::Given(_)
                if !(objective.is_finite() && self.plan_is_finite()) =>
            {
                self.dropped_warm_starts += 1;
                self.zero_plan(x0);
                objective = self.ws.costs.objective(&self.x, &self.u);
                WarmStart::Cold
            }
            w => w,
        };
        if !objective.is_finite() {
            return None;
        }
        if let WarmStart::Cold = warm {
            riccati::lq_seed(
                &self.problem,
                x0,
                &mut self.ws,
                &mut self.u_trial,
                &mut self.x_trial,
            );
            let seeded = self.ws.costs.objective(&self.x_trial, &self.u_trial);
            if seeded < objective {
                std::mem::swap(&mut self.u, &mut self.u_trial);
                std::mem::swap(&mut self.x, &mut self.x_trial);
                objective = seeded;
            }
        }
        Some(objective)
    }

    /// The decrement below which the plan is converged: the tolerance relative to the
    /// objective. A ridged step's decrement is not Newton's: no convergence is judged on it.
    fn stop_decrement(&self, it: &Iterate) -> f64 {
        if it.ridge > 0.0 {
            f64::NEG_INFINITY
        } else {
            self.settings.tolerance * it.objective.abs().max(self.settings.tolerance_floor)
        }
    }

    /// What ends the solve before another iteration, if anything: the bound on the new plan's
    /// decrement meeting the tolerance (converged), the iteration cap, the budget.
    fn stop_before_iteration(
        &mut self,
        it: &mut Iterate,
        budget: &mut impl Budget,
    ) -> Option<Status> {
        let stop = self.stop_decrement(it);
        // Converged, too, when the bound on the new plan's decrement meets the tolerance:
        // the pass below would have found it converged (its λ² is at most the bound), so
        // it is not made. It is tried only where the last step's decrement was within
        // BOUND_WITHIN of the tolerance (it costs about a third of a pass: ankle-hip N = 40,
        // `bench/examples/bound_cost.rs`). It comes before the
        // iteration cap and the budget: it is no iteration, and a plan it proves converged
        // is reported so after the last iteration they allowed. (Due only after a step
        // made with no ridge, so the ridge is 0 here.)
        if it.bound_due {
            let bound = riccati::decrement_bound(
                &self.problem,
                (&self.x, &self.u),
                (&self.x_trial, &self.u_trial),
                &self.ws,
            );
            if let Some(b) = bound.filter(|b| 0.5 * b <= stop) {
                it.decrement = 0.5 * b;
                return Some(Status::Converged);
            }
        }
        if it.iterations >= self.settings.max_iterations {
            return Some(Status::IterationLimit);
        }
        if !budget.allows_iteration(it.iterations) {
            return Some(if it.iterations == 0 {
                Status::Fallback
            } else {
                Status::BudgetExhausted
            });
        }
        None
    }

    /// One Newton iteration: the backward pass (converged when its decrement meets the
    /// tolerance), the direction where the line search needs it, the line search, and the
    /// plan it accepts or the larger ridge after a failed one. `Some` when the solve ends.
    fn iterate(&mut self, it: &mut Iterate, budget: &mut impl Budget) -> Option<Status> {
        let stop = self.stop_decrement(it);
        let exact_search = self.settings.line_search == LineSearch::Exact;
        // The backward pass alone: backtracking needs only the step's gains (its trials are
        // their closed-loop rollouts, its slope the pass's `−λ²`); the exact search keeps
        // the gradients for the direction and its polynomial, formed below (and not at all
        // where the unit step is taken).
        let (pb, x, u) = (&self.problem, &self.x, &self.u);
        let pass = if exact_search {
            riccati::newton_gains_keeping_gradient_unless_converged(pb, x, u, &mut self.ws, stop)
        } else {
            riccati::newton_gains_unless_converged(pb, x, u, &mut self.ws, stop)
        };
        let lambda2 = match pass {
            Ok(l) if 0.5 * l > stop => l,
            Ok(l) | Err(l) => {
                it.decrement = 0.5 * l;
                budget.iteration_done(it.iterations);
                return Some(Status::Converged);
            }
        };
        // Where Newton converges quadratically (the decrement fell at least QUADRATIC_FALL
        // in the last step) the unit step is the minimiser along the direction to within
        // its own smallness: the exact search takes it without forming the direction and
        // its polynomial, if the quadratic model predicts its cost
        // (`line_search::unit_step`); otherwise, as everywhere else, the exact minimiser.
        let unit = (exact_search
            && self.settings.unit_step
            && it.ridge == 0.0
            && it
                .last_lambda2
                .is_some_and(|l| lambda2 <= QUADRATIC_FALL * l))
        .then(|| {
            line_search::unit_step(
                &self.problem,
                &self.ws.costs,
                self.ws.gains(),
                &self.settings,
                it.objective,
                lambda2,
                (&self.x, &self.u),
                &mut self.u_trial,
                &mut self.x_trial,
            )
        })
        .flatten();
        let lambda2 = if exact_search && unit.is_none() {
            // The forward pass's slope, as `riccati::newton_step_unless_converged` returns it.
            let l = riccati::direction(
                &self.problem,
                &self.x,
                &self.u,
                &mut self.ws,
                &mut self.dx,
                &mut self.du,
                Some(&mut self.polynomial),
            );
            // As the pass's `Ok(l)` is judged above (a NaN slope ends the solve too).
            if l.is_nan() || 0.5 * l <= stop {
                it.decrement = 0.5 * l;
                budget.iteration_done(it.iterations);
                return Some(Status::Converged);
            }
            l
        } else {
            lambda2
        };
        it.last_lambda2 = Some(lambda2);
        it.decrement = 0.5 * lambda2;
        it.iterations += 1;
        let accepted = self.line_search(unit, exact_search, it.objective, lambda2);
        budget.iteration_done(it.iterations - 1);
        self.take_step(it, accepted, stop)
    }

    /// The line search along the step (its gains, and with the exact search the direction and
    /// its polynomial): the unit step where it was taken, else the exact minimiser, else
    /// Armijo's backtracking. The accepted plan is `(x_trial, u_trial)`, its cost returned.
    fn line_search(
        &mut self,
        unit: Option<f64>,
        exact_search: bool,
        objective: f64,
        lambda2: f64,
    ) -> Option<f64> {
        let exact = unit.or_else(|| {
            exact_search
                .then(|| {
                    line_search::exact(
                        &self.problem,
                        &self.ws.costs,
                        self.ws.gains(),
                        &self.settings,
                        objective,
                        -lambda2,
                        &self.polynomial,
                        (&self.x, &self.u),
                        &mut self.u_trial,
                        &mut self.x_trial,
                    )
                })
                .flatten()
        });
        exact.or_else(|| {
            line_search::armijo(
                &self.problem,
                &self.ws.costs,
                self.ws.gains(),
                &self.settings,
                objective,
                -lambda2,
                (&self.x, &self.u),
                &mut self.u_trial,
                &mut self.x_trial,
            )
        })
    }

    /// After the line search: the accepted plan becomes the plan (the ridge shrinking), or the
    /// ridge grows after a failed search; `Some` when it can grow no more (stalled).
    ///
    /// The Levenberg-Marquardt weight of the proximal term (relative to the plan's state
    /// Hessian scale, `riccati::Workspace::set_state_ridge`) is 0, the plain Newton step,
    /// unless a line search failed; then it grows tenfold per failure from RIDGE_MIN at the
    /// same iterate, and shrinks tenfold per accepted step back to 0.
    fn take_step(&mut self, it: &mut Iterate, accepted: Option<f64>, stop: f64) -> Option<Status> {
        match accepted {
            Some(j) => {
                // The plan the pass was made at is now (x_trial, u_trial).
                std::mem::swap(&mut self.u, &mut self.u_trial);
                std::mem::swap(&mut self.x, &mut self.x_trial);
                it.objective = j;
                it.bound_due = self.settings.stop_by_bound
                    && it.ridge == 0.0
                    && it.decrement <= BOUND_WITHIN * stop;
                if it.ridge > 0.0 {
                    it.ridge = if it.ridge > RIDGE_MIN {
                        it.ridge / 10.0
                    } else {
                        0.0
                    };
                    self.set_ridge(it.ridge);
                }
                None
            }
            None => {
                it.bound_due = false;
                it.ridge = if it.ridge == 0.0 {
                    RIDGE_MIN
                } else {
                    it.ridge * 10.0
                };
                if it.ridge > RIDGE_MAX || !self.set_ridge(it.ridge) {
                    return Some(Status::LineSearchStalled);
                }
                None
            }
        }
    }

    /// Ends a solve with `status` and no plan: every input and state zero.
    fn refuse(&mut self, status: Status, t0: Instant) -> SolveInfo {
        self.u.iter_mut().for_each(|u| u.fill(0.0));
        self.x.iter_mut().for_each(|x| x.fill(0.0));
        SolveInfo {
            status,
            iterations: 0,
            decrement: f64::NAN,
            objective: f64::NAN,
            solve_ns: elapsed_ns(t0),
        }
    }

    /// The plan as zero inputs rolled out from `x0`.
    fn zero_plan(&mut self, x0: &SVector<f64, NX>) {
        self.u.iter_mut().for_each(|u| u.fill(0.0));
        self.problem.rollout(x0, &self.u, &mut self.x);
    }

    /// Every planned input and state is finite.
    fn plan_is_finite(&self) -> bool {
        self.u.iter().all(|u| u.iter().all(|v| v.is_finite()))
            && self.x.iter().all(|x| x.iter().all(|v| v.is_finite()))
    }
}

/// Where a solve's iterations stand.
struct Iterate {
    /// The plan's objective.
    objective: f64,
    /// `λ²/2` of the last Newton step (or the bound on it).
    decrement: f64,
    /// Iterations taken.
    iterations: usize,
    /// The proximal term's weight ([`Solver::take_step`]).
    ridge: f64,
    /// Whether the plan is a plain Newton step's result whose decrement the last pass's
    /// factors may bound within the tolerance (`riccati::decrement_bound`).
    bound_due: bool,
    /// The last iteration's λ² (for the exact search's unit step; none before the first).
    last_lambda2: Option<f64>,
}

/// The smallest and largest Levenberg-Marquardt weights, relative to the plan's state Hessian
/// scale ([`riccati::Workspace::state_hessian_scale`]): a line search that fails at
/// `RIDGE_MAX` (the step then about 1e-2 of a gradient step's length) ends the solve stalled.
const RIDGE_MIN: f64 = 1e-8;
/// How far above the tolerance a step's `λ²/2` may be for the next plan's decrement bound to
/// be tried: Newton's convergence being quadratic near the optimum, a step that starts within
/// it usually ends within the tolerance. Measured (ankle-hip N = 40, cold from Table 6.2's
/// state and from the small lean, both line searches): the bound is tried once per solve, after
/// the last step, and stops it every time; the earlier steps' decrements are 6e4 times the
/// tolerance and more.
const BOUND_WITHIN: f64 = 1e4;
const RIDGE_MAX: f64 = 1e2;
/// The fall of the decrement in one step (`λ²_k ≤ QUADRATIC_FALL λ²_{k−1}`) from which the
/// exact search tries the unit step first (`line_search::unit_step`): a hundredfold, where the
/// linear phase of a fourth power's tail falls by 0.05-0.1 per step (ankle-hip from Table 6.2's
/// state) and Newton's quadratic phase by its own decrement's order.
const QUADRATIC_FALL: f64 = 1e-2;

impl<const NX: usize, const NU: usize> Solver<NX, NU> {
    /// The previous plan shifted by `shift` stages (0 or 1; the last input repeated), rolled out
    /// from `x0` in closed loop with the last step's gains: `ũ_k = u_{k+s} + K_{k+s} (x̃_k −
    /// x_{k+s})` (index capped at the last stage, the reference state at `x_N`). Where `x0`
    /// is the plan's own state this is the plan, bit for bit; where it is not (the next
    /// sample's estimate), the gains steer the rollout back to the plan instead of letting the
    /// difference grow with the unstable body over the horizon, as an open-loop rollout of the
    /// shifted inputs does (at N = 160 with the COP model: planned rms torques of 6e20-1e48 N·m).
    fn warm_in_closed_loop(&mut self, x0: &SVector<f64, NX>, shift: usize) {
        let n = self.problem.horizon;
        let (gain, _) = self.ws.gains();
        let (x, u) = (&self.x, &self.u);
        self.problem.rollout_closed_loop(
            x0,
            |k, xk| {
                let r = (k + shift).min(n - 1);
                kernels::affine(&gain[r], &(xk - x[(k + shift).min(n)]), &u[r])
            },
            &mut self.u_trial,
            &mut self.x_trial,
        );
        std::mem::swap(&mut self.u, &mut self.u_trial);
        std::mem::swap(&mut self.x, &mut self.x_trial);
    }

    /// Sets the workspace's state ridge to `weight` times the current plan's state Hessian
    /// scale; `false` when that scale is zero (a ridge cannot change the step).
    fn set_ridge(&mut self, weight: f64) -> bool {
        if weight == 0.0 {
            self.ws.set_state_ridge(None);
            return true;
        }
        let scale = self.ws.state_hessian_scale(&self.x, &self.u);
        self.ws.set_state_ridge(Some(scale.map(|s| weight * s)));
        scale.iter().any(|s| *s > 0.0)
    }
}

fn elapsed_ns(t0: Instant) -> u64 {
    t0.elapsed().as_nanos().min(u64::MAX as u128) as u64
}
