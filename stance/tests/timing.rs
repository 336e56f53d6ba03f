//! The per-hop time stamps of a real three-process loop (`<role>.timing.csv`), the miss causes
//! drawn from them, the sentinel and `stance timer`.
#![allow(missing_docs)]

mod support;

use std::collections::HashMap;
use std::path::Path;
use support::*;

/// `k → row` of a timing table.
fn rows(path: &Path) -> (Vec<String>, HashMap<u64, Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let map = lines
        .map(|l| {
            let r: Vec<f64> = l.split(',').map(|v| v.parse().unwrap()).collect();
            (r[0] as u64, r)
        })
        .collect();
    (header, map)
}

#[test]
fn every_chain_is_stamped_in_order_and_the_stamps_agree_across_processes() {
    let _one = serial();
    let dir = tmp("timing-order");
    ok(&stance(&[
        "run",
        scenario("sip-2-2-transient.toml").to_str().unwrap(),
        "--duration",
        "2",
        "--out",
        dir.to_str().unwrap(),
    ]));
    let (ph, plant) = rows(&dir.join("plant.timing.csv"));
    let (eh, est) = rows(&dir.join("estimator.timing.csv"));
    let (ch, ctl) = rows(&dir.join("controller.timing.csv"));
    assert_eq!(
        ph,
        [
            "k",
            "wake_ns",
            "measurement_publish_ns",
            "answer_arrival_ns",
            "deadline_miss"
        ]
    );
    assert_eq!(
        eh,
        [
            "k",
            "measurement_publish_ns",
            "measurement_receive_ns",
            "estimate_publish_ns"
        ]
    );
    assert_eq!(
        ch,
        [
            "k",
            "estimate_publish_ns",
            "estimate_receive_ns",
            "torque_publish_ns"
        ]
    );
    let n = json(&dir.join("summary.json"))["samples"].as_u64().unwrap();
    assert_eq!(plant.len() as u64, n);
    let mut complete = 0;
    for k in 0..n {
        let p = &plant[&k];
        // The plant stamps its measurement after its wake-up; the estimator reads the same
        // stamp off the message (equal to the ns).
        assert!(p[2] >= 0.0, "tick {k}: {p:?}");
        if k > 0 {
            assert!(p[1] >= 0.0 && p[1] <= p[2], "tick {k}: {p:?}");
        }
        let (Some(e), Some(c)) = (est.get(&k), ctl.get(&k)) else {
            continue;
        };
        assert_eq!(e[1], p[2], "tick {k}: measurement publish");
        assert!(e[2] >= e[1], "tick {k}: {e:?}");
        // A measurement (estimate) taken together with a newer one is not answered: NaN.
        if e[3].is_nan() || c[3].is_nan() {
            continue;
        }
        assert!(e[3] >= e[2], "tick {k}: {e:?}");
        assert_eq!(c[1], e[3], "tick {k}: estimate publish");
        assert!(c[2] >= c[1] && c[3] >= c[2], "tick {k}: {c:?}");
        // The answer reaches the plant after it was published (on time: taken at publish).
        if let Some(next) = plant.get(&(k + 1))
            && next[4] == 0.0
        {
            assert!(
                next[3] >= c[3],
                "tick {k}: arrival {} before publish {}",
                next[3],
                c[3]
            );
        }
        complete += 1;
    }
    assert!(complete as u64 > n - 5, "{complete} complete chains of {n}");
    // The plant records its schedule, the launcher its sentinel.
    let s = json(&dir.join("plant.json"));
    let dt_s = json(&dir.join("summary.json"))["dt_s"].as_f64().unwrap();
    assert_eq!(s["dt_ns"].as_f64().unwrap(), (dt_s * 1e9).round());
    assert!(s["t0_ns"].as_u64().unwrap() > 0);
    let sum = json(&dir.join("summary.json"));
    assert!(sum["processes"]["sentinel"]["wakes"].as_u64().unwrap() >= 15);
    assert!(dir.join("sentinel.lateness.hdr").exists());
    assert!(sum["misses"]["causes"].is_object(), "{}", sum["misses"]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_solve_longer_than_the_period_is_named_as_the_cause_of_its_misses() {
    let _one = serial();
    // 100 Hz with 6 ms of busy work per Newton iteration and no budget: a solve of two or more
    // iterations (the warm solves here take 2, a median of 8.06 ms at 4 ms per iteration)
    // outlasts the 10 ms period, so the solve's misses outnumber by far the few a loaded test
    // machine adds (at 4 ms only the 3-iteration solves missed, and 6 late plant ticks of 27
    // misses failed the share below in one run of four beside the other timing tests).
    let dir = tmp("timing-cause");
    let s = std::fs::read_to_string(scenario("ankle-hip-benchmark.toml"))
        .unwrap()
        .replace(
            "profile = \"two-core\"",
            "budget = false\nsynthetic_iteration_load_us = 6000.0",
        );
    let sc = dir.join("slow.toml");
    std::fs::write(&sc, s).unwrap();
    let out = stance(&[
        "run",
        sc.to_str().unwrap(),
        "--rate-hz",
        "100",
        "--duration",
        "3",
        "--out",
        dir.join("run").to_str().unwrap(),
    ]);
    // The body may fall under a controller this slow: exit code 3, the run directory written.
    assert!(
        matches!(out.status.code(), Some(0 | 3)),
        "{:?}: {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let m = &json(&dir.join("run/summary.json"))["misses"];
    let missed = m["missed_ticks"].as_u64().unwrap();
    let c = &m["causes"];
    let solve = c["solve"].as_u64().unwrap();
    let host = c["host_stall"].as_u64().unwrap();
    assert!(missed >= 5, "{m}");
    let total: u64 = c
        .as_object()
        .unwrap()
        .values()
        .map(|v| v.as_u64().unwrap())
        .sum();
    assert_eq!(total, missed, "every miss has one cause: {m}");
    // The misses the host did not cause are the solve's (a shared test machine may delay a
    // hop now and then: at most one in five is let go).
    assert!(solve > 0 && 5 * solve >= 4 * (missed - host), "{m}");
    assert!(String::from_utf8_lossy(&out.stdout).contains("miss causes"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_timer_alone_measures_its_wake_up_lateness() {
    let _one = serial();
    let dir = tmp("timer");
    let out = stance(&[
        "timer",
        scenario("sip-2-2-transient.toml").to_str().unwrap(),
        "--rate-hz",
        "1000",
        "--duration",
        "0.5",
        "--out",
        dir.to_str().unwrap(),
    ]);
    ok(&out);
    let t = json(&dir.join("timer.json"));
    let wakes = t["wakes"].as_u64().unwrap() + t["skipped_deadlines"].as_u64().unwrap();
    // 500 periods in 0.5 s, more when the command's sleep overshoots on a loaded machine.
    assert!((400..=800).contains(&wakes), "{t}");
    assert_eq!(
        t["lateness_ns"]["count"].as_u64().unwrap(),
        t["wakes"].as_u64().unwrap()
    );
    assert_eq!(t["settings"]["period_ns"], 1_000_000);
    assert!(dir.join("timer.lateness.hgrm").exists() && dir.join("timer.stalls.csv").exists());
    assert!(String::from_utf8_lossy(&out.stdout).contains("lateness p50"));
    std::fs::remove_dir_all(&dir).ok();
}

/// At 1 kHz on a host whose CPUs halt when idle (no cpuidle driver: this VM), the run says so
/// at its start and names `idle_poll`; the summary tells the host's misses from the loop's.
/// With `--idle-poll` the note is not printed (the CPU no longer halts).
#[test]
fn a_fast_run_on_a_halting_host_says_the_hosts_limit_and_splits_its_misses() {
    let _one = serial();
    let halts = std::fs::read_to_string("/sys/devices/system/cpu/cpuidle/current_driver")
        .is_ok_and(|d| d.trim() == "none");
    for idle_poll in [false, true] {
        let dir = tmp(&format!("host-note-{idle_poll}"));
        let sc = scenario("ankle-hip-benchmark.toml");
        let mut args = vec![
            "run",
            sc.to_str().unwrap(),
            "--rate-hz",
            "1000",
            "--duration",
            "2",
            "--out",
            dir.to_str().unwrap(),
        ];
        if idle_poll {
            args.push("--idle-poll");
        }
        let out = stance(&args);
        ok(&out);
        let err = String::from_utf8_lossy(&out.stderr);
        let noted = err.contains("this host's CPUs halt when idle") && err.contains("--idle-poll");
        assert_eq!(
            noted,
            halts && !idle_poll,
            "halts {halts}, --idle-poll {idle_poll}: {err}"
        );
        let s = json(&dir.join("summary.json"));
        let h = &s["processes"]["host"];
        assert_eq!(h["halts_when_idle"], halts, "{h}");
        assert_eq!(h["idle_poll"], idle_poll, "{h}");
        assert_eq!(h["noted"], noted, "{h}");
        // Every miss is the host's or the loop's, and the summary's line says both.
        let text = String::from_utf8_lossy(&out.stdout);
        let missed = s["misses"]["missed_ticks"].as_u64().unwrap_or(0);
        if missed > 0 {
            let host = s["misses"]["causes"]["host_stall"].as_u64().unwrap_or(0);
            let line = format!(
                "host / loop      {host} the host's (the sentinel timer stalled too), {} the loop's",
                missed - host
            );
            assert!(text.contains(&line), "{text}");
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}
