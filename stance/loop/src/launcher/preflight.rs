//! Checks before any process starts: every DARE the run will solve at start-up (the terminal
//! cost, an `lqr` / `lqg` gain, the `lqr` fallback, the estimator's filter) has a stabilising
//! solution. A failure is a bad scenario (exit 2) naming the keys that feed it, not a child
//! process dying with a bare numerical message.

use crate::core::Failure;
use crate::core::sizes::with_sizes;
use stance_common::Scenario;
use stance_common::lq::lqr;
use stance_common::scenario::{ControllerKind, FallbackKind, TerminalConfig};
use stance_estimator::{DelayKalman, Filtering};
use stance_plant::MissPolicy;
use std::path::Path;

/// Solves the scenario's start-up DAREs once; `file` names it in the message.
pub fn check(scenario: &Scenario, file: &Path) -> Result<(), Failure> {
    let model = scenario.model();
    with_sizes!(model, |NX, NU| check_sized::<NX, NU>(scenario, file))
}

fn check_sized<const NX: usize, const NU: usize>(
    scenario: &Scenario,
    file: &Path,
) -> Result<(), Failure> {
    let fail = |keys: &str, e: &dyn std::fmt::Display| {
        Failure::usage(format!(
            "{}: {keys}: the DARE has no stabilising solution on this body at dt_s = {} ({e}); \
             it is fed by [body], dt_s and these keys: check their magnitudes",
            file.display(),
            scenario.dt_s
        ))
    };
    let d = scenario.discrete_model(scenario.dt_s);
    if let Some(t) = &scenario.terminal {
        let keys = match t {
            TerminalConfig::Tail => {
                "`[terminal] kind = \"tail\"` (the DARE of the `[[cost]]` terms' quadratic counterpart, with its cross term)"
            }
            _ => "`[terminal]` state_weights, input_weights",
        };
        scenario.cost(&d).map_err(|e| fail(keys, &e))?;
    }
    if let (ControllerKind::Lqr | ControllerKind::Lqg, Some(w)) =
        (scenario.controller.kind, &scenario.controller.lqr)
    {
        lqr::gain_from_weights(&d, w)
            .map_err(|e| fail("`[controller.lqr]` state_weights, input_weights", &e))?;
    }
    if scenario.fallback.kind == FallbackKind::Lqr {
        MissPolicy::<NX, NU>::for_scenario(scenario).map_err(|e| {
            fail(
                "`[fallback.lqr]` (or `[controller.lqr]`) state_weights, input_weights",
                &e,
            )
        })?;
    }
    DelayKalman::<NX, NU>::new(
        scenario,
        Filtering::for_controller(scenario.controller.kind),
    )
    .map_err(|e| {
        fail(
            "the estimator's filter, `[noise]` process_torque_std_nm, measurement_std",
            &e,
        )
    })?;
    Ok(())
}

/// Loads the FMU at `path` against the scenario's `[plant.fmu]` table as the plant will,
/// so a mismatch (a missing variable, a wrong causality, a model-exchange-only FMU, no binary
/// for this platform) is refused before any process starts, naming what does not fit.
pub fn check_fmu(scenario: &Scenario, path: &Path) -> Result<(), Failure> {
    let model = scenario.model();
    with_sizes!(model, |NX, NU| {
        crate::procs::plant::fmu_plant::<NX, NU>(scenario, path).map(drop)
    })
}
