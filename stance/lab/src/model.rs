//! `stance model`.

use serde_json::json;
use stance_common::{Scenario, discretize};
use stance_loop::core::Failure;
use stance_loop::core::sizes::{describe_inputs, describe_states, rows};
use std::path::Path;

/// Prints the model of the scenario at `path`.
pub fn run(path: &Path, as_json: bool) -> Result<(), Failure> {
    let scenario = Scenario::load(path)?;
    let model = scenario.model();
    let (a, b) = model.continuous();
    let d = discretize(&a, &b, scenario.dt_s);
    let (c, e) = model.cop_linear();
    if as_json {
        let out = json!({
            "model": model.name(),
            "states": model.states(),
            "inputs": model.inputs(),
            "dt_s": scenario.dt_s,
            "continuous": {"a": rows(&a), "b": rows(&b)},
            "discrete": {"a": rows(&d.a), "b": rows(&d.b)},
            "cop_linear": {"c": c, "e": e},
            "parameters": model.parameters(),
        });
        println!(
            "{}",
            serde_json::to_string_pretty(&out).expect("JSON of plain numbers")
        );
    } else {
        println!("model      {}", model.name());
        println!("states     {}", describe_states(&model));
        println!("inputs     {}", describe_inputs(&model));
        println!("dt         {} s", scenario.dt_s);
        println!("parameters");
        for (k, v) in model.parameters() {
            println!("  {k:<24} {v:.6}");
        }
        println!("continuous A (1/s) = {a:.6}B = {b:.6}");
        println!("discrete   A = {:.8}B = {:.8}", d.a, d.b);
        println!("linearised COP deviation (m) = c·x + e·u, c = {c:?}, e = {e:?}");
    }
    Ok(())
}
