//! Bad input and faults: malformed scenarios, rogue samples, instance clashes, a loop killed
//! whole.

use crate::support;

use support::*;

use serde_json::Value;
use stance_common::clock::monotonic_ns;
use stance_common::wire::messages::{Estimate, MAX_INPUTS, MAX_STATES, Measurement};
use stance_common::wire::services::{self, Sender};
use std::path::Path;
use std::time::{Duration, Instant};

/// An edit of the SIP scenario text.
type Edit = Box<dyn Fn(&str) -> String>;

/// (label, edit of the SIP scenario text, substrings the error must contain).
fn malformed() -> Vec<(&'static str, Edit, Vec<&'static str>)> {
    fn rep(a: &'static str, b: &'static str) -> Edit {
        Box::new(move |s: &str| {
            assert!(s.contains(a), "fixture no longer contains {a:?}");
            s.replacen(a, b, 1)
        })
    }
    fn add(extra: &'static str) -> Edit {
        Box::new(move |s: &str| format!("{s}\n{extra}\n"))
    }
    vec![
        (
            "unknown key",
            rep("horizon = 20", "horizon = 20\nhorizn = 3"),
            vec!["horizn"],
        ),
        (
            "unknown body key",
            rep("mass_kg = 76.0", "mass_kg = 76.0\nmass_lb = 160.0"),
            vec!["mass_lb"],
        ),
        (
            "wrong type",
            rep("dt_s = 0.02", "dt_s = \"fast\""),
            vec!["dt_s", "fast", "expected"],
        ),
        (
            "missing field",
            rep("dt_s = 0.02 ", "# no interval "),
            vec!["dt_s", "missing"],
        ),
        (
            "negative mass",
            rep("mass_kg = 76.0", "mass_kg = -76.0"),
            vec!["body.mass_kg", "-76", "expected"],
        ),
        (
            "infinite mass",
            rep("mass_kg = 76.0", "mass_kg = inf"),
            vec!["body.mass_kg", "inf", "expected"],
        ),
        (
            "zero interval",
            rep("dt_s = 0.02", "dt_s = 0.0"),
            vec!["dt_s", "0.0", "expected"],
        ),
        (
            "negative interval",
            rep("dt_s = 0.02", "dt_s = -0.02"),
            vec!["dt_s", "-0.02", "expected"],
        ),
        (
            "negative duration",
            rep("duration_s = 20.0", "duration_s = -1.0"),
            vec!["duration_s", "-1", "expected"],
        ),
        (
            "odd power",
            rep("power = 4", "power = 3"),
            vec!["cost[0].power", "3", "expected an even power"],
        ),
        (
            "zero horizon",
            rep("horizon = 20 ", "horizon = 0 "),
            vec!["controller.horizon", "0", "expected"],
        ),
        (
            "horizon beyond the maximum",
            rep("horizon = 20 ", "horizon = 5000 "),
            vec!["controller.horizon", "5000", "1000"],
        ),
        (
            "zero iterations",
            rep("max_iterations = 20", "max_iterations = 0"),
            vec!["controller.max_iterations", "0", "expected"],
        ),
        (
            "tolerance out of range",
            rep(
                "max_iterations = 20",
                "max_iterations = 20\ntolerance = 2.0",
            ),
            vec!["controller.tolerance", "2.0", "expected"],
        ),
        (
            "unknown controller",
            rep("kind = \"mpc\"", "kind = \"fuzzy\""),
            vec!["fuzzy", "expected"],
        ),
        (
            "unknown model",
            rep("model = \"sip\"", "model = \"tripod\""),
            vec!["tripod", "expected"],
        ),
        (
            "state index out of range",
            rep("index = 1", "index = 7"),
            vec!["cost[1].index", "7", "expected a state index below 2"],
        ),
        (
            "negative weight",
            rep("weight = 0.1", "weight = -0.1"),
            vec!["cost[0].weight", "-0.1", "expected"],
        ),
        (
            "zero scale",
            rep(
                "scale = 0.017453292519943295   # 1 deg in rad",
                "scale = 0.0",
            ),
            vec!["cost[0].scale", "0.0", "expected"],
        ),
        (
            "no quadratic input term",
            rep(
                "power = 2\nscale = 11.30931467390278",
                "power = 4\nscale = 11.30931467390278",
            ),
            vec!["cost", "input 0", "expected"],
        ),
        (
            "initial state too short",
            rep("state_deg = [3.0, 0.1]", "state_deg = [3.0]"),
            vec!["initial.state_deg", "expected 2 numbers"],
        ),
        (
            "NaN in the initial state",
            rep("state_deg = [3.0, 0.1]", "state_deg = [nan, 0.1]"),
            vec!["initial.state_deg[0]", "NaN", "expected a finite number"],
        ),
        (
            "state and state_deg",
            rep(
                "state_deg = [3.0, 0.1]",
                "state_deg = [3.0, 0.1]\nstate = [0.05, 0.0]",
            ),
            vec!["initial", "expected one of"],
        ),
        (
            "noise of the wrong length",
            rep(
                "process_torque_std_nm = [1.130931467390278]",
                "process_torque_std_nm = [1.0, 2.0]",
            ),
            vec!["noise.process_torque_std_nm", "expected 1 numbers"],
        ),
        (
            "negative noise",
            rep(
                "measurement_std = [0.0, 0.0]",
                "measurement_std = [0.0, -1.0]",
            ),
            vec!["noise.measurement_std[1]", "-1", "expected"],
        ),
        (
            "delay beyond the buffer",
            add("[delay]\nsensory_ms = 100000.0"),
            vec!["delay.sensory_ms", "100000", "256 samples"],
        ),
        (
            "NaN in the terminal matrix",
            add("[terminal]\nkind = \"matrix\"\np = [[nan, 0.0], [0.0, 1.0]]"),
            vec!["terminal.p[0][0]", "NaN", "expected a finite number"],
        ),
        (
            "non-symmetric terminal matrix",
            add("[terminal]\nkind = \"matrix\"\np = [[1.0, 2.0], [0.0, 1.0]]"),
            vec!["terminal.p[0][1]", "expected a symmetric matrix"],
        ),
        (
            "terminal matrix of the wrong size",
            add("[terminal]\nkind = \"matrix\"\np = [[1.0]]"),
            vec!["terminal.p", "expected a 2x2 matrix"],
        ),
        (
            "FIFO priority out of range",
            add("[realtime.plant]\nfifo_priority = 150"),
            vec!["realtime.plant.fifo_priority", "150", "expected"],
        ),
        (
            "margin longer than the interval",
            add("[realtime]\nmargin_ms = 25.0"),
            vec!["realtime.margin_ms", "25", "expected a margin shorter"],
        ),
        (
            "lqr without weights",
            rep("kind = \"mpc\"", "kind = \"lqr\""),
            vec!["controller.lqr", "expected a [controller.lqr] table"],
        ),
        (
            "not TOML",
            Box::new(|_: &str| "this is ] not [ toml = = =".to_string()),
            vec!["line 1"],
        ),
        (
            "empty file",
            Box::new(|_: &str| String::new()),
            vec!["missing field"],
        ),
    ]
}

#[test]
fn malformed_scenarios_exit_2_naming_file_key_value_and_expectation_before_any_process_starts() {
    let dir = tmp("bad");
    let base = std::fs::read_to_string(scenario("sip-2-2-transient.toml")).unwrap();
    let cases = malformed();
    assert!(cases.len() >= 25, "{} cases", cases.len());
    for (i, (label, edit, must)) in cases.iter().enumerate() {
        let path = dir.join(format!("bad-{i:02}.toml"));
        std::fs::write(&path, edit(&base)).unwrap();
        let out_dir = dir.join(format!("out-{i:02}"));
        for cmd in ["run", "simulate", "solve"] {
            let mut args = vec![cmd, path.to_str().unwrap()];
            if cmd != "solve" {
                args.extend(["--out", out_dir.to_str().unwrap()]);
            }
            let out = stance(&args);
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(
                out.status.code(),
                Some(2),
                "{label} ({cmd}): exit {:?}, stderr {err}",
                out.status
            );
            assert!(
                err.contains(path.to_str().unwrap()),
                "{label} ({cmd}): the file is not named: {err}"
            );
            for m in must {
                assert!(
                    err.contains(m),
                    "{label} ({cmd}): {m:?} missing from: {err}"
                );
            }
            assert!(
                !out_dir.exists(),
                "{label} ({cmd}): a run directory was made before the scenario was checked"
            );
        }
    }
    // An unreadable path.
    let out = stance(&["run", "/nonexistent/dir/s.toml"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("/nonexistent/dir/s.toml") && err.contains("cannot read"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_instance_in_use_is_refused_and_a_loop_killed_whole_is_cleaned_up_by_the_next_run() {
    let dir = tmp("instance");
    let inst = format!("clash{}", std::process::id());
    let s = scenario("sip-2-2-transient.toml");
    let first = run_bg(&s, "30", &inst, &dir.join("a"), &[]);
    wait_for_plant(&inst);
    let out = stance(&[
        "run",
        s.to_str().unwrap(),
        "--duration",
        "1",
        "--instance",
        &inst,
        "--out",
        dir.join("b").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&format!("instance `{inst}` is in use by a live loop"))
            && err.contains("plant (pid"),
        "{err}"
    );
    assert!(!dir.join("b").exists());

    // SIGKILL the launcher and its three children at once.
    let launcher = first.id() as i32;
    let kids: Vec<i32> = ["plant", "estimator", "controller"]
        .iter()
        .filter_map(|r| find_pid(r, &inst))
        .collect();
    assert_eq!(kids.len(), 3);
    for p in kids.iter().chain([launcher].iter()) {
        // SAFETY: kill(2) on pids of this test's own loop.
        unsafe { libc::kill(*p, libc::SIGKILL) };
    }
    let mut first = first;
    let _ = first.wait();
    let t = Instant::now();
    while kids
        .iter()
        .any(|p| Path::new(&format!("/proc/{p}")).exists())
    {
        assert!(t.elapsed() < Duration::from_secs(5));
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = lockstep(&s, "1", &inst, &dir.join("c"));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("removed the stale iceoryx2 resources of"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn samples_of_a_second_publisher_are_dropped_as_foreign_and_the_loop_goes_on() {
    let dir = tmp("foreign");
    let inst = format!("foreign{}", std::process::id());
    let s = scenario("sip-2-2-transient.toml");
    let run = run_bg(&s, "3", &inst, &dir, &[]);
    wait_for_plant(&inst);
    let node = services::node("rogue", &inst).unwrap();
    let meas = Sender::<Measurement>::new(&node, &inst).unwrap();
    let est = Sender::<Estimate>::new(&node, &inst).unwrap();
    let good_m = || Measurement {
        seq: 0,
        t_sample_ns: 0,
        t_publish_ns: monotonic_ns(),
        n_states: 2,
        n_inputs: 1,
        y: [0.0; MAX_STATES],
        applied_torque_nm: [0.0; MAX_INPUTS],
        answered_seq: stance_common::wire::messages::NO_ANSWER,
    };
    let good_e = || Estimate {
        seq: 0,
        t_sample_ns: 0,
        t_publish_ns: monotonic_ns(),
        n_states: 2,
        updates: 1,
        x_control: [0.0; MAX_STATES],
        x_now: [0.0; MAX_STATES],
        compute_ns: 0,
        command_seq: stance_common::wire::messages::NO_COMMAND,
        update_mask: 1,
    };
    let far = u64::MAX / 2;
    // One at a time: the subscriber buffer is small (latest-value QoS drops the oldest), so a
    // burst would be partly overwritten before it is read.
    let pause = || std::thread::sleep(Duration::from_millis(15));
    for _ in 0..3 {
        let mut m = good_m();
        m.seq = far;
        m.y[0] = f64::NAN;
        meas.send(m).unwrap();
        pause();
        let mut m = good_m();
        m.seq = far;
        m.applied_torque_nm[0] = f64::INFINITY;
        meas.send(m).unwrap();
        pause();
        let mut m = good_m();
        m.seq = far;
        m.n_states = 99;
        meas.send(m).unwrap();
        pause();
        let mut m = good_m();
        m.seq = far;
        m.t_publish_ns = monotonic_ns() + 3_600_000_000_000;
        meas.send(m).unwrap();
        pause();
        meas.send(good_m()).unwrap(); // seq 0 again: a duplicate, long since seen
        pause();
        let mut e = good_e();
        e.seq = far;
        e.x_control[1] = f64::NEG_INFINITY;
        est.send(e).unwrap();
        pause();
        let mut e = good_e();
        e.seq = far;
        e.n_states = 9;
        est.send(e).unwrap();
        pause();
        est.send(good_e()).unwrap(); // out of order
        pause();
        std::thread::sleep(Duration::from_millis(100));
    }
    let out = run.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let ej: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("estimator.json")).unwrap())
            .unwrap();
    // The receivers are bound to the plant's and the estimator's publishers: every sample of
    // the second one is dropped as foreign before any check (the checks by kind are tested on
    // the messages themselves, and on the wire by the external-program tests).
    let r = &ej["rejected_measurements"];
    assert_eq!(r["foreign_publisher"], 15, "{r}");
    for k in [
        "non_finite",
        "bad_length",
        "future_timestamp",
        "out_of_order",
    ] {
        assert_eq!(r[k], 0, "{k}: {r}");
    }
    let cj: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("controller.json")).unwrap())
            .unwrap();
    let r = &cj["rejected"];
    assert_eq!(r["foreign_publisher"], 9, "{r}");
    assert_eq!(
        (
            r["non_finite"].as_u64(),
            r["bad_length"].as_u64(),
            r["out_of_order"].as_u64()
        ),
        (Some(0), Some(0), Some(0)),
        "{r}"
    );
    // Nothing bad reached the solver or the body; the loop kept its clock.
    let sum: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(sum["samples"], 150);
    let traj = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let header: Vec<&str> = traj.lines().next().unwrap().split(',').collect();
    // The controller's columns: NaN on a tick whose estimate it skipped for a newer one (a
    // loaded machine), which is not a bad value reaching anything; a few at most.
    let controller_cols = ["command_", "status", "iterations", "solve_ns", "objective"];
    let status = header.iter().position(|h| *h == "status").unwrap();
    let mut skipped = 0;
    for line in traj.lines().skip(1).take(148) {
        let vals: Vec<f64> = line.split(',').map(|v| v.parse().unwrap()).collect();
        let no_controller_row = vals[status].is_nan();
        skipped += usize::from(no_controller_row);
        for (h, v) in header.iter().zip(&vals) {
            let of_controller = controller_cols.iter().any(|c| h.starts_with(c));
            if *h != "torque_latency_ns" && !(no_controller_row && of_controller) {
                assert!(v.is_finite(), "{h} = {v}");
            }
        }
    }
    assert!(skipped <= 5, "{skipped} ticks without a controller row");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_killed_launcher_takes_its_processes_with_it_and_they_still_write_their_tables() {
    let dir = tmp("launcher");
    let inst = format!("orphan{}", std::process::id());
    let s = scenario("sip-2-2-transient.toml");
    let mut run = run_bg(&s, "30", &inst, &dir, &[]);
    wait_for_plant(&inst);
    let kids: Vec<i32> = ["plant", "estimator", "controller"]
        .iter()
        .filter_map(|r| find_pid(r, &inst))
        .collect();
    assert_eq!(kids.len(), 3);
    // SAFETY: kill(2) on this test's own child.
    unsafe { libc::kill(run.id() as i32, libc::SIGKILL) };
    let _ = run.wait();
    let t = Instant::now();
    while kids.iter().any(|p| {
        std::fs::read_to_string(format!("/proc/{p}/stat")).is_ok_and(|s| !s.contains(") Z "))
    }) {
        assert!(
            t.elapsed() < Duration::from_secs(10),
            "the loop's processes outlived their launcher"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    for f in ["plant.csv", "estimator.csv", "controller.csv", "plant.json"] {
        assert!(dir.join(f).exists(), "{f} was not written");
    }
    std::fs::remove_dir_all(&dir).ok();
}
