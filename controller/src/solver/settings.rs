//! Solver settings: plain public fields, one `Default`, `validate()`.

/// Settings of the Newton-KKT solver.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// Cap on Newton iterations per solve.
    pub max_iterations: usize,
    /// Converged when `λ²/2 ≤ tolerance · max(|J|, tolerance_floor)`, `λ` the Newton decrement.
    pub tolerance: f64,
    /// Objective magnitude below which the tolerance is absolute.
    pub tolerance_floor: f64,
    /// Armijo sufficient-decrease parameter μ ∈ (0, 0.5).
    pub armijo: f64,
    /// Backtracking factor η ∈ (0, 1).
    pub backtrack: f64,
    /// Cap on backtracking steps per iteration.
    pub max_backtracks: usize,
    /// How the step along the Newton direction is chosen.
    pub line_search: LineSearch,
    /// Longest step the exact line search may take (> 0; 1 is the Newton step).
    pub max_step: f64,
    /// Judge convergence after a step by a bound on the new plan's decrement from the last
    /// pass's factors where that bound can meet the tolerance
    /// ([`super::riccati::decrement_bound`]): the same plans and iterations, one backward
    /// pass fewer per converged solve where it does; being no iteration, it is made before the
    /// iteration cap and the budget are asked, so a plan it proves converged after the last
    /// iteration they allow is reported converged. `false`: always a pass.
    pub stop_by_bound: bool,
    /// With the exact line search: where Newton converges quadratically (the decrement fell a
    /// hundredfold in the last step), take the unit step without forming the direction and its
    /// polynomial if the quadratic model predicts its cost to 10 %
    /// ([`super::line_search::unit_step`]), else the exact minimiser. The same optimum; about
    /// 0.6 µs less per such step (ankle-hip N = 40). `false`: the polynomial at every step.
    pub unit_step: bool,
}

/// The line search of each Newton iteration: the scenario's `[controller] line_search`, one
/// type for both (`Armijo`: backtracking from the Newton step, thesis Alg. 4.2, the default;
/// `Exact`: the exact minimiser of the cost along the Newton direction, a polynomial in the
/// step with linear dynamics, steps longer than 1 allowed, Armijo where it is doubtful; never a
/// worse plan than Armijo's, in fewer iterations: `controller/tests/line_search.rs`).
pub use stance_common::scenario::LineSearchKind as LineSearch;

impl Default for Settings {
    fn default() -> Self {
        Settings {
            max_iterations: 50,
            tolerance: 1e-12,
            tolerance_floor: 1e-18,
            armijo: 1e-4,
            backtrack: 0.5,
            max_backtracks: 40,
            line_search: LineSearch::Armijo,
            max_step: 8.0,
            stop_by_bound: true,
            unit_step: true,
        }
    }
}

/// A setting outside its range.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("solver setting `{name}` = {value}: expected {expected}")]
pub struct SettingsError {
    /// Field name.
    pub name: &'static str,
    /// Value found.
    pub value: String,
    /// Accepted range.
    pub expected: &'static str,
}

impl Settings {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), SettingsError> {
        let bad = |name, value: String, expected| {
            Err(SettingsError {
                name,
                value,
                expected,
            })
        };
        if self.max_iterations == 0 {
            return bad("max_iterations", self.max_iterations.to_string(), "≥ 1");
        }
        if !(self.tolerance > 0.0 && self.tolerance < 1.0) {
            return bad("tolerance", self.tolerance.to_string(), "in (0, 1)");
        }
        if !(self.tolerance_floor > 0.0 && self.tolerance_floor.is_finite()) {
            return bad(
                "tolerance_floor",
                self.tolerance_floor.to_string(),
                "finite and > 0",
            );
        }
        if !(self.armijo > 0.0 && self.armijo < 0.5) {
            return bad("armijo", self.armijo.to_string(), "in (0, 0.5)");
        }
        if !(self.backtrack > 0.0 && self.backtrack < 1.0) {
            return bad("backtrack", self.backtrack.to_string(), "in (0, 1)");
        }
        if !(self.max_step >= 1.0 && self.max_step.is_finite()) {
            return bad("max_step", self.max_step.to_string(), "finite and ≥ 1");
        }
        Ok(())
    }
}
