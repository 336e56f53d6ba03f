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
    if let Some(w) = local_loop_warning::<NX, NU>(scenario, file) {
        eprintln!("{w}");
    }
    Ok(())
}

/// The warning for an `mpc` scenario whose closed loop, linearised at a lean of 1° to 4°
/// (`stance_controller::local::sweep`: `A + B K_0` with the Riccati pass's gain at the solved
/// plan, in every direction of the joints), is unstable: the smallest such lean, the
/// spectral radius and the time a deviation takes to double there, the terms to blame and the
/// horizon. `None` when it is stable from 1° on (a loop unstable only nearer upright drifts
/// within a bounded lean, as the thesis's quartic costs do by design), or the controller is not
/// `mpc`.
pub fn local_loop_warning<const NX: usize, const NU: usize>(
    scenario: &Scenario,
    file: &Path,
) -> Option<String> {
    let sweep = stance_controller::local::scenario_sweep::<NX, NU>(scenario).ok()??;
    let point = sweep.falls()?;
    let dt = scenario.dt_s;
    let horizon = scenario.controller.horizon;
    let deg = point.lean_rad.to_degrees();
    let state: Vec<String> = point.state.iter().map(|v| format!("{v:.4}")).collect();
    let doubling = if point.spectral_radius > 1.0 {
        format!(
            ": a deviation there doubles every {:.2} s",
            dt * std::f64::consts::LN_2 / point.spectral_radius.ln()
        )
    } else {
        String::new()
    };
    let worst = sweep
        .points
        .iter()
        .max_by(|a, b| a.spectral_radius.total_cmp(&b.spectral_radius))
        .expect("points");
    let worst = if worst.spectral_radius > point.spectral_radius && worst.spectral_radius > 1.0 {
        format!(
            " (the worst, {:.4} at a lean of {:.3}°: doubling every {:.2} s)",
            worst.spectral_radius,
            worst.lean_rad.to_degrees(),
            dt * std::f64::consts::LN_2 / worst.spectral_radius.ln()
        )
    } else {
        String::new()
    };
    let from = sweep.unstable().expect("a falling lean is unstable");
    let from = if from.lean_rad == 0.0 {
        " (and at upright itself)".to_string()
    } else if from.lean_rad < point.lean_rad {
        format!(" (and from {:.3}° on)", from.lean_rad.to_degrees())
    } else {
        String::new()
    };
    let blame = if sweep.culprits.is_empty() {
        "no term of power ≥ 4 alone is to blame (with its square in its place the loop is still \
         unstable): the cost as a whole and the terminal cost at this horizon"
            .to_string()
    } else {
        let names: Vec<String> = sweep
            .culprits
            .iter()
            .map(|&i| describe_term(scenario, i))
            .collect();
        format!(
            "with {} squared instead (its weight at its scale) it is stable there",
            names.join(" or ")
        )
    };
    let terminal = match &scenario.terminal {
        None => "no terminal cost",
        Some(TerminalConfig::Dare { .. }) => {
            "the `dare` terminal cost (its quadratic weights only)"
        }
        Some(TerminalConfig::Matrix { .. }) => "the `matrix` terminal cost",
        Some(TerminalConfig::Tail) => "the `tail` terminal cost",
    };
    Some(format!(
        "{}: warning: the MPC's closed loop linearised about a lean of {deg:.3}°{from} (state {}; \
         A + B K_0, K_0 the Riccati pass's gain at the solved plan) is unstable at horizon \
         {horizon} ({:.2} s) with {terminal}: spectral radius {:.4} per sample{doubling}{worst}; {blame}. \
         A disturbance that holds the body there makes it fall. `[terminal] kind = \"tail\"` (the \
         stage cost's own tail, docs/scenarios.md) holds every horizon; so may a longer horizon",
        file.display(),
        state.join(", "),
        horizon as f64 * dt,
        point.spectral_radius,
    ))
}

/// `[[cost]]` term `i` as the scenario writes it, for messages (1-based, as a reader counts
/// the tables).
fn describe_term(scenario: &Scenario, i: usize) -> String {
    use stance_common::scenario::CostTermConfig as C;
    let what = match &scenario.cost[i] {
        C::State {
            index,
            power,
            scale,
            ..
        } => format!("state {index}, power {power}, scale {scale}"),
        C::Input {
            index,
            power,
            scale,
            ..
        } => format!("input {index}, power {power}, scale {scale}"),
        C::Cop { power, scale, .. } => format!("cop, power {power}, scale {scale} m"),
        C::Linear { power, scale, .. } => format!("linear, power {power}, scale {scale}"),
    };
    format!("`[[cost]]` term {} ({what})", i + 1)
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

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped(name: &str) -> (Scenario, std::path::PathBuf) {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../scenarios")
            .join(name);
        (Scenario::load(&path).unwrap(), path)
    }

    /// Issue 48's variant is warned about before it runs, naming the file, the lean, the
    /// spectral radius, the COP term, the horizon and the terminal cost; the shipped COP
    /// scenario (the same kind of stage cost, the `tail` terminal) and the README's first
    /// scenario (unstable only at upright, a thesis dead zone) are not.
    #[test]
    fn the_cop4_variant_is_warned_about_and_the_shipped_scenarios_are_not() {
        let (mut s, _) = shipped("quiet-standing-mpc.toml");
        s.cost.push(stance_common::scenario::CostTermConfig::Cop {
            weight: 1.0,
            power: 4,
            scale: 0.01,
        });
        s.validate("variant.toml").unwrap();
        let w = local_loop_warning::<4, 2>(&s, Path::new("variant.toml")).expect("a warning");
        for want in [
            "variant.toml: warning:",
            "a lean of 1.000° (and from 0.062° on)",
            "horizon 20 (0.20 s)",
            "the `dare` terminal cost",
            "with `[[cost]]` term 7 (cop, power 4, scale 0.01 m) squared instead",
            "doubles every",
            "kind = \"tail\"",
        ] {
            assert!(w.contains(want), "{want:?} not in {w}");
        }
        for name in ["quiet-standing-cop.toml", "quiet-standing-mpc.toml"] {
            let (s, path) = shipped(name);
            assert_eq!(local_loop_warning::<4, 2>(&s, &path), None, "{name}");
        }
        let (s, path) = shipped("sip-2-2-transient.toml");
        assert_eq!(local_loop_warning::<2, 1>(&s, &path), None);
    }
}
