//! External programs in Python (examples/python, the `iceoryx2` package from PyPI, pinned to
//! the Rust crate's 0.10) against the real Rust processes.

use crate::support;

use support::*;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn example(script: &str, args: &[&str]) -> Command {
    let mut c = Command::new(python_with(&[]));
    c.current_dir(repo_root().join("examples/python"))
        .arg(script)
        .args(args);
    c
}

/// A 5-s run of sip-2-2-transient with `role` external, played by the Python example `script`
/// (started first, stopped with SIGTERM once the run ends); the run must succeed.
fn run_beside_python(dir: &Path, inst: &str, script: &str, role: &str) {
    let sc = scenario("sip-2-2-transient.toml");
    let mut peer = example(
        script,
        &["--instance", inst, "--out", dir.to_str().unwrap()],
    )
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    let run = external_run(&sc, role, inst, dir, &["--duration", "5"]);
    let run = run.wait_with_output().unwrap();
    // SAFETY: kill(2) on our own child.
    unsafe { libc::kill(peer.id() as i32, libc::SIGTERM) };
    let t = Instant::now();
    while peer.try_wait().unwrap().is_none() {
        assert!(
            t.elapsed() < Duration::from_secs(10),
            "{script} did not stop"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(
        run.status.success(),
        "stance run: {}",
        String::from_utf8_lossy(&run.stderr)
    );
}

#[test]
fn a_python_plant_closes_the_loop_in_real_time_at_50_hz() {
    let _one_at_a_time = serial();
    let dir = tmp("plant");
    let inst = format!("pyplant{}", std::process::id());
    let sc = scenario("sip-2-2-transient.toml");
    let run = external_run(&sc, "plant", &inst, &dir, &["--duration", "5"]);
    let out = example(
        "plant.py",
        &[
            "--instance",
            &inst,
            "--rate-hz",
            "50",
            "--duration",
            "5",
            "--ignore-every",
            "25",
            "--out",
            dir.to_str().unwrap(),
        ],
    )
    .output()
    .unwrap();
    assert!(
        out.status.success(),
        "plant.py: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let run = run.wait_with_output().unwrap();
    assert!(
        run.status.success(),
        "stance run: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let p = json(&dir.join("external_plant.json"));
    let (ticks, answered) = (
        p["ticks"].as_u64().unwrap(),
        p["answered"].as_u64().unwrap(),
    );
    assert_eq!(ticks, 250);
    // Ticks 25, 50, ..., 225: answers the plant was told to ignore.
    let ignored = 9;
    // Ticks lost to the host's stalls (50 Hz: 20 ms a tick).
    let (host, stalls) = host_stall_ticks(&dir, 20_000_000);
    assert!(
        (answered + ignored + host) as f64 >= 0.99 * (ticks - 1) as f64,
        "{answered} of {} ticks answered ({ignored} ignored on purpose, {host} in host stalls: {stalls})",
        ticks - 1
    );
    for f in [
        "scenario.toml",
        "estimator.csv",
        "controller.csv",
        "estimator.json",
        "controller.json",
        "trajectory.csv",
        "summary.json",
        "report.md",
        "controller.solve.hgrm",
        "estimator.measurement_hop.hdr",
    ] {
        assert!(dir.join(f).exists(), "{f} missing from the run directory");
    }
    let s = json(&dir.join("summary.json"));
    assert_eq!(s["processes"]["external"]["role"], "plant");
    assert_eq!(s["processes"]["external"]["connected"], true);
    // The misses the plant counted itself (at least the 9 it was told to make, every 25th
    // tick) are the summary's, read from the measurements (`answered_seq`, since protocol v2).
    let plant_misses = p["deadline_misses"].as_u64().unwrap();
    assert!(plant_misses >= 9, "{p}");
    assert_eq!(
        s["deadline_misses"].as_f64(),
        Some(plant_misses as f64),
        "{s}"
    );
    assert_eq!(s["misses_source"], "measurements (answered_seq)");
    assert_eq!(
        json(&dir.join("estimator.json"))["reported_misses"].as_u64(),
        Some(plant_misses)
    );
    // The pendulum was held: the Python plant's own record.
    assert!(p["max_abs_theta_rad"].as_f64().unwrap() < 0.1);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_python_pd_controller_keeps_the_pendulum_upright() {
    let _one_at_a_time = serial();
    let dir = tmp("ctl");
    let inst = format!("pyctl{}", std::process::id());
    run_beside_python(&dir, &inst, "pd_controller.py", "controller");
    let text = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let c = header.iter().position(|h| *h == "true_theta_rad").unwrap();
    let theta: Vec<f64> = lines
        .map(|l| l.split(',').nth(c).unwrap().parse().unwrap())
        .collect();
    assert_eq!(theta.len(), 250);
    let max = theta.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(max < 0.1, "max |θ| = {max} rad");
    assert!(
        theta.last().unwrap().abs() < 0.02,
        "final θ = {}",
        theta.last().unwrap()
    );
    let s = json(&dir.join("summary.json"));
    assert_eq!(s["controller"], "external");
    // Misses the loop caused, not the host: a stall of this shared VM (the sentinel's timer
    // stalled in the same window, `misses.causes.host_stall`) can take a few ticks at once.
    let host = s["misses"]["causes"]["host_stall"].as_f64().unwrap_or(0.0);
    assert!(
        s["deadline_misses"].as_f64().unwrap() - host <= 2.5,
        "{} misses, {host} of them host stalls: {}",
        s["deadline_misses"],
        s["misses"]
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_payload_of_another_layout_is_refused_with_what_differs_and_the_loop_goes_on() {
    let _one_at_a_time = serial();
    let dir = tmp("wrong");
    let inst = format!("pywrong{}", std::process::id());
    let sc = scenario("sip-2-2-transient.toml");
    let run = external_run(&sc, "plant", &inst, &dir, &["--duration", "2"]);
    // Give the estimator and controller time to create the services.
    std::thread::sleep(Duration::from_millis(1500));
    let bad = example(
        "plant.py",
        &["--instance", &inst, "--duration", "1", "--wrong-layout"],
    )
    .output()
    .unwrap();
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success());
    assert!(
        err.contains(&format!("stance/{inst}/measurement refused our payload"))
            && err.contains("ours is stance.v1.Measurement, size 128, alignment 8")
            && err.contains("the service has stance.v3.Measurement, size 136, alignment 8"),
        "{err}"
    );
    // The Rust side is untouched: a correct plant then runs the loop to the end.
    let good = example(
        "plant.py",
        &[
            "--instance",
            &inst,
            "--duration",
            "2",
            "--out",
            dir.to_str().unwrap(),
        ],
    )
    .output()
    .unwrap();
    assert!(
        good.status.success(),
        "{}",
        String::from_utf8_lossy(&good.stderr)
    );
    let run = run.wait_with_output().unwrap();
    assert!(
        run.status.success(),
        "stance run: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert_eq!(json(&dir.join("external_plant.json"))["ticks"], 100);
    std::fs::remove_dir_all(&dir).ok();
}

/// Starts `stance run SCENARIO --external ROLE` and the Python program `script`, kills the
/// program with SIGKILL after `kill_after`, and returns the run's output and how long the
/// launcher took to end after the kill.
fn killed_external(
    label: &str,
    role: &str,
    script: &str,
    script_args: &[&str],
    kill_after: Duration,
) -> (std::process::Output, Duration, PathBuf) {
    let dir = tmp(label);
    let inst = format!("{label}{}", std::process::id());
    let sc = scenario("sip-2-2-transient.toml");
    let run = external_run(&sc, role, &inst, &dir, &["--duration", "20"]);
    if role != "plant" {
        // The stance plant waits for the external program; give the services time to exist.
        std::thread::sleep(Duration::from_millis(500));
    }
    let mut args = vec!["--instance", inst.as_str()];
    args.extend_from_slice(script_args);
    let mut prog = example(script, &args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(kill_after);
    assert!(
        prog.try_wait().unwrap().is_none(),
        "{script} ended before it was killed"
    );
    prog.kill().unwrap(); // SIGKILL
    prog.wait().unwrap();
    let killed = Instant::now();
    let mut run = run;
    loop {
        if run.try_wait().unwrap().is_some() {
            break;
        }
        if killed.elapsed() > Duration::from_secs(15) {
            // SAFETY: kill(2) on our own child.
            unsafe { libc::kill(run.id() as i32, libc::SIGTERM) };
            panic!("stance run still running 15 s after the external {role} was killed");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let took = killed.elapsed();
    (run.wait_with_output().unwrap(), took, dir)
}

#[test]
fn a_killed_external_plant_ends_the_run_with_a_failure_and_a_run_directory() {
    let _one_at_a_time = serial();
    let (out, took, dir) = killed_external(
        "killplant",
        "plant",
        "plant.py",
        &["--rate-hz", "50", "--duration", "20"],
        Duration::from_secs(3),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        took < Duration::from_secs(2),
        "the launcher took {took:?}: {err}"
    );
    assert!(err.contains("the external plant died"), "{err}");
    let s = json(&dir.join("summary.json"));
    assert_eq!(s["processes"]["external"]["connected"], true);
    assert!(s["processes"]["external"]["died"]["pid"].is_u64(), "{s}");
    assert!(
        s["processes"]["failure"]
            .as_str()
            .is_some_and(|f| f.contains("external plant died")),
        "{s}"
    );
    // What the estimator and controller recorded before the death is there.
    assert!(s["samples"].as_u64().unwrap() > 100, "{}", s["samples"]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_killed_external_controller_ends_the_run_with_a_failure() {
    let _one_at_a_time = serial();
    let (out, took, dir) = killed_external(
        "killctl",
        "controller",
        "pd_controller.py",
        &[],
        Duration::from_secs(3),
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        took < Duration::from_secs(2),
        "the launcher took {took:?}: {err}"
    );
    assert!(err.contains("the external controller died"), "{err}");
    assert!(dir.join("plant.csv").exists() && dir.join("summary.json").exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_python_estimator_passes_measurements_on_and_the_loop_holds_the_pendulum() {
    let _one_at_a_time = serial();
    let dir = tmp("est");
    let inst = format!("pyest{}", std::process::id());
    run_beside_python(&dir, &inst, "estimator.py", "estimator");
    let s = json(&dir.join("summary.json"));
    assert_eq!(s["processes"]["external"]["role"], "estimator");
    assert_eq!(s["processes"]["external"]["connected"], true);
    assert_eq!(s["samples"], 250);
    let misses = s["deadline_misses"].as_f64().unwrap();
    assert!(misses <= 2.5, "{misses} misses");
    // Restoration from 3°: the pendulum comes back through the Python estimator.
    let theta = s["sway"]["true_theta_rad"]["max"].as_f64().unwrap();
    assert!(theta < 0.06, "max θ {theta} rad");
    let e = json(&dir.join("external_estimator.json"));
    assert!(e["answered"].as_u64().unwrap() >= 249, "{e}");
    assert_eq!(e["reported_misses"].as_f64(), Some(misses), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_plant_wired_backwards_falls_and_the_launcher_says_so() {
    let _one_at_a_time = serial();
    let dir = tmp("backwards");
    let inst = format!("pyback{}", std::process::id());
    let sc = scenario("sip-2-2-transient.toml");
    let run = external_run(&sc, "plant", &inst, &dir, &[]);
    let out = example(
        "plant.py",
        &[
            "--instance",
            &inst,
            "--duration",
            "2",
            "--torque-sign",
            "-1",
        ],
    )
    .output()
    .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let run = run.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("the body fell at tick"), "{err}");
    // An outcome, not a failure: exit code 3, the run directory written.
    assert_eq!(run.status.code(), Some(3), "{err}");
    assert!(
        err.contains("stance: the run ended after") && err.contains("of 1000 ticks: the body fell"),
        "{err}"
    );
    let s = json(&dir.join("summary.json"));
    let t = s["processes"]["fell_at_s"].as_f64().unwrap();
    assert!(t < 1.5, "fell at {t} s");
    std::fs::remove_dir_all(&dir).ok();
}

/// `stance check-peer --role plant` on a loop whose plant is `plant.py` with `plant_args`.
fn check_plant(label: &str, plant_args: &[&str]) -> std::process::Output {
    let dir = tmp(label);
    let inst = format!("{label}{}", std::process::id());
    let sc = scenario("sip-2-2-transient.toml");
    let run = external_run(&sc, "plant", &inst, &dir, &[]);
    std::thread::sleep(Duration::from_millis(500));
    // Listening before the plant starts: it sees the first ticks too.
    let check = stance_bg(&[
        "check-peer",
        sc.to_str().unwrap(),
        "--role",
        "plant",
        "--instance",
        &inst,
        "--seconds",
        "3",
    ]);
    std::thread::sleep(Duration::from_millis(300));
    let mut args = vec!["--instance", inst.as_str(), "--duration", "3"];
    args.extend_from_slice(plant_args);
    let plant = example("plant.py", &args).output().unwrap();
    assert!(
        plant.status.success(),
        "{}",
        String::from_utf8_lossy(&plant.stderr)
    );
    let out = check.wait_with_output().unwrap();
    let _ = run.wait_with_output();
    std::fs::remove_dir_all(&dir).ok();
    out
}

#[test]
fn check_peer_passes_a_correct_plant_and_names_a_backwards_one() {
    let _one_at_a_time = serial();
    let good = check_plant("chkgood", &[]);
    let text = String::from_utf8_lossy(&good.stdout);
    assert!(
        good.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&good.stderr)
    );
    assert!(text.contains("ok: rate, sequence"), "{text}");
    let bad = check_plant("chkbad", &["--torque-sign", "-1"]);
    let text = String::from_utf8_lossy(&bad.stdout);
    assert_eq!(bad.status.code(), Some(1), "{text}");
    assert!(text.contains("wired backwards"), "{text}");
    // A plant at the wrong rate is named too.
    let slow = check_plant("chkslow", &["--rate-hz", "40"]);
    let text = String::from_utf8_lossy(&slow.stdout);
    assert_eq!(slow.status.code(), Some(1), "{text}");
    assert!(
        text.contains("ticks every 25.000 ms") && text.contains("dt_s is 20.000 ms"),
        "{text}"
    );
}
