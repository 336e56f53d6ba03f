//! How a solve ended. Not an error: every status but `InvalidInput` and `NumericalFailure`
//! comes with a usable, dynamically feasible plan that is no worse than the warm start.

use serde::Serialize;

/// How a solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Hash)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// The Newton decrement met the tolerance.
    Converged,
    /// `max_iterations` ran out first.
    IterationLimit,
    /// The line search found no sufficient decrease (the iterate is at the limit of
    /// floating-point resolution); the plan is the last accepted iterate.
    LineSearchStalled,
    /// The deadline budget stopped the iterations early; the plan is the last accepted iterate.
    BudgetExhausted,
    /// Not even one iteration fitted in the budget; the plan is the shifted warm start.
    Fallback,
    /// The initial state was not finite, or its cost overflows (a state no body has: the
    /// controller refuses such estimates before they reach the solver); the plan is all zeros
    /// and was not optimised.
    InvalidInput,
    /// The iterations ended on a non-finite objective or plan; the plan is all zeros, and a
    /// warm start from it is dropped for a cold one. Not seen on any problem of the
    /// scenarios: a guard, so no solve ever reports a non-finite plan as usable.
    NumericalFailure,
}

impl Status {
    /// The solve returned no plan (its input was refused, or its result was not finite): there
    /// is no torque of it to apply and nothing to warm-start from.
    pub fn gave_no_plan(self) -> bool {
        matches!(self, Status::InvalidInput | Status::NumericalFailure)
    }

    /// Every status, in a fixed order (for per-run counts).
    pub const ALL: [Status; 7] = [
        Status::Converged,
        Status::IterationLimit,
        Status::LineSearchStalled,
        Status::BudgetExhausted,
        Status::Fallback,
        Status::InvalidInput,
        Status::NumericalFailure,
    ];

    /// `snake_case` name.
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Converged => "converged",
            Status::IterationLimit => "iteration_limit",
            Status::LineSearchStalled => "line_search_stalled",
            Status::BudgetExhausted => "budget_exhausted",
            Status::Fallback => "fallback",
            Status::InvalidInput => "invalid_input",
            Status::NumericalFailure => "numerical_failure",
        }
    }

    /// Stable numeric code for messages on the wire.
    pub fn code(self) -> u32 {
        const _: () = assert!(Status::ALL.len() <= stance_common::wire::stats::MAX_STATUSES);
        Status::ALL.iter().position(|s| *s == self).unwrap_or(0) as u32
    }
}

/// What a solve did.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SolveInfo {
    /// How it ended.
    pub status: Status,
    /// Newton iterations taken (steps accepted or tried).
    pub iterations: usize,
    /// `λ²/2` at the last computed Newton step (an estimate of `J - J*`), or, for a solve that
    /// converged by the decrement bound (`Settings::stop_by_bound`), that bound on the returned
    /// plan's `λ²/2`.
    pub decrement: f64,
    /// Objective of the returned plan.
    pub objective: f64,
    /// Wall time of the solve, ns.
    pub solve_ns: u64,
}

impl SolveInfo {
    /// A law that needs no iterations (a gain, a map lookup, the bare chain): converged in 0
    /// iterations, with the objective (NaN where there is none) and the time it took.
    pub fn without_iterations(objective: f64, solve_ns: u64) -> Self {
        SolveInfo {
            status: Status::Converged,
            iterations: 0,
            decrement: 0.0,
            objective,
            solve_ns,
        }
    }
}
