//! Watching, recording and replaying real running loops: `stance top` (its `--once --json`
//! and its live view driven under tmux), `stance record` and `stance run --record` (MCAP),
//! `stance replay` (bit for bit, and a changed scenario caught), and iceoryx2's own
//! `iox2 service list` naming the loop's services.

use crate::support;

use support::*;

use serde_json::Value;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn top_json(instance: &str) -> Value {
    let out = stance(&["top", "--once", "--json", "--instance", instance]);
    ok(&out);
    serde_json::from_slice(&out.stdout).unwrap()
}

fn process<'a>(view: &'a Value, role: &str) -> &'a Value {
    view["instances"][0]["processes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["role"] == role)
        .unwrap_or_else(|| panic!("no {role} in {view:#}"))
}

#[test]
fn top_once_json_shows_every_process_of_a_running_loop() {
    let _one = serial();
    let dir = tmp("top-json");
    let inst = format!("topjson{}", std::process::id());
    let mut run = run_bg(&scenario("sip-2-2-transient.toml"), "8", &inst, &dir, &[]);
    wait_for_plant(&inst);
    let v = top_json(&inst);
    let _ = run.wait();
    assert_eq!(v["instances"].as_array().unwrap().len(), 1, "{v:#}");
    assert_eq!(v["instances"][0]["instance"], inst.as_str());
    for (role, main_hop) in [
        ("plant", "end_to_end"),
        ("estimator", "compute"),
        ("controller", "solve"),
    ] {
        let p = process(&v, role);
        assert_eq!(p["source"], "stats", "{p:#}");
        assert_eq!(p["node"], format!("stance-{role}-{inst}"));
        let rate = p["rate_hz"].as_f64().unwrap();
        assert!((rate - 50.0).abs() < 5.0, "{role} rate {rate} Hz, not ~50");
        let h = &p["hops"][main_hop];
        assert!(h["count"].as_u64().unwrap() > 0, "{p:#}");
        assert!(h["p50_us"].as_f64().unwrap() <= h["p99_us"].as_f64().unwrap());
        assert!(h["p99_us"].as_f64().unwrap() <= h["max_us"].as_f64().unwrap());
        assert_eq!(p["restarts"], 0);
    }
    // The plant and the estimator see the misses; the controller does not.
    assert!(process(&v, "plant")["misses"].is_u64());
    assert!(process(&v, "estimator")["misses"].is_u64());
    assert!(process(&v, "controller")["misses"].is_null());
    let c = process(&v, "controller");
    assert!(c["statuses"]["converged"].as_u64().unwrap() > 0, "{c:#}");
    assert!(c["iterations"]["max"].as_u64().unwrap() >= 1);
}

#[test]
fn top_live_view_under_tmux_shows_the_loop_and_quits_on_q() {
    let _one = serial();
    assert!(
        Command::new("tmux").arg("-V").output().is_ok(),
        "tmux is needed (Debian package tmux; .ci/run installs it)"
    );
    let dir = tmp("top-tmux");
    let inst = format!("toptmux{}", std::process::id());
    let socket = format!("stance-test-{}", std::process::id());
    let tmux = |args: &[&str]| {
        Command::new("tmux")
            .args(["-L", &socket])
            .args(args)
            .output()
            .unwrap()
    };
    let mut run = run_bg(&scenario("sip-2-2-transient.toml"), "12", &inst, &dir, &[]);
    wait_for_plant(&inst);
    let cmd = format!("{} top --instance {inst}", env!("CARGO_BIN_EXE_stance"));
    let started = tmux(&[
        "new-session",
        "-d",
        "-s",
        "top",
        "-x",
        "200",
        "-y",
        "30",
        &cmd,
    ]);
    assert!(started.status.success(), "{started:?}");
    let t0 = Instant::now();
    let screen = loop {
        let s =
            String::from_utf8_lossy(&tmux(&["capture-pane", "-p", "-t", "top"]).stdout).to_string();
        if s.contains("converged") && s.contains("end_to_end") {
            break s;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(15),
            "stance top did not show the loop:\n{s}"
        );
        std::thread::sleep(Duration::from_millis(200));
    };
    assert!(screen.contains(&format!("instance {inst}")), "{screen}");
    for role in ["plant", "estimator", "controller"] {
        let line = screen
            .lines()
            .find(|l| l.contains(role) && !l.contains("instance"))
            .unwrap_or_else(|| panic!("no {role} row:\n{screen}"));
        // The rate column reads ~50 Hz.
        assert!(
            line.split_whitespace()
                .filter_map(|w| w.parse::<f64>().ok())
                .any(|x| (x - 50.0).abs() < 5.0),
            "{role} row without a ~50 Hz rate: {line}"
        );
    }
    assert!(
        screen.chars().any(|c| "▁▂▃▄▅▆▇█".contains(c)),
        "no sparkline:\n{screen}"
    );
    tmux(&["send-keys", "-t", "top", "q"]);
    let t1 = Instant::now();
    while tmux(&["has-session", "-t", "top"]).status.success() {
        assert!(
            t1.elapsed() < Duration::from_secs(5),
            "stance top did not quit on q"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let _ = tmux(&["kill-server"]);
    let _ = run.wait();
}

#[test]
fn top_shows_an_external_plant_as_its_neighbours_see_it() {
    let _one = serial();
    let dir = tmp("top-external");
    let inst = format!("topext{}", std::process::id());
    let mut run = external_run(
        &scenario("sip-2-2-transient.toml"),
        "plant",
        &inst,
        &dir,
        &[],
    );
    let mut plant = Command::new(python_with(&[]))
        .current_dir(repo_root().join("examples/python"))
        .args(["plant.py", "--instance", &inst, "--rate-hz", "50"])
        .args(["--duration", "6", "--out", dir.to_str().unwrap()])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Until the estimator's stats show a window that began after measurements were arriving
    // (its total at the window's start, `samples` less the window's measurement hops, is not
    // zero): the first window also holds the wait for the plant, so its rate is lower.
    let t0 = Instant::now();
    let v = loop {
        let v = top_json(&inst);
        let full_window = v["instances"][0]["processes"]
            .as_array()
            .and_then(|ps| ps.iter().find(|p| p["role"] == "estimator"))
            .and_then(|e| {
                let at_start =
                    e["samples"].as_u64()? - e["hops"]["measurement_hop"]["count"].as_u64()?;
                Some(at_start > 0)
            })
            .unwrap_or(false);
        if full_window && process(&v, "plant")["rate_hz"].is_f64() {
            break v;
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "{v:#}");
    };
    let p = process(&v, "plant");
    assert_eq!(p["source"], "neighbours", "{p:#}");
    assert_eq!(p["node"], format!("python-plant-{inst}"));
    assert_eq!(p["pid"], plant.id());
    let rate = p["rate_hz"].as_f64().unwrap();
    assert!(
        (rate - 50.0).abs() < 5.0,
        "external plant seen at {rate} Hz"
    );
    assert!(p["misses"].is_u64(), "the estimator's count: {p:#}");
    assert!(p["hops"].is_null(), "no stats of its own");
    assert_eq!(process(&v, "estimator")["source"], "stats");
    assert!(plant.wait().unwrap().success());
    let _ = run.wait();
}

fn recording_summary(dir: &Path) -> Value {
    json(&dir.join("summary.json"))["processes"]["recording"].clone()
}

#[test]
fn a_10_s_1_khz_recording_is_small_and_replays_bit_for_bit() {
    let _one = serial();
    let dir = tmp("record-1khz");
    let inst = format!("rec1k{}", std::process::id());
    let sc = scenario("ankle-hip-ankle-strategy.toml");
    ok(
        &run_bg(&sc, "10", &inst, &dir, &["--rate-hz", "1000", "--record"])
            .wait_with_output()
            .unwrap(),
    );
    let file = dir.join("recording.mcap");
    let r = recording_summary(&dir);
    let bytes = std::fs::metadata(&file).unwrap().len();
    assert_eq!(r["bytes"], bytes);
    assert!(bytes < 10_000_000, "{bytes} bytes: not < 10 MB");
    assert_eq!(r["measurement"], 10_000, "{r:#}");
    assert_eq!(r["measurement_gaps"], 0, "{r:#}");
    assert!(r["stats"].as_u64().unwrap() >= 3 * 18, "{r:#}");
    for role in ["estimator", "controller"] {
        let out = stance(&["replay", file.to_str().unwrap(), "--role", role, "--json"]);
        ok(&out);
        let v: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["identical"], true, "{v:#}");
        assert!(v["compared"].as_u64().unwrap() > 9_000, "{v:#}");
        assert_eq!(v["compared"], v["equal"]);
    }
    // The same recording against a changed controller: the first difference is named.
    let changed = dir.join("changed.toml");
    let text = std::fs::read_to_string(dir.join("scenario.toml")).unwrap();
    let mut s: toml::Value = toml::from_str(&text).unwrap();
    let w = &mut s["cost"][0]["weight"];
    *w = toml::Value::Float(w.as_float().unwrap() * 1.01);
    std::fs::write(&changed, toml::to_string(&s).unwrap()).unwrap();
    let out = stance(&[
        "replay",
        file.to_str().unwrap(),
        "--role",
        "controller",
        "--scenario",
        changed.to_str().unwrap(),
        "--out",
        dir.join("changed.replay").to_str().unwrap(),
    ]);
    assert!(
        !out.status.success(),
        "a changed cost weight replayed equal"
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("differ; first at seq"), "{err}");
    assert!(
        err.contains("torque_nm[") || err.contains("objective"),
        "{err}"
    );
    let v = json(&dir.join("changed.replay/replay.json"));
    assert_eq!(v["verdict"]["identical"], false);
}

#[test]
fn stance_record_follows_a_loop_started_elsewhere_and_stops_with_it() {
    let _one = serial();
    let dir = tmp("record-standalone");
    let inst = format!("recsa{}", std::process::id());
    let sc = scenario("sip-2-2-transient.toml");
    let file = dir.join("loop.mcap");
    // The recorder first, so it has tick 0; it does not make the instance look in use.
    let rec = stance_bg(&[
        "record",
        "--instance",
        &inst,
        "--out",
        file.to_str().unwrap(),
        "--scenario",
        sc.to_str().unwrap(),
    ]);
    std::thread::sleep(Duration::from_millis(500));
    let run = stance(&[
        "run",
        sc.to_str().unwrap(),
        "--duration",
        "4",
        "--instance",
        &inst,
        "--out",
        dir.join("run").to_str().unwrap(),
    ]);
    ok(&run);
    let rec = rec.wait_with_output().unwrap();
    ok(&rec);
    let err = String::from_utf8_lossy(&rec.stderr);
    assert!(
        err.contains("recorded 200 measurements"),
        "4 s at 50 Hz: {err}"
    );
    let out = stance(&["replay", file.to_str().unwrap(), "--role", "estimator"]);
    ok(&out);
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("equal bit for bit"),
        "{out:?}"
    );
    // The recording's channels are the loop's services, with their payload schemas.
    let bytes = std::fs::read(&file).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let mut topics: Vec<(String, String, String)> = summary
        .channels
        .values()
        .map(|c| {
            (
                c.topic.clone(),
                c.message_encoding.clone(),
                c.schema.as_ref().unwrap().name.clone(),
            )
        })
        .collect();
    topics.sort();
    let want: Vec<(String, String, String)> = [
        ("estimate", "Estimate"),
        ("measurement", "Measurement"),
        ("stats", "Stats"),
        ("torque", "Torque"),
    ]
    .iter()
    .map(|(c, t)| {
        (
            format!("stance/{inst}/{c}"),
            "json".to_string(),
            format!("stance.v3.{t}"),
        )
    })
    .collect();
    assert_eq!(topics, want);
}

#[test]
fn iox2_service_list_names_the_loop_services() {
    let _one = serial();
    let dir = tmp("iox2-list");
    let inst = format!("iox2list{}", std::process::id());
    let mut run = run_bg(&scenario("sip-2-2-transient.toml"), "6", &inst, &dir, &[]);
    wait_for_plant(&inst);
    let out = Command::new("iox2")
        .args(["service", "list"])
        .output()
        .unwrap_or_else(|e| {
            panic!(
                "iox2 not found ({e}): cargo install iceoryx2-cli --version 0.10.0 --locked (.ci/run does)"
            )
        });
    let _ = run.wait();
    assert!(out.status.success(), "{out:?}");
    let listed = String::from_utf8_lossy(&out.stdout);
    for ch in ["measurement", "estimate", "torque", "stats"] {
        let name = format!("stance/{inst}/{ch}");
        assert!(
            listed.lines().filter(|l| l.contains(&name)).count() >= 2,
            "{name} (publish-subscribe and event) not listed:\n{listed}"
        );
    }
}

/// `stance record` attached 3 s into a 10-s, 50 Hz run (the documented use: watch a loop that
/// already runs), then `stance replay` of both roles. The estimator replays bit for bit; the
/// controller's warm start from the solves before the recording is not in it, so the replay
/// says so and is bit for bit from some seq on, every answer before it within √tolerance
/// (1e-6) relative; exit 0.
#[test]
fn a_recording_begun_mid_run_replays_bit_for_bit_from_a_seq_and_says_why_not_before() {
    let _one = serial();
    let dir = tmp("record-mid-run");
    let inst = format!("recmid{}", std::process::id());
    let sc = scenario("sip-2-2-transient.toml");
    let run_dir = dir.join("run");
    let run = stance_bg(&[
        "run",
        sc.to_str().unwrap(),
        "--duration",
        "10",
        "--instance",
        &inst,
        "--out",
        run_dir.to_str().unwrap(),
    ]);
    wait_for_plant(&inst);
    std::thread::sleep(Duration::from_millis(2500));
    let file = dir.join("mid.mcap");
    let rec = stance(&[
        "record",
        "--instance",
        &inst,
        "--duration",
        "4",
        "--out",
        file.to_str().unwrap(),
    ]);
    ok(&rec);
    ok(&run.wait_with_output().unwrap());
    let scenario_toml = run_dir.join("scenario.toml");
    let replay = |role: &str| {
        stance(&[
            "replay",
            file.to_str().unwrap(),
            "--role",
            role,
            "--scenario",
            scenario_toml.to_str().unwrap(),
            "--json",
        ])
    };
    let e = replay("estimator");
    ok(&e);
    assert!(
        String::from_utf8_lossy(&e.stderr).contains("equal bit for bit"),
        "{e:?}"
    );
    let c = replay("controller");
    ok(&c);
    let v: Value = serde_json::from_slice(&c.stdout).unwrap();
    let m = &v["mid_run"];
    let first = m["first_seq"].as_u64().unwrap();
    assert!(first > 100, "attached 3 s in at 50 Hz: {v}");
    assert_eq!(m["resynchronised"], true, "{v}");
    assert_eq!(m["tolerance_relative"], 1e-6, "{v}");
    let from = m["bit_for_bit_from_seq"].as_u64().unwrap();
    assert!(
        from >= first && m["equal_after"].as_u64().unwrap() > 0,
        "{v}"
    );
    // Every answer from `from` on is equal, so the equal ones are at least those.
    let (compared, equal) = (
        v["compared"].as_u64().unwrap(),
        v["equal"].as_u64().unwrap(),
    );
    assert!(
        compared >= 190 && equal >= m["equal_after"].as_u64().unwrap(),
        "{v}"
    );
    if let Some(d) = v["largest_relative_difference"]["relative"].as_f64() {
        assert!(d <= 1e-6, "{v}");
    }
    let line = String::from_utf8_lossy(&c.stderr);
    // (A replay equal from its first answer, which a cold start can also give, says so.)
    assert!(
        (line.contains(&format!("bit for bit from seq {from}"))
            && line.contains("warm start")
            && line.contains("mid-run"))
            || (equal == compared && line.contains("equal bit for bit")),
        "{line}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
