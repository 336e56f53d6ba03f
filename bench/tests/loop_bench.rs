//! `loop-bench` end to end on real loops: interleaved arms, paired intervals, a load arm, and
//! `stance report` drawing the result.
#![allow(missing_docs)]

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The `stance` binary of this build (`cargo test --workspace` builds it beside this test).
fn stance_bin() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let bin = exe.parent().unwrap().parent().unwrap().join("stance");
    assert!(
        bin.exists(),
        "{} not built: run the tests with `cargo test --workspace` (or `cargo build -p stance` first)",
        bin.display()
    );
    bin
}

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap()
}

#[test]
fn interleaved_arms_give_paired_intervals_and_a_drawn_report() {
    let out = std::env::temp_dir().join(format!("loop-bench-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let stance = stance_bin();
    let run = Command::new(env!("CARGO_BIN_EXE_loop-bench"))
        .arg("--stance")
        .arg(&stance)
        .arg("--scenario")
        .arg(root().join("scenarios/ankle-hip-benchmark.toml"))
        .args(["--rates", "200", "--segments", "2", "--segment-s", "1"])
        .args(["--arms", "loop,bare,timer", "--loads", "cpu", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(
        stdout.contains("loop − bare") && stdout.contains("targets:"),
        "{stdout}"
    );
    let b: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("bench.json")).unwrap()).unwrap();
    let r = &b["rates"][0];
    assert_eq!(r["rate_hz"], 200.0);
    for arm in ["loop", "bare", "timer", "loop+cpu", "bare+cpu"] {
        let a = &r["arms"][arm];
        assert_eq!(
            a["miss_pct"].as_array().map(Vec::len),
            Some(2),
            "{arm}: {a}"
        );
        let p50 = a["merged_us"]["p50"].as_f64().unwrap();
        assert!(p50 > 0.0 && p50 < 5000.0, "{arm}: p50 {p50} µs");
        assert!(out.join(a["histogram"].as_str().unwrap()).exists(), "{arm}");
    }
    // Every segment of every arm ran in its own directory, in rotated order.
    for s in 0..2 {
        assert!(out.join(format!("200/loop/s{s}/summary.json")).exists());
        assert!(out.join(format!("200/timer/s{s}/timer.json")).exists());
    }
    let pairs: Vec<(String, String)> = r["paired"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| {
            (
                p["a"].as_str().unwrap().into(),
                p["b"].as_str().unwrap().into(),
            )
        })
        .collect();
    for want in [
        ("loop", "bare"),
        ("bare", "timer"),
        ("loop+cpu", "bare+cpu"),
        ("loop+cpu", "loop"),
    ] {
        assert!(pairs.contains(&(want.0.into(), want.1.into())), "{pairs:?}");
    }
    let lb = &r["paired"][0];
    assert_eq!(lb["miss_pp"]["n"], 2);
    assert!(lb["p50_us"]["lo"].as_f64().unwrap() <= lb["p50_us"]["hi"].as_f64().unwrap());
    assert!(r["targets"]["p50"]["bound_us"].as_f64().unwrap() > 0.0);
    // The CPU hog really ran beside its arms (and is gone: no file left behind).
    assert!(!out.join("io-hog.bin").exists());

    let rep = Command::new(&stance)
        .arg("report")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        rep.status.success(),
        "{}",
        String::from_utf8_lossy(&rep.stderr)
    );
    let md = std::fs::read_to_string(out.join("bench.md")).unwrap();
    assert!(
        md.contains("## 200 Hz") && md.contains("| loop − bare |"),
        "{md}"
    );
    assert!(out.join("cdf-200.svg").exists());
    let svg = std::fs::read_to_string(out.join("cdf-200.svg")).unwrap();
    assert!(svg.contains("timer") && svg.contains("bare+cpu"));
    std::fs::remove_dir_all(&out).ok();
}
