//! `stance simulate`: plant, estimator and controller step code in one process, no IPC, as fast
//! as possible; the same run directory as `stance run`.

use crate::records::{
    controller_header, estimator_header, plant_header, push_command, push_estimate, push_plant,
};
use crate::{Failure, rundir};
use nalgebra::SVector;
use serde_json::json;
use stance_common::Scenario;
use stance_common::table::Table;
use stance_controller::policy::Policy;
use stance_estimator::{DelayKalman, Filtering};
use stance_plant::Plant;
use std::path::Path;

/// Runs the scenario in one process and writes `dir`.
pub fn simulate<const NX: usize, const NU: usize>(
    scenario: &Scenario,
    dir: &Path,
    verbose: bool,
) -> Result<(), Failure> {
    let model = scenario.model();
    let n = scenario.samples();
    let mut plant = Plant::<NX, NU>::new(scenario);
    let mut est = DelayKalman::<NX, NU>::new(
        scenario,
        Filtering::for_controller(scenario.controller.kind),
    )
    .map_err(|e| Failure::runtime(format!("estimator: {e}")))?;
    let mut policy = Policy::<NX, NU>::new(scenario, scenario.dt_s, scenario.controller.horizon)
        .map_err(|e| Failure::runtime(format!("controller: {e}")))?;
    let mut tp = Table::with_capacity(plant_header(&model), n);
    let mut te = Table::with_capacity(estimator_header(&model), n);
    let mut tc = Table::with_capacity(controller_header(&model), n);
    let mut command: Option<SVector<f64, NU>> = None;
    let mut fell_at_s = None;
    for k in 0..n as u64 {
        let tick = plant.begin_tick(command);
        push_plant(&mut tp, &tick, scenario.dt_s, false, f64::NAN);
        let t0 = std::time::Instant::now();
        let out = est.update(k, &tick.y, &tick.applied);
        push_estimate(
            &mut te,
            k,
            &out.now,
            &out.control,
            t0.elapsed().as_nanos() as u64,
        );
        let (u, info) = policy.compute(&out.control);
        push_command(&mut tc, k, &u, &info);
        est.record_command(k, u);
        command = Some(u);
        plant.end_tick();
        if plant.fallen() {
            let t = (k + 1) as f64 * scenario.dt_s;
            if verbose {
                eprintln!(
                    "stance: the body fell at t = {t:.2} s (a joint beyond 90°); the run stops there"
                );
            }
            fell_at_s = Some(t);
            break;
        }
    }
    let io = |e: std::io::Error| Failure::runtime(format!("{}: {e}", dir.display()));
    tp.write_csv(&dir.join("plant.csv")).map_err(io)?;
    te.write_csv(&dir.join("estimator.csv")).map_err(io)?;
    tc.write_csv(&dir.join("controller.csv")).map_err(io)?;
    let (traj, _) = rundir::merge(dir).map_err(io)?;
    let s = rundir::summarize(
        dir,
        scenario,
        &traj,
        "simulate",
        json!({"simulate": {"exit": 0}, "fell_at_s": fell_at_s}),
    )
    .map_err(io)?;
    if verbose {
        rundir::print_summary(&s);
        crate::report_cmd::report(dir)?;
    }
    Ok(())
}
