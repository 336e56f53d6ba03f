//! From a scenario to the problem the controller solves: the model linearised about upright,
//! discretised at the scenario's (or an overriding) rate, the stage terms with scales folded,
//! and the terminal `P` (explicit, or the DARE of the stated quadratic cost).

use crate::lqr::{self, DareError};
use crate::problem::{Problem, ProblemError};
use nalgebra::{DMatrix, DVector};
use stance_common::scenario::{Scenario, TerminalConfig};
use stance_common::{Discrete, discretize};

/// Why the scenario's problem could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// The terminal DARE has no stabilising solution.
    #[error("terminal cost: {0}")]
    Dare(#[from] DareError),
    /// The problem does not fit the solver.
    #[error("problem: {0}")]
    Problem(#[from] ProblemError),
    /// The solver settings are out of range.
    #[error("solver: {0}")]
    Settings(#[from] crate::solver::SettingsError),
}

/// The scenario's model discretised at `dt_s`.
pub fn discrete_model(scenario: &Scenario, dt_s: f64) -> Discrete {
    let (a, b) = scenario.model().continuous();
    discretize(&a, &b, dt_s)
}

/// The terminal matrix `P` for the scenario at `dt_s`, if it has one.
pub fn terminal_matrix(
    scenario: &Scenario,
    d: &Discrete,
) -> Result<Option<DMatrix<f64>>, DareError> {
    Ok(match &scenario.terminal {
        None => None,
        Some(TerminalConfig::Matrix { p }) => {
            Some(DMatrix::from_fn(p.len(), p.len(), |i, j| p[i][j]))
        }
        Some(TerminalConfig::Dare {
            state_weights,
            input_weights,
        }) => {
            let q = DMatrix::from_diagonal(&DVector::from_row_slice(state_weights));
            let r = DMatrix::from_diagonal(&DVector::from_row_slice(input_weights));
            Some(lqr::dare(&d.a, &d.b, &q, &r)?)
        }
    })
}

/// The gain `K` of the plant's `lqr` fallback (`u = -K y`): the DARE gain of
/// `Scenario::fallback_weights` at the scenario's interval; zero for `hold` and `zero`.
pub fn fallback_gain<const NX: usize, const NU: usize>(
    scenario: &Scenario,
) -> Result<nalgebra::SMatrix<f64, NU, NX>, DareError> {
    use stance_common::scenario::FallbackKind;
    if scenario.fallback.kind != FallbackKind::Lqr {
        return Ok(nalgebra::SMatrix::zeros());
    }
    let w = scenario
        .fallback_weights()
        .expect("validated: an lqr fallback has weights");
    let d = discrete_model(scenario, scenario.dt_s);
    let q = DMatrix::from_diagonal(&DVector::from_row_slice(&w.state_weights));
    let r = DMatrix::from_diagonal(&DVector::from_row_slice(&w.input_weights));
    let (k, _) = lqr::lqr(&d.a, &d.b, &q, &r)?;
    Ok(nalgebra::SMatrix::from_fn(|i, j| k[(i, j)]))
}

/// The solver settings the scenario asks for (`[controller]` max_iterations, tolerance).
pub fn settings(scenario: &Scenario) -> crate::solver::Settings {
    crate::solver::Settings {
        max_iterations: scenario.controller.max_iterations,
        tolerance: scenario.controller.tolerance,
        ..crate::solver::Settings::default()
    }
}

/// The fixed-size problem for the scenario, at sampling interval `dt_s` and horizon `horizon`.
pub fn problem<const NX: usize, const NU: usize>(
    scenario: &Scenario,
    dt_s: f64,
    horizon: usize,
) -> Result<Problem<NX, NU>, SetupError> {
    let d = discrete_model(scenario, dt_s);
    let mut cost = scenario.cost_spec_without_dare();
    cost.terminal = terminal_matrix(scenario, &d)?.map(|p| {
        (0..p.nrows())
            .map(|i| p.row(i).iter().copied().collect())
            .collect()
    });
    Ok(Problem::from_spec(&d.a, &d.b, &cost, horizon)?)
}
