//! The test FMUs of examples/fmu, built from their C source by examples/fmu/build.sh, against
//! an independent importer: FMPy (PyPI `fmpy`, in the tests' venv) validates the FMU's
//! modelDescription.xml against the FMI 2.0 schema, loads its binary and steps it through the
//! torques a lockstep stance run applied; its states equal the run's body tick by tick.
#![allow(missing_docs)]

mod support;

use std::path::{Path, PathBuf};
use std::process::Command;
use support::*;

/// `examples/fmu/build.sh OUT`: the FMUs, once per test binary.
fn built_fmus() -> &'static Path {
    static DIR: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tmp("fmu-build");
        let out = Command::new("sh")
            .arg(repo_root().join("examples/fmu/build.sh"))
            .arg(&dir)
            .output()
            .unwrap();
        ok(&out);
        dir
    })
}

#[test]
fn fmpy_steps_the_sip_fmu_through_a_runs_torques_to_the_runs_states() {
    let _one = serial();
    let fmu = built_fmus().join("sip.fmu");
    let dir = tmp("fmu-fmpy");
    // The built-in plant, lockstep, with its joint disturbance (1.13 N·m, seed 1).
    ok(&stance(&[
        "run",
        scenario("sip-2-2-transient.toml").to_str().unwrap(),
        "--mode",
        "lockstep",
        "--duration",
        "5",
        "--out",
        dir.to_str().unwrap(),
    ]));
    let model = stance(&[
        "model",
        dir.join("scenario.toml").to_str().unwrap(),
        "--json",
    ]);
    ok(&model);
    std::fs::write(dir.join("model.json"), &model.stdout).unwrap();
    let out = Command::new(python_with(&["fmpy"]))
        .arg(repo_root().join("examples/fmu/fmpy_check.py"))
        .arg(&fmu)
        .arg(&dir)
        .output()
        .unwrap();
    ok(&out);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["steps"], 249, "{v}");
    // The same RK4, sub-steps and torques in C as in the plant: equal to 1e-12 (measured: 0).
    let d = v["max_abs_state_difference"].as_f64().unwrap();
    assert!(d <= 1e-12, "largest |x_FMU − x_stance| {d:e}");
    std::fs::remove_dir_all(&dir).ok();
}
