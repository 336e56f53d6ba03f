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
use std::process::{Command, ExitCode};

/// The three-process loop at several rates beside the bare chain, then the budget under load.
#[derive(clap::Parser)]
#[command(name = "loop-bench")]
struct Args {
    /// The scenario (TOML).
    #[arg(long, default_value_os_t = root().join("scenarios/ankle-hip-benchmark.toml"))]
    scenario: PathBuf,
    /// Sampling rates, Hz, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "50,500,1000,2000")]
    rates: Vec<f64>,
    /// Seconds per run.
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
    /// Synthetic busy work per Newton iteration in the budget runs, µs.
    #[arg(long, default_value_t = 400.0)]
    load_us: f64,
    /// Where the run directories go.
    #[arg(long, default_value_os_t = root().join("runs/loop-bench"))]
    out: PathBuf,
    /// The stance executable (a release build).
    #[arg(long, default_value_os_t = root().join("target/release/stance"))]
    stance: PathBuf,
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("bench/ has a parent")
        .to_path_buf()
}

fn run(a: &Args, scenario: &Path, rate: f64, extra: &[&str], out: &Path) -> Result<Value, String> {
    let _ = std::fs::remove_dir_all(out);
    let output = Command::new(&a.stance)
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
        .map_err(|e| format!("{}: {e}", a.stance.display()))?;
    if !output.status.success() {
        return Err(format!(
            "stance run failed for {}: {}",
            out.display(),
            String::from_utf8_lossy(&output.stderr)
        ));
    }
    let path = out.join("summary.json");
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
}

fn miss_percent(v: &Value) -> f64 {
    v["miss_rate"].as_f64().unwrap_or(f64::NAN) * 100.0
}

fn us(v: &Value, hist: &str, q: &str) -> f64 {
    v["latency_ns"][hist][q].as_f64().unwrap_or(f64::NAN) / 1e3
}

fn main() -> ExitCode {
    let a = <Args as clap::Parser>::parse();
    match bench(&a) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("loop-bench: error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn bench(a: &Args) -> Result<(), String> {
    if !a.stance.exists() {
        return Err(format!(
            "{} not found: build it first with `cargo build --release -p stance`",
            a.stance.display()
        ));
    }
    let scenario = stance_common::Scenario::load(&a.scenario).map_err(|e| e.to_string())?;
    std::fs::create_dir_all(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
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
            a,
            &a.scenario,
            rate,
            &["--bare"],
            &a.out.join(format!("bare-{rate}")),
        )?;
        let lp = run(
            a,
            &a.scenario,
            rate,
            &[],
            &a.out.join(format!("loop-{rate}")),
        )?;
        let (m, mb) = (miss_percent(&lp), miss_percent(&bare));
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
    println!(
        "\nbudget under {} µs of synthetic work per Newton iteration, 1 kHz:",
        a.load_us
    );
    println!("{:>10} | {:>8} | statuses", "budget", "miss %");
    for budget in [false, true] {
        let mut sc = scenario.clone();
        sc.realtime.budget = budget;
        sc.realtime.synthetic_iteration_load_us = a.load_us;
        let p = a.out.join(format!("loaded-{budget}.toml"));
        let text = toml::to_string_pretty(&sc).map_err(|e| e.to_string())?;
        std::fs::write(&p, text).map_err(|e| format!("{}: {e}", p.display()))?;
        let s = run(a, &p, 1000.0, &[], &a.out.join(format!("loaded-{budget}")))?;
        let st: Vec<String> = s["controller_statuses"]
            .as_object()
            .into_iter()
            .flatten()
            .filter(|(_, v)| v.as_u64().unwrap_or(0) > 0)
            .map(|(k, v)| format!("{k} {v}"))
            .collect();
        println!(
            "{:>10} | {:>8.3} | {}",
            if budget { "on" } else { "off" },
            miss_percent(&s),
            st.join(", ")
        );
    }
    Ok(())
}
