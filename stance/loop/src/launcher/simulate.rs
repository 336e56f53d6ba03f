//! `stance simulate`: plant, estimator and controller step code in one process, no IPC, as
//! fast as possible; the same run directory as `stance run` (lockstep runs equal it bit for
//! bit).

use crate::core::Failure;
use crate::core::records::{
    controller_header, estimator_header, plant_header, push_command, push_estimate, push_plant,
};
use crate::core::rundir::{self, Summarised};
use crate::core::sizes::with_sizes;
use nalgebra::SVector;
use serde_json::json;
use stance_common::Scenario;
use stance_common::measures::table::Table;
use stance_controller::policy::Policy;
use stance_estimator::{DelayKalman, Filtering};
use stance_plant::Plant;
use std::path::Path;

/// Runs the scenario in one process, writes `dir` (tables, trajectory, summary) and returns
/// the merged trajectory and summary. `verbose`: say so when the body falls.
pub fn simulate(scenario: &Scenario, dir: &Path, verbose: bool) -> Result<Summarised, Failure> {
    let model = scenario.model();
    with_sizes!(model, |NX, NU| simulate_sized::<NX, NU>(
        scenario, dir, verbose
    ))
}

/// The three step codes of one tick, in the order the loop runs them.
pub struct Step<'a, const NX: usize, const NU: usize> {
    /// What the plant showed.
    pub tick: &'a stance_plant::Tick<NX, NU>,
    /// What the estimator made of it.
    pub estimate: &'a stance_estimator::EstimateOut<NX>,
    /// The estimator's update time, ns.
    pub estimate_ns: u64,
    /// The controller's answer.
    pub torque: &'a SVector<f64, NU>,
    /// How the controller got it.
    pub info: &'a stance_controller::SolveInfo,
}

/// The end of a stepped run.
pub struct Stepped<const NX: usize, const NU: usize> {
    /// When the body fell, s (the run stopped there).
    pub fell_at_s: Option<f64>,
    /// The plant, the estimator and the policy as they ended (for their counters).
    pub parts: (Plant<NX, NU>, DelayKalman<NX, NU>, Policy<NX, NU>),
}

/// Runs the scenario's plant, estimator and controller step code for `ticks` ticks in one
/// process (the order of `stance run` in lockstep), handing each tick to `each`; stops early
/// if the body falls. `stance simulate` and `stance fit` both run on it.
pub fn step<const NX: usize, const NU: usize>(
    scenario: &Scenario,
    ticks: usize,
    mut each: impl FnMut(Step<'_, NX, NU>),
) -> Result<Stepped<NX, NU>, Failure> {
    let mut plant = Plant::<NX, NU>::new(scenario);
    let mut est = DelayKalman::<NX, NU>::new(
        scenario,
        Filtering::for_controller(scenario.controller.kind),
    )
    .map_err(|e| Failure::runtime(format!("estimator: {e}")))?;
    let mut policy = Policy::<NX, NU>::new(scenario, scenario.dt_s, scenario.controller.horizon)
        .map_err(|e| Failure::runtime(format!("controller: {e}")))?;
    let mut command: Option<SVector<f64, NU>> = None;
    let mut fell_at_s = None;
    for k in 0..ticks as u64 {
        let tick = plant.begin_tick(command);
        let t0 = std::time::Instant::now();
        let out = est.update(k, &tick.y, &tick.applied);
        let estimate_ns = t0.elapsed().as_nanos() as u64;
        let (u, info) = policy.compute(&out.control);
        each(Step {
            tick: &tick,
            estimate: &out,
            estimate_ns,
            torque: &u,
            info: &info,
        });
        est.record_command(k, u);
        command = Some(u);
        plant.end_tick();
        if plant.fallen() {
            fell_at_s = Some((k + 1) as f64 * scenario.dt_s);
            break;
        }
    }
    Ok(Stepped {
        fell_at_s,
        parts: (plant, est, policy),
    })
}

fn simulate_sized<const NX: usize, const NU: usize>(
    scenario: &Scenario,
    dir: &Path,
    verbose: bool,
) -> Result<Summarised, Failure> {
    let model = scenario.model();
    let n = scenario.samples();
    let mut tp = Table::with_capacity(plant_header(&model), n);
    let mut te = Table::with_capacity(estimator_header(&model), n);
    let mut tc = Table::with_capacity(controller_header(&model), n);
    let done = step::<NX, NU>(scenario, n, |s| {
        push_plant(&mut tp, s.tick, scenario.dt_s, false, f64::NAN);
        push_estimate(
            &mut te,
            s.tick.k,
            &s.estimate.now,
            &s.estimate.control,
            s.estimate_ns,
            false,
        );
        push_command(&mut tc, s.tick.k, s.torque, s.info);
    })?;
    let fell_at_s = done.fell_at_s;
    if let (Some(t), true) = (fell_at_s, verbose) {
        eprintln!(
            "stance: the body fell at t = {t:.2} s (a joint beyond 90°); the run stops there"
        );
    }
    let (plant, est, policy) = done.parts;
    let io = Failure::io(dir);
    for (t, name) in [(&tp, "plant"), (&te, "estimator"), (&tc, "controller")] {
        t.write_csv(&dir.join(format!("{name}.csv")))
            .map_err(Failure::io(dir))?;
    }
    let (trajectory, _) = rundir::merge(dir).map_err(Failure::io(dir))?;
    let summary = rundir::summarize(
        dir,
        scenario,
        &trajectory,
        "simulate",
        json!({"simulate": {"exit": 0, "gated_measurements": est.gated(), "reinitialisations": est.reinitialised(), "saturated_commands": {"controller": policy.saturated(), "plant": plant.saturated()}}, "fell_at_s": fell_at_s}),
    )
    .map_err(io)?;
    Ok(Summarised {
        trajectory,
        summary,
    })
}
