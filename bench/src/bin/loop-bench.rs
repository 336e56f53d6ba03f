//! Loop benchmark: the three-process loop at several rates beside a bare three-process chain
//! (same channels and wake-ups, no work) measured in the same run, then the deadline budget
//! under synthetic per-iteration load.
//!
//! ```sh
//! cargo build --release -p stance && cargo run --release -p stance-bench --bin loop-bench -- \
//!     [--scenario scenarios/ankle-hip-benchmark.toml] [--rates 50,500,1000,2000] [--duration 10] \
//!     [--load-us 400] [--out runs/loop-bench]
//! ```
#![allow(missing_docs)]

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

struct Args {
    scenario: PathBuf,
    rates: Vec<f64>,
    duration: f64,
    load_us: f64,
    out: PathBuf,
    stance: PathBuf,
}

fn parse() -> Args {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf();
    let mut a = Args {
        scenario: root.join("scenarios/ankle-hip-benchmark.toml"),
        rates: vec![50.0, 500.0, 1000.0, 2000.0],
        duration: 10.0,
        load_us: 400.0,
        out: root.join("runs/loop-bench"),
        stance: root.join("target/release/stance"),
    };
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let mut v = || it.next().unwrap_or_else(|| panic!("{k} needs a value"));
        match k.as_str() {
            "--scenario" => a.scenario = PathBuf::from(v()),
            "--rates" => {
                a.rates = v()
                    .split(',')
                    .map(|s| s.parse().expect("rate in Hz"))
                    .collect()
            }
            "--duration" => a.duration = v().parse().expect("seconds"),
            "--load-us" => a.load_us = v().parse().expect("µs"),
            "--out" => a.out = PathBuf::from(v()),
            "--stance" => a.stance = PathBuf::from(v()),
            other => panic!("unknown argument {other}"),
        }
    }
    assert!(
        a.stance.exists(),
        "{} not found: build it first with `cargo build --release -p stance`",
        a.stance.display()
    );
    a
}

fn run(a: &Args, scenario: &Path, rate: f64, extra: &[&str], out: &Path) -> Value {
    let _ = std::fs::remove_dir_all(out);
    let status = Command::new(&a.stance)
        .arg("run")
        .arg(scenario)
        .args([
            "--rate-hz",
            &rate.to_string(),
            "--duration",
            &a.duration.to_string(),
            "--out",
        ])
        .arg(out)
        .args(extra)
        .output()
        .expect("run stance");
    assert!(
        status.status.success(),
        "stance run failed for {}: {}",
        out.display(),
        String::from_utf8_lossy(&status.stderr)
    );
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

fn us(v: &Value, hist: &str, q: &str) -> f64 {
    v["latency_ns"][hist][q].as_f64().unwrap_or(f64::NAN) / 1e3
}

fn main() {
    let a = parse();
    std::fs::create_dir_all(&a.out).unwrap();
    println!(
        "loop benchmark: {} for {} s per run, bare chain measured in the same run",
        a.scenario.display(),
        a.duration
    );
    println!(
        "{:>7} | {:>8} {:>8} {:>8} | {:>8} {:>8} {:>8} | {:>8} {:>8} {:>8} | {:>9} {:>9}",
        "rate",
        "miss %",
        "bare %",
        "Δ pp",
        "e2e p50",
        "p99",
        "p99.9",
        "bare p50",
        "p99",
        "p99.9",
        "p99 ratio",
        "solve p99"
    );
    for &rate in &a.rates {
        let bare = run(
            &a,
            &a.scenario,
            rate,
            &["--bare"],
            &a.out.join(format!("bare-{rate}")),
        );
        let lp = run(
            &a,
            &a.scenario,
            rate,
            &[],
            &a.out.join(format!("loop-{rate}")),
        );
        let (m, mb) = (
            lp["miss_rate"].as_f64().unwrap() * 100.0,
            bare["miss_rate"].as_f64().unwrap() * 100.0,
        );
        let e = |v: &Value, q| us(v, "plant.end_to_end", q);
        println!(
            "{:>5} Hz | {:>8.3} {:>8.3} {:>+8.3} | {:>8.1} {:>8.1} {:>8.1} | {:>8.1} {:>8.1} {:>8.1} | {:>8.2}x {:>9.1}",
            rate,
            m,
            mb,
            m - mb,
            e(&lp, "p50"),
            e(&lp, "p99"),
            e(&lp, "p99_9"),
            e(&bare, "p50"),
            e(&bare, "p99"),
            e(&bare, "p99_9"),
            e(&lp, "p99") / e(&bare, "p99"),
            us(&lp, "controller.solve", "p99"),
        );
    }
    println!("(end to end: t_sample of tick k to its torque's arrival at the plant, µs)");

    // The budget under load: extra busy work in every Newton iteration at 1 kHz.
    let text = std::fs::read_to_string(&a.scenario).unwrap();
    println!(
        "\nbudget under {} µs of synthetic work per Newton iteration, 1 kHz:",
        a.load_us
    );
    println!("{:>10} | {:>8} | statuses", "budget", "miss %");
    for budget in [false, true] {
        let t = if text.contains("[realtime]") {
            text.replace(
                "[realtime]",
                &format!(
                    "[realtime]\nbudget = {budget}\nsynthetic_iteration_load_us = {}",
                    a.load_us
                ),
            )
        } else {
            format!(
                "{text}\n[realtime]\nbudget = {budget}\nsynthetic_iteration_load_us = {}\n",
                a.load_us
            )
        };
        let p = a.out.join(format!("loaded-{budget}.toml"));
        std::fs::write(&p, t).unwrap();
        let s = run(&a, &p, 1000.0, &[], &a.out.join(format!("loaded-{budget}")));
        let st: Vec<String> = s["controller_statuses"]
            .as_object()
            .unwrap()
            .iter()
            .filter(|(_, v)| v.as_u64().unwrap_or(0) > 0)
            .map(|(k, v)| format!("{k} {v}"))
            .collect();
        println!(
            "{:>10} | {:>8.3} | {}",
            if budget { "on" } else { "off" },
            s["miss_rate"].as_f64().unwrap() * 100.0,
            st.join(", ")
        );
    }
}
