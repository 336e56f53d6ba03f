//! An external plant in C (examples/c/plant.c), built with only the C library of the
//! protocol (`libstance_peer.a`) and its header, against the real Rust processes; and a
//! second language through the same library (Python ctypes, examples/ctypes).

use crate::support;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};
use support::*;

/// The run directory's `scenario.toml`, once the launcher has written it.
fn resolved_scenario(dir: &Path) -> PathBuf {
    let p = dir.join("scenario.toml");
    let t = Instant::now();
    while !p.exists() {
        assert!(t.elapsed() < Duration::from_secs(30), "no {}", p.display());
        std::thread::sleep(Duration::from_millis(20));
    }
    // Written whole before any process starts; a moment for the rename to settle.
    std::thread::sleep(Duration::from_millis(50));
    p
}

/// Runs `stance run SCENARIO --external plant` with `extra`, and the C plant on the run
/// directory's scenario; returns (the launcher's output, the plant's).
fn run_with_c_plant(
    sc: &Path,
    label: &str,
    extra: &[&str],
    lockstep: bool,
) -> (Output, Output, PathBuf) {
    let dir = tmp(label);
    let inst = format!("c{label}{}", std::process::id());
    let run = external_run(sc, "plant", &inst, &dir, extra);
    let scenario = resolved_scenario(&dir);
    let mut plant = Command::new(c_plant());
    plant
        .arg(&scenario)
        .args(["--instance", &inst, "--out"])
        .arg(&dir);
    if lockstep {
        plant.arg("--lockstep");
    }
    let plant = plant.output().unwrap();
    (run.wait_with_output().unwrap(), plant, dir)
}

#[test]
fn a_c_plant_closes_the_loop_in_real_time_at_50_hz() {
    let _one_at_a_time = serial();
    let (run, plant, dir) = run_with_c_plant(
        &scenario("sip-2-2-transient.toml"),
        "rt",
        &["--duration", "5"],
        false,
    );
    ok(&plant);
    ok(&run);
    let p = json(&dir.join("external_plant.json"));
    assert_eq!(p["ticks"], 250, "{p}");
    let answered = p["answered"].as_u64().unwrap();
    let (host, stalls) = host_stall_ticks(&dir, 20_000_000);
    assert!(
        (answered + host) as f64 >= 0.99 * 249.0,
        "{answered} of 249 answerable ticks answered ({host} in host stalls: {stalls})"
    );
    // Upright: restored from the initial 3° lean (0.0524 rad), never beyond it by much.
    let lean = p["max_abs_theta_rad"].as_f64().unwrap();
    assert!(lean < 0.06, "max |θ| {lean} rad");
    let s = json(&dir.join("summary.json"));
    assert_eq!(s["samples"], 250);
    assert_eq!(s["misses_source"], "measurements (answered_seq)");
    std::fs::remove_dir_all(&dir).ok();
}

/// A noise-free copy of the transient scenario (the C plant draws its own numbers, so only
/// without noise can its body be compared with stance's).
fn noise_free(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(scenario("sip-2-2-transient.toml")).unwrap();
    let text = text.replace(
        "process_torque_std_nm = [1.130931467390278]",
        "process_torque_std_nm = [0.0]",
    );
    assert!(text.contains("process_torque_std_nm = [0.0]"));
    let p = dir.join("sip-noise-free.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn column(dir: &Path, file: &str, name: &str) -> Vec<f64> {
    let text = std::fs::read_to_string(dir.join(file)).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let c = header.iter().position(|h| *h == name).unwrap();
    lines
        .map(|l| l.split(',').nth(c).unwrap().parse().unwrap())
        .collect()
}

#[test]
fn a_lockstep_c_plant_moves_the_body_as_stances_own_plant_does() {
    let _one_at_a_time = serial();
    let scratch = tmp("c-lockstep-scenario");
    let sc = noise_free(&scratch);
    let extra = ["--duration", "5", "--mode", "lockstep"];
    let (run, plant, dir) = run_with_c_plant(&sc, "lockstep", &extra, true);
    ok(&plant);
    ok(&run);
    let p = json(&dir.join("external_plant.json"));
    assert_eq!(
        (p["ticks"].as_u64(), p["answered"].as_u64()),
        (Some(250), Some(249)),
        "{p}"
    );
    // The same scenario with stance's plant, lockstep: exact measurements and no delay, so
    // the filter's estimate is the measured state, tick by tick, in both runs.
    let own = tmp("c-lockstep-own");
    let inst = format!("cown{}", std::process::id());
    ok(&stance(&[
        "run",
        sc.to_str().unwrap(),
        "--instance",
        &inst,
        "--out",
        own.to_str().unwrap(),
        "--duration",
        "5",
        "--mode",
        "lockstep",
    ]));
    let (c, rust) = (
        column(&dir, "estimator.csv", "est_theta_rad"),
        column(&own, "estimator.csv", "est_theta_rad"),
    );
    assert_eq!((c.len(), rust.len()), (250, 250));
    let worst = c
        .iter()
        .zip(&rust)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f64, f64::max);
    // The same RK4 in C and in Rust, the same sub-steps and torques: equal to rounding.
    eprintln!("largest |θ_C − θ_stance| over 250 ticks: {worst:e} rad");
    assert!(worst <= 1e-9, "largest |θ_C − θ_stance| {worst:e} rad");
    for d in [&dir, &own, &scratch] {
        std::fs::remove_dir_all(d).ok();
    }
}

#[test]
fn a_python_ctypes_controller_through_the_same_library_keeps_the_pendulum_upright() {
    let _one_at_a_time = serial();
    let dir = tmp("ctypes");
    let inst = format!("ctypes{}", std::process::id());
    let mut ctl = Command::new(python_with(&[]))
        .arg(repo_root().join("examples/ctypes/pd_controller.py"))
        .args(["--instance", &inst, "--out"])
        .arg(&dir)
        .arg("--lib")
        .arg(library("so"))
        .spawn()
        .unwrap();
    let run = external_run(
        &scenario("sip-2-2-transient.toml"),
        "controller",
        &inst,
        &dir,
        &["--duration", "5"],
    )
    .wait_with_output()
    .unwrap();
    ok(&run);
    // It stops by itself when the estimator's publisher has gone.
    let t = Instant::now();
    while ctl.try_wait().unwrap().is_none() {
        if t.elapsed() > Duration::from_secs(10) {
            let _ = ctl.kill();
            panic!("pd_controller.py did not stop after the run");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(ctl.wait().unwrap().success());
    let theta = column(&dir, "trajectory.csv", "true_theta_rad");
    assert_eq!(theta.len(), 250);
    let max = theta.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(max < 0.1, "max |θ| {max} rad");
    let c = json(&dir.join("external_controller.json"));
    assert!(c["answered"].as_u64().unwrap() >= 240, "{c}");
    std::fs::remove_dir_all(&dir).ok();
}

/// An external program whose iceoryx2 node is not named for its role would have every sample
/// refused by the loop's processes: the launcher says so as soon as it appears and ends the
/// run (exit 1, the run directory written), naming the node and the name it must have.
#[test]
fn an_external_plant_not_named_for_its_role_is_told_at_once() {
    use stance_common::wire::messages::Measurement;
    use stance_common::wire::services::{self, Sender};
    let _one_at_a_time = serial();
    let dir = tmp("misnamed");
    let inst = format!("misnamed{}", std::process::id());
    let run = external_run(
        &scenario("sip-2-2-transient.toml"),
        "plant",
        &inst,
        &dir,
        &[],
    );
    std::thread::sleep(Duration::from_millis(1500));
    // A node called `stance-my-sim-<instance>`: no `-plant-<instance>` at its end.
    let node = services::node("my-sim", &inst).unwrap();
    let tx = Sender::<Measurement>::new(&node, &inst).unwrap();
    let out = run.wait_with_output().unwrap();
    drop(tx);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains(&format!("[\"stance-my-sim-{inst}\"]"))
            && err.contains(&format!("`<program>-plant-{inst}`")),
        "{err}"
    );
    assert!(dir.join("summary.json").exists());
    std::fs::remove_dir_all(&dir).ok();
}
