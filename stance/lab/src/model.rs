//! `stance model`.

use serde_json::json;
use stance_common::scenario::Dynamics;
use stance_common::{Scenario, discretize};
use stance_loop::core::Failure;
use stance_loop::core::sizes::{describe_inputs, describe_states, rows};

/// Prints the model of `scenario` (loaded with `stance run`'s overrides applied).
pub fn run(scenario: &Scenario, as_json: bool) -> Result<(), Failure> {
    let model = scenario.model();
    let (a, b) = model.continuous();
    let d = discretize(&a, &b, scenario.dt_s);
    let (c, e) = model.cop_linear();
    if as_json {
        let (sensory, motor) = scenario.delay_samples();
        let (n, act) = (&scenario.noise, &scenario.actuation);
        let out = json!({
            "scenario": scenario.name,
            "model": model.name(),
            "states": model.states(),
            "inputs": model.inputs(),
            "dt_s": scenario.dt_s,
            "duration_s": scenario.duration_s,
            "ticks": scenario.samples(),
            "seed": scenario.seed,
            "initial_state": scenario.initial_state(),
            "dynamics": if scenario.plant.dynamics == Dynamics::Linear { "linear" } else { "nonlinear" },
            "substeps": scenario.substeps(),
            "torque_limit_nm": scenario.torque_limits(),
            "delay": {
                "sensory_ms": scenario.delay.sensory_ms,
                "motor_ms": scenario.delay.motor_ms,
                "sensory_ticks": sensory,
                "motor_ticks": motor,
            },
            "noise": {
                "process_torque_std_nm": scenario.process_torque_std(),
                "measurement_std": scenario.measurement_std(),
                "external_torque_std_nm": scenario.external_torque_std(),
                "external_tau_ms": n.external_tau_ms,
                "sensory_drift_std_rad": scenario.sensory_drift_std(),
                "sensory_drift_tau_ms": n.sensory_drift_tau_ms,
                "motor_noise_std_nm": scenario.motor_noise_std(),
                "motor_noise_fraction": act.motor_noise_fraction,
                "activation_ms": act.activation_ms,
                "step": n.step,
            },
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
