//! From a scenario to the problem the controller solves: the model linearised about upright,
//! discretised at the scenario's (or an overriding) rate, the stage terms with scales folded,
//! and the terminal `P` (explicit, or the DARE of the stated quadratic cost), built once by
//! [`Scenario::cost`].

use crate::problem::{Problem, ProblemError};
use stance_common::Scenario;
use stance_common::lq::lqr::DareError;

/// Why the scenario's problem could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// A DARE (the terminal cost, or an LQR gain) has no stabilising solution.
    #[error("DARE: {0}")]
    Dare(#[from] DareError),
    /// The problem does not fit the solver.
    #[error("problem: {0}")]
    Problem(#[from] ProblemError),
    /// The solver settings are out of range.
    #[error("solver: {0}")]
    Settings(#[from] crate::solver::SettingsError),
}

/// The solver settings the scenario asks for (`[controller]` max_iterations, tolerance).
pub fn settings(scenario: &Scenario) -> crate::solver::Settings {
    crate::solver::Settings {
        max_iterations: scenario.controller.max_iterations,
        tolerance: scenario.controller.tolerance,
        line_search: scenario.controller.line_search,
        ..crate::solver::Settings::default()
    }
}

/// The fixed-size problem for the scenario, at sampling interval `dt_s` and horizon `horizon`.
pub fn problem<const NX: usize, const NU: usize>(
    scenario: &Scenario,
    dt_s: f64,
    horizon: usize,
) -> Result<Problem<NX, NU>, SetupError> {
    let d = scenario.discrete_model(dt_s);
    let cost = scenario.cost(&d)?;
    Ok(Problem::from_spec(&d.a, &d.b, &cost, horizon)?)
}
