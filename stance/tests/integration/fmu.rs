//! The test FMUs of examples/fmu, built from their C source by examples/fmu/build.sh, against
//! an independent importer: FMPy (PyPI `fmpy`, in the tests' venv) validates the FMU's
//! modelDescription.xml against the FMI 2.0 schema, loads its binary and steps it through the
//! torques a lockstep stance run applied; its states equal the run's body tick by tick.

use crate::support;

use std::path::{Path, PathBuf};
use std::process::Command;
use support::*;

/// `examples/fmu/build.sh OUT`: the FMUs, once per test binary.
fn built_fmus() -> &'static Path {
    static DIR: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tmp("fmu-build");
        build_example_fmus(&dir);
        dir
    })
}

/// `stance run sip-2-2-transient.toml --mode lockstep --duration 5 [--fmu FMU] --out DIR`.
fn lockstep_run(label: &str, fmu: Option<&Path>) -> PathBuf {
    lockstep_of(label, &scenario("sip-2-2-transient.toml"), fmu)
}

/// `stance run SCENARIO --mode lockstep --duration 5 [--fmu FMU] --out DIR`.
fn lockstep_of(label: &str, sc: &Path, fmu: Option<&Path>) -> PathBuf {
    let dir = tmp(label);
    let mut args = vec![
        "run",
        sc.to_str().unwrap(),
        "--mode",
        "lockstep",
        "--duration",
        "5",
        "--out",
        dir.to_str().unwrap(),
    ];
    if let Some(f) = fmu {
        args.extend(["--fmu", f.to_str().unwrap()]);
    }
    ok(&stance(&args));
    dir
}

/// The largest |a_i − b_i|.
fn largest_difference(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

fn column(dir: &Path, name: &str) -> Vec<f64> {
    let text = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let c = header.iter().position(|h| *h == name).unwrap();
    lines
        .map(|l| l.split(',').nth(c).unwrap().parse().unwrap())
        .collect()
}

#[test]
fn fmpy_steps_the_sip_fmu_through_a_runs_torques_to_the_runs_states() {
    let _one = serial();
    let fmu = built_fmus().join("sip.fmu");
    // The FMU as the plant's body, lockstep, with the joint disturbance (1.13 N·m, seed 1).
    let dir = lockstep_run("fmu-fmpy", Some(&fmu));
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

/// The FMU plant against stance's own plant on the same scenario and seed, lockstep: the
/// integrators are the same RK4 with the same 20 sub-steps in C and in Rust, so every state of
/// every tick is equal (tolerance 1e-12; measured: 0).
#[test]
fn the_fmu_plant_moves_the_body_as_the_built_in_plant_does() {
    let _one = serial();
    let fmu = built_fmus().join("sip.fmu");
    let (with, own) = (
        lockstep_run("fmu-plant", Some(&fmu)),
        lockstep_run("fmu-own", None),
    );
    for col in [
        "true_theta_rad",
        "true_theta_rate_rad_s",
        "applied_ankle_torque_nm",
        // The FMU's own COP output (`[plant.fmu] cop`) against the plant's from the state.
        "cop_m",
    ] {
        let (a, b) = (column(&with, col), column(&own, col));
        assert_eq!((a.len(), b.len()), (250, 250), "{col}");
        let worst = largest_difference(&a, &b);
        assert!(worst <= 1e-12, "{col}: largest difference {worst:e}");
    }
    for d in [&with, &own] {
        std::fs::remove_dir_all(d).ok();
    }
}

/// The ankle-hip FMU (its mass matrix solved by the same Cholesky steps in C) against the
/// built-in ankle-hip body, lockstep, 50 ticks of 0.1 s with 100 sub-steps each: equal to
/// 1e-12 (measured: 0). With a 10 % heavier trunk set in `[plant.fmu]` (a body the controller
/// does not plan on) the run stays up and its sway differs.
#[test]
fn the_ankle_hip_fmu_moves_as_the_built_in_body_and_a_heavier_trunk_does_not() {
    let _one = serial();
    let fmu = built_fmus().join("ankle_hip.fmu");
    let sc = scenario("ankle-hip-ankle-strategy.toml");
    let (with, own) = (
        lockstep_of("fmu-ah", &sc, Some(&fmu)),
        lockstep_of("fmu-ah-own", &sc, None),
    );
    let cols = [
        "true_ankle_rad",
        "true_hip_rad",
        "true_ankle_rate_rad_s",
        "true_hip_rate_rad_s",
    ];
    for col in cols {
        let (a, b) = (column(&with, col), column(&own, col));
        assert_eq!((a.len(), b.len()), (50, 50), "{col}");
        let worst = largest_difference(&a, &b);
        assert!(worst <= 1e-12, "{col}: largest difference {worst:e}");
    }
    let text = std::fs::read_to_string(&sc).unwrap();
    let heavy = text.replace(
        "trunk_mass_kg = 50.666666666666664",
        "trunk_mass_kg = 55.733333333333334",
    );
    assert_ne!(heavy, text);
    let dir = tmp("fmu-ah-heavy-scenario");
    let heavy_sc = dir.join("heavy-trunk.toml");
    std::fs::write(&heavy_sc, heavy).unwrap();
    let mismatch = lockstep_of("fmu-ah-heavy", &heavy_sc, Some(&fmu));
    let (a, b) = (
        column(&mismatch, "true_hip_rad"),
        column(&own, "true_hip_rad"),
    );
    assert_eq!(a.len(), 50, "the heavier body stayed up for the whole run");
    let worst = largest_difference(&a, &b);
    assert!(worst > 1e-6, "a heavier trunk moves otherwise: {worst:e}");
    eprintln!("heavier trunk: largest hip difference {worst:e} rad");
    for d in [&with, &own, &mismatch, &dir] {
        std::fs::remove_dir_all(d).ok();
    }
}

/// The FMU, in real time at the scenario's 50 Hz: every tick, the run directory as for the
/// built-in plant.
#[test]
fn the_fmu_plant_runs_in_real_time() {
    let _one = serial();
    let fmu = built_fmus().join("sip.fmu");
    let dir = tmp("fmu-rt");
    let out = stance(&[
        "run",
        scenario("sip-2-2-transient.toml").to_str().unwrap(),
        "--fmu",
        fmu.to_str().unwrap(),
        "--duration",
        "4",
        "--out",
        dir.to_str().unwrap(),
    ]);
    ok(&out);
    let s = json(&dir.join("summary.json"));
    assert_eq!(s["samples"], 200, "{s}");
    assert!(dir.join("report.md").exists() && dir.join("plant.csv").exists());
    let max = column(&dir, "true_theta_rad")
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(max < 0.06, "upright: max |θ| {max} rad");
    std::fs::remove_dir_all(&dir).ok();
}

/// A copy of the built SIP FMU with its modelDescription.xml changed by `edit`, or with its
/// binary moved to another platform's folder.
fn altered(label: &str, edit: impl Fn(&str) -> String, platform: &str) -> PathBuf {
    let dir = tmp(&format!("fmu-alt-{label}"));
    let unpacked = dir.join("unpacked");
    let py = |args: &[&std::ffi::OsStr]| {
        let out = Command::new("python3").args(args).output().unwrap();
        ok(&out);
    };
    py(&[
        "-m".as_ref(),
        "zipfile".as_ref(),
        "-e".as_ref(),
        built_fmus().join("sip.fmu").as_os_str(),
        unpacked.as_os_str(),
    ]);
    let md = unpacked.join("modelDescription.xml");
    let text = std::fs::read_to_string(&md).unwrap();
    std::fs::write(&md, edit(&text)).unwrap();
    if platform != "linux64" {
        std::fs::rename(
            unpacked.join("binaries/linux64"),
            unpacked.join(format!("binaries/{platform}")),
        )
        .unwrap();
    }
    let fmu = dir.join(format!("{label}.fmu"));
    let out = Command::new("python3")
        .current_dir(&unpacked)
        .args(["-m", "zipfile", "-c"])
        .arg(&fmu)
        .args(["modelDescription.xml", "binaries"])
        .output()
        .unwrap();
    ok(&out);
    fmu
}

#[test]
fn an_fmu_that_does_not_fit_the_table_is_refused_before_the_loop_starts_naming_what() {
    let _one = serial();
    let cases: [(&str, PathBuf, &[&str]); 5] = [
        (
            "missing",
            altered(
                "missing",
                |t| t.replace("name=\"u_ankle\"", "name=\"tau\""),
                "linux64",
            ),
            &[
                "[plant.fmu] inputs: `u_ankle`: no such variable",
                "its inputs: [\"tau\"]",
            ],
        ),
        (
            "causality",
            altered(
                "causality",
                |t| {
                    t.replace(
                        "name=\"theta\" valueReference=\"1\" causality=\"output\"",
                        "name=\"theta\" valueReference=\"1\" causality=\"local\"",
                    )
                },
                "linux64",
            ),
            &["[plant.fmu] outputs: `theta` has causality local: expected output"],
        ),
        (
            "model-exchange",
            altered(
                "model-exchange",
                |t| {
                    // The <CoSimulation .../> element replaced by a model-exchange one.
                    let a = t.find("<CoSimulation").unwrap();
                    let b = a + t[a..].find("/>").unwrap() + 2;
                    format!(
                        "{}<ModelExchange modelIdentifier=\"sip\"/>{}",
                        &t[..a],
                        &t[b..]
                    )
                },
                "linux64",
            ),
            &["a model-exchange FMU without <CoSimulation>"],
        ),
        (
            "unit",
            altered(
                "unit",
                |t| {
                    // θ in degrees: a unit of the right dimension, another scale.
                    t.replace(
                        "<Unit name=\"rad\"/>",
                        "<Unit name=\"rad\"/><Unit name=\"deg\"><BaseUnit rad=\"1\" factor=\"0.017453292519943295\"/></Unit>",
                    )
                    .replacen("<Real unit=\"rad\" start=\"0.0\"/>", "<Real unit=\"deg\" start=\"0.0\"/>", 1)
                },
                "linux64",
            ),
            &["[plant.fmu] outputs: `theta`: unit `deg` is 0.017453292519943295 rad"],
        ),
        (
            "platform",
            altered("platform", |t| t.to_string(), "win64"),
            &["cannot instantiate its co-simulation binary for this platform"],
        ),
    ];
    for (label, fmu, says) in cases {
        let dir = tmp(&format!("fmu-refused-{label}"));
        let out = stance(&[
            "run",
            scenario("sip-2-2-transient.toml").to_str().unwrap(),
            "--fmu",
            fmu.to_str().unwrap(),
            "--duration",
            "1",
            "--out",
            dir.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{label}: {err}");
        assert!(
            err.contains(fmu.to_str().unwrap()),
            "{label}: names the file: {err}"
        );
        for s in says {
            assert!(err.contains(s), "{label}: {err}");
        }
        // Refused before anything was written or started.
        assert!(!dir.join("summary.json").exists(), "{label}");
    }
}

/// stance/tests/foreign_fmu: a pendulum FMU written as an outside user would, against the
/// FMI 2.0 headers alone (its own names, value references, units through TypeDefinitions,
/// semi-implicit Euler at 0.5 ms), compiled and zipped here as build.sh does.
fn foreign_fmu() -> &'static Path {
    static FMU: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    FMU.get_or_init(|| {
        let src = repo_root().join("stance/tests/foreign_fmu");
        let stage = tmp("fmu-foreign-stage");
        std::fs::create_dir_all(stage.join("binaries/linux64")).unwrap();
        let cc = Command::new("cc")
            .args([
                "-O2", "-std=c11", "-Wall", "-Wextra", "-Werror", "-fPIC", "-shared",
            ])
            .arg("-I")
            .arg(repo_root().join("examples/fmu/include"))
            .arg("-o")
            .arg(stage.join("binaries/linux64/InvPend.so"))
            .arg(src.join("pendulum.c"))
            .arg("-lm")
            .output()
            .unwrap();
        ok(&cc);
        std::fs::copy(
            src.join("modelDescription.xml"),
            stage.join("modelDescription.xml"),
        )
        .unwrap();
        let fmu = stage.with_extension("fmu");
        let zip = Command::new("python3")
            .current_dir(&stage)
            .args(["-m", "zipfile", "-c"])
            .arg(&fmu)
            .args(["modelDescription.xml", "binaries"])
            .output()
            .unwrap();
        ok(&zip);
        fmu
    })
}

/// sip-2-2-transient.toml with the `[plant.fmu]` table written for the foreign FMU, once per
/// test binary (two tests read it).
fn foreign_scenario() -> &'static Path {
    static SCENARIO: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    SCENARIO.get_or_init(write_foreign_scenario)
}

fn write_foreign_scenario() -> PathBuf {
    let text = std::fs::read_to_string(scenario("sip-2-2-transient.toml")).unwrap();
    let cut = text.find("[plant.fmu]").unwrap();
    let table = r#"[plant.fmu]
inputs = ["ankle.tau"]
outputs = ["body.phi", "body.w"]
initial = ["body.phi_start", "body.w_start"]
parameters = { "body.m" = 76.0, "body.J" = 66.0, "body.h" = 0.87, g = 9.8 }
"#;
    let dir = tmp("fmu-foreign-scenario");
    let sc = dir.join("sip-foreign-fmu.toml");
    std::fs::write(&sc, format!("{}{table}", &text[..cut])).unwrap();
    sc
}

/// The foreign FMU as the plant, lockstep, against the built-in body on the same scenario and
/// seed: the difference is the integrators' (its semi-implicit Euler at 0.5 ms against RK4
/// with 20 sub-steps per 20 ms), below 1e-4 rad and not zero (measured: 5.8e-6 rad).
#[test]
fn an_fmu_written_outside_the_project_runs_as_the_plant_with_its_own_table() {
    let _one = serial();
    let sc = foreign_scenario();
    let (with, own) = (
        lockstep_of("fmu-foreign", sc, Some(foreign_fmu())),
        lockstep_of("fmu-foreign-own", sc, None),
    );
    let (a, b) = (
        column(&with, "true_theta_rad"),
        column(&own, "true_theta_rad"),
    );
    assert_eq!((a.len(), b.len()), (250, 250));
    let worst = largest_difference(&a, &b);
    eprintln!("foreign FMU against the built-in body: largest θ difference {worst:e} rad");
    assert!(
        worst > 0.0 && worst < 1e-4,
        "largest θ difference {worst:e} rad"
    );
    for d in [&with, &own] {
        std::fs::remove_dir_all(d).ok();
    }
}

/// `stance fmu-plant` by hand beside `stance run --external plant`, in real time at 50 Hz:
/// the FMU plant's own run directory, every tick, upright; the loop's exits 0.
#[test]
fn stance_fmu_plant_is_the_plant_of_a_run_with_an_external_plant() {
    let _one = serial();
    let sc = foreign_scenario();
    let dir = tmp("fmu-plant-cmd");
    let plant_dir = tmp("fmu-plant-cmd-plant");
    let inst = format!("fmuplant{}", std::process::id());
    let run = external_run(sc, "plant", &inst, &dir, &["--duration", "4"]);
    std::thread::sleep(std::time::Duration::from_millis(300));
    let plant = stance(&[
        "fmu-plant",
        dir.join("scenario.toml").to_str().unwrap(),
        foreign_fmu().to_str().unwrap(),
        "--instance",
        &inst,
        "--out",
        plant_dir.to_str().unwrap(),
    ]);
    ok(&plant);
    ok(&run.wait_with_output().unwrap());
    let p = json(&plant_dir.join("plant.json"));
    assert_eq!(p["ticks"], 200, "{p}");
    assert!(plant_dir.join("plant.body_step.hdr").exists());
    let text = std::fs::read_to_string(plant_dir.join("plant.csv")).unwrap();
    let max = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(2).unwrap().parse::<f64>().unwrap().abs())
        .fold(0.0, f64::max);
    assert!(max < 0.06, "upright: max |θ| {max} rad");
    for d in [&dir, &plant_dir] {
        std::fs::remove_dir_all(d).ok();
    }
}
