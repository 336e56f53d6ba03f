//! The plant keeps its clock whatever the others do: with the controller stopped (SIGSTOP)
//! for 2 s, the plant's wake-up lateness stays in its normal range (the same run without the
//! stop, interleaved with it in this test).
#![allow(missing_docs)]

mod support;

use std::time::Duration;
use support::*;

/// A 6 s, 100 Hz real-time run; with `stop`, the controller is stopped from 1.5 s to 3.5 s.
/// Returns the plant's wake lateness p99, µs, and the deadline misses.
fn run(label: &str, stop: bool) -> (f64, f64) {
    let dir = tmp(label);
    let inst = format!("{label}{}", std::process::id());
    let child = run_bg(
        &scenario("sip-2-2-transient.toml"),
        "6",
        &inst,
        &dir,
        &["--rate-hz", "100"],
    );
    wait_for_plant(&inst);
    if stop {
        std::thread::sleep(Duration::from_millis(1000));
        let pid = find_pid("controller", &inst).expect("the controller runs");
        // SAFETY: kill(2) on a process of this test's loop.
        unsafe { libc::kill(pid, libc::SIGSTOP) };
        std::thread::sleep(Duration::from_secs(2));
        // SAFETY: as above.
        unsafe { libc::kill(pid, libc::SIGCONT) };
    }
    let out = child.wait_with_output().unwrap();
    ok(&out);
    let s = json(&dir.join("summary.json"));
    let w = s["latency_ns"]["plant.wake_lateness"]["p99"]
        .as_f64()
        .unwrap()
        / 1e3;
    let m = s["deadline_misses"].as_f64().unwrap();
    std::fs::remove_dir_all(&dir).ok();
    (w, m)
}

#[test]
fn a_stopped_controller_does_not_cost_the_plant_its_clock() {
    // Two interleaved pairs (calm, stopped, calm, stopped): a shared machine's load comes and
    // goes, and one run of each arm is not a measure.
    let mut calm = Vec::new();
    let mut stopped = Vec::new();
    for i in 0..2 {
        let (c, calm_misses) = run(&format!("clockcalm{i}"), false);
        let (s, misses) = run(&format!("clockstop{i}"), true);
        // The stop is real: about 200 ticks (2 s at 100 Hz) went unanswered.
        assert!(
            misses >= 150.0 + calm_misses,
            "{misses} misses with the stop"
        );
        calm.push(c);
        stopped.push(s);
    }
    // Measured here: 0.16-0.21 ms p99 both ways on a quiet machine (1.5 ms calm under load);
    // a timed wait on the torque listener instead of ppoll(2) gave 7.2 ms with the controller
    // stopped. The better stopped run within 2 ms of the worse calm one.
    let best_stopped = stopped.iter().copied().fold(f64::INFINITY, f64::min);
    let worst_calm = calm.iter().copied().fold(0.0, f64::max);
    assert!(
        best_stopped <= worst_calm + 2000.0,
        "wake lateness p99 {stopped:?} µs with the controller stopped, {calm:?} µs without"
    );
}
