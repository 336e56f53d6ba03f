//! `stance solve`: one open-loop problem, exactly as solved.

use nalgebra::SVector;
use serde_json::{Value, json};
use stance_common::Scenario;
use stance_common::measures::analysis::{median, percentile};
use stance_common::scenario::{LineSearchKind, MAX_HORIZON};
use stance_controller::solver::SolveInfo;
use stance_controller::{Solver, WarmStart, from_scenario};
use stance_loop::core::Failure;
use stance_loop::core::sizes::{describe, describe_states, rows, with_sizes};
use std::path::Path;

/// Solves the scenario's problem at `path` from `x0` and prints it.
pub fn run(
    path: &Path,
    x0: Option<Vec<f64>>,
    horizon: Option<usize>,
    repeat: Option<usize>,
    line_search: Option<LineSearchKind>,
    as_json: bool,
) -> Result<(), Failure> {
    let mut scenario = Scenario::load(path)?;
    if let Some(l) = line_search {
        scenario.controller.line_search = l;
    }
    let model = scenario.model();
    let file = path.display();
    let x0 = x0.unwrap_or_else(|| scenario.initial_state());
    if x0.len() != model.nx() {
        return Err(Failure::usage(format!(
            "--x0 has {} values ({x0:?}): expected {} for {} (SI units: {})",
            x0.len(),
            model.nx(),
            describe(&model),
            describe_states(&model)
        )));
    }
    if let Some(i) = x0.iter().position(|v| !v.is_finite()) {
        return Err(Failure::usage(format!(
            "--x0[{i}] = {}: expected a finite number",
            x0[i]
        )));
    }
    let horizon = horizon.unwrap_or(scenario.controller.horizon);
    if horizon == 0 || horizon > MAX_HORIZON {
        return Err(Failure::usage(format!(
            "--horizon {horizon}: expected a horizon from 1 to {MAX_HORIZON} stages"
        )));
    }
    if repeat == Some(0) {
        return Err(Failure::usage("--repeat 0: expected at least 1 repeat"));
    }
    let out = with_sizes!(model, |NX, NU| solve::<NX, NU>(
        &scenario, &x0, horizon, repeat
    )
    .map_err(|e| Failure::runtime(format!("{file}: {e}")))?);
    if as_json {
        println!(
            "{}",
            serde_json::to_string_pretty(&out).expect("JSON of plain numbers")
        );
    } else {
        print_summary(&scenario, &out);
    }
    Ok(())
}

fn solve<const NX: usize, const NU: usize>(
    scenario: &Scenario,
    x0: &[f64],
    horizon: usize,
    repeat: Option<usize>,
) -> Result<Value, from_scenario::SetupError> {
    let problem = from_scenario::problem::<NX, NU>(scenario, scenario.dt_s, horizon)?;
    let settings = from_scenario::settings(scenario);
    let spec = problem.to_spec();
    let mut solver = Solver::new(problem, settings)?;
    let x0v = SVector::<f64, NX>::from_column_slice(x0);
    let info: SolveInfo = solver.solve(&x0v, WarmStart::Cold);
    let pb = solver.problem();
    let mut terms: Vec<Value> = spec
        .terms
        .iter()
        .map(|t| serde_json::to_value(t).expect("plain data"))
        .collect();
    if let Some(p) = &spec.terminal {
        terms.push(json!({"kind": "terminal_quadratic", "p": rows(p)}));
    }
    // The terms of x_N alone (a `[terminal] kind = "tail"` cost), marked as such.
    for t in &spec.terminal_terms {
        let mut v = serde_json::to_value(t).expect("plain data");
        v["at"] = json!("terminal");
        terms.push(v);
    }
    let mut out = json!({
        "model": scenario.model().name(),
        "dt_s": scenario.dt_s,
        "a": (0..NX).map(|i| (0..NX).map(|j| pb.a[(i, j)]).collect::<Vec<_>>()).collect::<Vec<_>>(),
        "b": (0..NX).map(|i| (0..NU).map(|j| pb.b[(i, j)]).collect::<Vec<_>>()).collect::<Vec<_>>(),
        "horizon": horizon,
        "x0": x0,
        "cost": {"terms": terms},
        "u": solver.inputs().iter().map(|u| u.as_slice().to_vec()).collect::<Vec<_>>(),
        "x": solver.states().iter().map(|x| x.as_slice().to_vec()).collect::<Vec<_>>(),
        "objective": info.objective,
        "iterations": info.iterations,
        "status": info.status.as_str(),
        "line_search": scenario.controller.line_search.as_str(),
        "decrement": info.decrement,
        "solve_ns": info.solve_ns,
    });
    if let Some(k) = repeat {
        let mut times: Vec<f64> = (0..k)
            .map(|_| solver.solve(&x0v, WarmStart::Cold).solve_ns as f64)
            .collect();
        // Whole nanoseconds (the median of evenly many is a mean, rounded).
        let ns = |v: Option<f64>| v.map(|v| v.round() as u64);
        let p99 = ns(percentile(&mut times, 0.99));
        out["timing"] = json!({"repeats": k, "median_ns": ns(median(&mut times)), "p99_ns": p99});
    }
    Ok(out)
}

fn print_summary(scenario: &Scenario, out: &Value) {
    println!(
        "scenario   {} ({})",
        scenario.name,
        out["model"].as_str().unwrap_or("?")
    );
    println!(
        "horizon    {} stages of {} s",
        out["horizon"], scenario.dt_s
    );
    println!("x0         {}", out["x0"]);
    println!(
        "status     {} after {} iterations, {} line search (decrement {:.3e})",
        out["status"].as_str().unwrap_or("?"),
        out["iterations"],
        out["line_search"].as_str().unwrap_or("?"),
        out["decrement"].as_f64().unwrap_or(f64::NAN)
    );
    println!(
        "objective  {:.12e}",
        out["objective"].as_f64().unwrap_or(f64::NAN)
    );
    println!("u_0        {} N*m", out["u"][0]);
    println!(
        "solve time {:.1} us",
        out["solve_ns"].as_f64().unwrap_or(0.0) / 1e3
    );
    if let Some(t) = out.get("timing") {
        println!(
            "timing     {} cold solves: median {:.1} us, p99 {:.1} us",
            t["repeats"],
            t["median_ns"].as_f64().unwrap_or(0.0) / 1e3,
            t["p99_ns"].as_f64().unwrap_or(0.0) / 1e3
        );
    }
}
