//! The MuJoCo plant (examples/mujoco, PyPI `mujoco`, installed into the test venv when
//! missing): an independent check of stance's equations of motion, and the loop closed
//! through a simulated body whose foot rests on the ground.

use crate::support;

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;
use support::*;

fn mujoco_plant() -> PathBuf {
    repo_root().join("examples/mujoco/mujoco_plant.py")
}

/// `stance model SCENARIO --json`, written to `dir/model.json`.
fn model_json(scenario: &Path, dir: &Path) -> (PathBuf, Value) {
    let out = stance(&["model", scenario.to_str().unwrap(), "--json"]);
    ok(&out);
    let path = dir.join("model.json");
    std::fs::write(&path, &out.stdout).unwrap();
    (path, serde_json::from_slice(&out.stdout).unwrap())
}

fn matrix(v: &Value) -> Vec<Vec<f64>> {
    serde_json::from_value(v.clone()).unwrap()
}

#[test]
fn mujocos_linearisation_of_the_upright_body_equals_stances_discrete_a_and_b() {
    let py = python_with(&["mujoco"]);
    let dir = tmp("mj-lin");
    let (model, ours) = model_json(&scenario("ankle-hip-cop-transient.toml"), &dir);
    let out = Command::new(py)
        .arg(mujoco_plant())
        .args(["--model", model.to_str().unwrap(), "--linearize"])
        .output()
        .unwrap();
    ok(&out);
    let theirs: Value = serde_json::from_slice(&out.stdout).unwrap();
    // MuJoCo: mjd_transitionFD (centred differences) of its own MJCF of the body, the foot
    // fixed, composed over dt; stance: the hand-derived linearisation, Van Loan discretised.
    // 1 % per entry, as the independent check of the equations of motion.
    let mut checked = 0;
    for key in ["a", "b"] {
        let (s, m) = (matrix(&ours["discrete"][key]), matrix(&theirs[key]));
        assert_eq!(s.len(), m.len(), "{key} rows");
        for (i, (rs, rm)) in s.iter().zip(&m).enumerate() {
            assert_eq!(rs.len(), rm.len(), "{key} row {i}");
            for (j, (x, y)) in rs.iter().zip(rm).enumerate() {
                assert!(
                    (x - y).abs() <= 0.01 * x.abs(),
                    "{key}[{i}][{j}]: stance {x}, MuJoCo {y}"
                );
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 16 + 8);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_loop_balances_a_mujoco_body_on_its_foot_for_10_s() {
    let py = python_with(&["mujoco"]);
    let dir = tmp("mj-loop");
    let sc = scenario("ankle-hip-cop-transient.toml");
    let (model, _) = model_json(&sc, &dir);
    let inst = format!("mjloop{}", std::process::id());
    let run = external_run(&sc, "plant", &inst, &dir, &["--duration", "10"]);
    let plant = Command::new(py)
        .arg(mujoco_plant())
        .args(["--model", model.to_str().unwrap(), "--scenario"])
        .arg(&sc)
        .args(["--instance", &inst, "--duration", "10", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    ok(&plant);
    let run = run.wait_with_output().unwrap();
    ok(&run);
    let p = json(&dir.join("mujoco_plant.json"));
    let ticks = p["ticks"].as_u64().unwrap();
    assert_eq!(ticks, 100, "{p}");
    // ≥ 99 % of the ticks that can be answered (tick 0 answers nothing).
    assert!(
        p["answered"].as_f64().unwrap() >= 0.99 * (ticks - 1) as f64,
        "{p}"
    );
    // Up: no joint past 90° (stance's definition of a fall).
    assert!(
        p["max_abs_angle_rad"].as_f64().unwrap() < std::f64::consts::FRAC_PI_2,
        "{p}"
    );
    // Flat: the sole's four corners on the ground at every tick and its pitch under 0.01 rad
    // (a heel or toe lift tilts it by ~0.1 rad at once).
    assert_eq!(p["min_contacts"], 4, "{p}");
    assert!(p["max_abs_foot_pitch_rad"].as_f64().unwrap() < 0.01, "{p}");
    // The COP from MuJoCo's contact forces stays on the foot.
    let cop: Vec<f64> = serde_json::from_value(p["cop_range_m"].clone()).unwrap();
    let foot: Vec<f64> = serde_json::from_value(p["foot_m"].clone()).unwrap();
    assert!(
        cop[0] > foot[0] && cop[1] < foot[1],
        "COP {cop:?}, foot {foot:?}"
    );
    // The launcher counted the same misses as the plant, from the measurements.
    let s = json(&dir.join("summary.json"));
    assert_eq!(
        s["deadline_misses"].as_f64(),
        p["deadline_misses"].as_f64(),
        "{s}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
