//! The three-process loop, with the real `stance` processes over real iceoryx2 services.

use crate::support;

use support::*;

use serde_json::Value;
use std::path::Path;
use std::time::Duration;

struct Csv {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

fn csv(path: &Path) -> Csv {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    Csv {
        header,
        rows: lines
            .map(|l| l.split(',').map(String::from).collect())
            .collect(),
    }
}

impl Csv {
    fn col(&self, name: &str) -> usize {
        self.header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name}"))
    }
    fn f(&self, row: usize, name: &str) -> f64 {
        self.rows[row][self.col(name)].parse().unwrap()
    }
}

const TIMING: [&str; 3] = ["torque_latency_ns", "estimator_ns", "solve_ns"];

fn assert_same_trajectory(a: &Path, b: &Path) {
    let (ta, tb) = (
        csv(&a.join("trajectory.csv")),
        csv(&b.join("trajectory.csv")),
    );
    assert_eq!(ta.header, tb.header);
    assert_eq!(ta.rows.len(), tb.rows.len());
    let mut compared = 0;
    for (i, (ra, rb)) in ta.rows.iter().zip(&tb.rows).enumerate() {
        for (j, h) in ta.header.iter().enumerate() {
            if TIMING.contains(&h.as_str()) {
                continue;
            }
            // Same text: the CSV holds shortest round-trip floats, so this is bit equality.
            assert_eq!(ra[j], rb[j], "row {i} column {h}");
            compared += 1;
        }
    }
    assert!(compared > 1000);
}

#[test]
fn lockstep_run_equals_in_process_simulation_bit_for_bit() {
    for (name, duration) in [
        ("sip-2-2-transient.toml", "20"),
        ("ankle-hip-cop-transient.toml", "5"),
    ] {
        let dir = tmp(&format!("bitwise-{name}"));
        let (sim, ls) = (dir.join("sim"), dir.join("lockstep"));
        let s = scenario(name);
        ok(&stance(&[
            "simulate",
            s.to_str().unwrap(),
            "--duration",
            duration,
            "--out",
            sim.to_str().unwrap(),
        ]));
        let inst = format!("bitwise{}", std::process::id());
        ok(&lockstep(&s, duration, &inst, &ls));
        assert_same_trajectory(&sim, &ls);
        let sum: Value =
            serde_json::from_str(&std::fs::read_to_string(ls.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(sum["samples"], sum["expected_samples"]);
        assert_eq!(sum["deadline_misses"], 0.0);
        std::fs::remove_dir_all(&dir).ok();
    }
}

#[test]
fn a_realtime_run_at_200_hz_accounts_for_every_measurement() {
    let dir = tmp("rt200");
    let text = std::fs::read_to_string(scenario("sip-2-2-transient.toml"))
        .unwrap()
        .replace("dt_s = 0.02", "dt_s = 0.005");
    let sc = dir.join("sip-200hz.toml");
    std::fs::write(&sc, text).unwrap();
    let out_dir = dir.join("run");
    let inst = format!("rt{}", std::process::id());
    ok(&stance(&[
        "run",
        sc.to_str().unwrap(),
        "--duration",
        "2",
        "--instance",
        &inst,
        "--out",
        out_dir.to_str().unwrap(),
    ]));
    let plant = csv(&out_dir.join("plant.csv"));
    let ctl = csv(&out_dir.join("controller.csv"));
    let n = plant.rows.len();
    assert_eq!(n, 400, "2 s at 200 Hz");
    let answered: std::collections::HashMap<u64, f64> = (0..ctl.rows.len())
        .map(|i| (ctl.f(i, "k") as u64, ctl.f(i, "command_ankle_torque_nm")))
        .collect();
    let (mut hits, mut misses) = (0, 0);
    for k in 1..n {
        let miss = plant.f(k, "deadline_miss") > 0.5;
        if miss {
            misses += 1;
        } else {
            // Answered: the command for tick k-1 is what the plant applied at tick k.
            let u = answered.get(&((k - 1) as u64)).unwrap_or_else(|| {
                panic!("tick {}: applied a torque no controller row answers", k - 1)
            });
            assert_eq!(*u, plant.f(k, "applied_ankle_torque_nm"), "tick {k}");
            hits += 1;
        }
    }
    assert_eq!(
        hits + misses,
        n - 1,
        "every measurement but the last is answered or a miss"
    );
    let sum: Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(sum["deadline_misses"].as_f64().unwrap() as usize, misses);
    eprintln!("200 Hz realtime: {hits} answered, {misses} missed");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn every_shipped_scenario_runs_to_completion() {
    let mut paths: Vec<_> = std::fs::read_dir(scenario(""))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    paths.sort();
    assert!(paths.len() >= 3);
    for p in paths {
        let dir = tmp(&format!(
            "ship-{}",
            p.file_stem().unwrap().to_string_lossy()
        ));
        let inst = format!("ship{}", std::process::id());
        ok(&stance(&[
            "run",
            p.to_str().unwrap(),
            "--mode",
            "lockstep",
            "--instance",
            &inst,
            "--out",
            dir.to_str().unwrap(),
        ]));
        for f in [
            "scenario.toml",
            "trajectory.csv",
            "plant.json",
            "estimator.json",
            "controller.json",
            "summary.json",
        ] {
            assert!(dir.join(f).exists(), "{}: {f} missing", p.display());
        }
        let sum: Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(sum["samples"], sum["expected_samples"], "{}", p.display());
        std::fs::remove_dir_all(&dir).ok();
    }
}

#[test]
fn killing_one_child_is_reported_and_the_run_directory_is_still_written() {
    let dir = tmp("kill");
    let inst = format!("kill{}", std::process::id());
    let s = scenario("sip-2-2-transient.toml");
    let child = run_bg(&s, "30", &inst, &dir, &[]);
    // Wait until the loop is ticking (the plant has started), then SIGKILL the estimator.
    wait_for_plant(&inst);
    let pid = find_pid("estimator", &inst).expect("the estimator runs");
    std::thread::sleep(Duration::from_millis(1000));
    // SAFETY: kill(2) on a pid we just found.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGKILL) }, 0);
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "stderr: {err}");
    assert!(
        err.contains("estimator") && err.contains("SIGKILL"),
        "stderr: {err}"
    );
    let sum: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert!(
        sum["processes"]["failure"]
            .as_str()
            .unwrap()
            .contains("estimator")
    );
    assert_eq!(
        sum["processes"]["plant"]["success"], true,
        "the plant stops cleanly on SIGTERM"
    );
    let traj = csv(&dir.join("trajectory.csv"));
    assert!(
        traj.rows.len() > 20 && traj.rows.len() < 1500,
        "{} rows recorded before the stop",
        traj.rows.len()
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_report_renders_from_a_recorded_run_directory_and_rate_override_rediscretises() {
    let dir = tmp("report");
    let s = scenario("sip-2-2-transient.toml");
    // 200 Hz instead of 50 Hz: 2 s gives 400 samples, the resolved scenario says dt_s = 0.005.
    ok(&stance(&[
        "simulate",
        s.to_str().unwrap(),
        "--duration",
        "2",
        "--rate-hz",
        "200",
        "--out",
        dir.to_str().unwrap(),
    ]));
    let resolved = std::fs::read_to_string(dir.join("scenario.toml")).unwrap();
    assert!(resolved.contains("dt_s = 0.005"), "{resolved}");
    assert_eq!(csv(&dir.join("trajectory.csv")).rows.len(), 400);
    // Remove what the report makes, then regenerate it from the recorded tables alone.
    for f in [
        "report.md",
        "trajectory.csv",
        "summary.json",
        "states.svg",
        "torques.svg",
        "cop_com.svg",
        "slack.svg",
    ] {
        let _ = std::fs::remove_file(dir.join(f));
    }
    ok(&stance(&["report", dir.to_str().unwrap()]));
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    for svg in ["states.svg", "torques.svg", "cop_com.svg"] {
        assert!(md.contains(svg), "report.md does not link {svg}");
        let text = std::fs::read_to_string(dir.join(svg)).unwrap();
        assert!(
            text.starts_with("<svg") && text.contains("polyline"),
            "{svg} is not a drawn SVG"
        );
    }
    assert!(dir.join("trajectory.csv").exists() && dir.join("summary.json").exists());
    // A realtime run has histograms; its report draws their distribution.
    let rt = tmp("report-rt");
    let inst = format!("rep{}", std::process::id());
    ok(&stance(&[
        "run",
        s.to_str().unwrap(),
        "--duration",
        "1",
        "--instance",
        &inst,
        "--out",
        rt.to_str().unwrap(),
    ]));
    for h in [
        "plant.end_to_end",
        "plant.wake_lateness",
        "plant.deadline_slack",
        "estimator.compute",
        "controller.solve",
        "controller.iterations",
        "controller.estimate_hop",
        "estimator.measurement_hop",
        "plant.torque_hop",
        "plant.body_step",
    ] {
        assert!(
            rt.join(format!("{h}.hgrm")).exists() && rt.join(format!("{h}.hdr")).exists(),
            "{h} not saved"
        );
    }
    let sum: Value =
        serde_json::from_str(&std::fs::read_to_string(rt.join("summary.json")).unwrap()).unwrap();
    let e2e = &sum["latency_ns"]["plant.end_to_end"];
    let answered = 49 - sum["deadline_misses"].as_f64().unwrap() as u64;
    assert_eq!(
        e2e["count"].as_u64().unwrap(),
        answered,
        "one end-to-end sample per answered tick"
    );
    assert!(e2e["p50"].as_u64().unwrap() <= e2e["p99"].as_u64().unwrap());
    let md = std::fs::read_to_string(rt.join("report.md")).unwrap();
    assert!(md.contains("latency.svg") && rt.join("latency.svg").exists());
    std::fs::remove_dir_all(&dir).ok();
    std::fs::remove_dir_all(&rt).ok();
}

#[test]
fn real_time_settings_are_recorded_and_a_refused_one_is_a_warning_not_a_failure() {
    let dir = tmp("rtset");
    let text = std::fs::read_to_string(scenario("sip-2-2-transient.toml")).unwrap()
        + "\n[realtime]\nlock_memory = true\n[realtime.controller]\ncpus = [1000]\n[realtime.plant]\ncpus = [0]\n";
    let sc = dir.join("rt.toml");
    std::fs::write(&sc, text).unwrap();
    let out_dir = dir.join("run");
    let inst = format!("rts{}", std::process::id());
    let out = lockstep(&sc, "1", &inst, &out_dir);
    ok(&out);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("controller: warning: CPU affinity [1000] refused"),
        "{err}"
    );
    let ctl: Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("controller.json")).unwrap())
            .unwrap();
    assert_eq!(ctl["realtime"]["asked"]["cpus"], serde_json::json!([1000]));
    assert!(ctl["realtime"]["granted"].get("cpus").is_none());
    assert_eq!(ctl["realtime"]["warnings"].as_array().unwrap().len(), 1);
    let plant: Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("plant.json")).unwrap())
            .unwrap();
    assert_eq!(plant["realtime"]["granted"]["cpus"], serde_json::json!([0]));
    std::fs::remove_dir_all(&dir).ok();
}
