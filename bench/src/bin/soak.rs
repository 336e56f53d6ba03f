//! Soak: one long real-time run, watched from outside. Every `--sample-s` it reads the resident
//! set size of the launcher and the three processes (`/proc/<pid>/status`, VmRSS); at the end it
//! checks every table is complete and cuts the run into `--window-s` windows from the per-tick
//! time stamps (`<role>.timing.csv`): misses, end to end p50 / p99 / max, solve p99 per window.
//!
//! ```sh
//! cargo build --release -p stance && cargo run --release -p stance-bench --bin soak -- \
//!     [--scenario scenarios/ankle-hip-benchmark.toml] [--rate-hz 1000] [--duration-s 3600] \
//!     [--window-s 600] [--out runs/soak]
//! ```
#![allow(missing_docs)]

use serde_json::{Value, json};
use stance_bench::{root, stance_beside};
use stance_common::measures::analysis::percentile;
use std::path::PathBuf;
use std::process::{Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

#[derive(clap::Parser)]
#[command(name = "soak")]
struct Args {
    /// The scenario (TOML).
    #[arg(long, default_value_os_t = root().join("scenarios/ankle-hip-benchmark.toml"))]
    scenario: PathBuf,
    /// Sampling rate, Hz.
    #[arg(long, default_value_t = 1000.0)]
    rate_hz: f64,
    /// Length of the run, s.
    #[arg(long, default_value_t = 3600.0)]
    duration_s: f64,
    /// Length of a window of the drift table, s.
    #[arg(long, default_value_t = 600.0)]
    window_s: f64,
    /// How often the resident set sizes are read, s.
    #[arg(long, default_value_t = 10.0)]
    sample_s: f64,
    /// The run directory (soak.json goes beside its files).
    #[arg(long, default_value_os_t = root().join("runs/soak"))]
    out: PathBuf,
    /// The stance executable (a release build).
    #[arg(long, default_value_os_t = stance_beside())]
    stance: PathBuf,
}

fn main() -> ExitCode {
    let a = <Args as clap::Parser>::parse();
    stance_bench::exit("soak", soak(&a))
}

fn rss_kib(pid: u32) -> Option<f64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    s.lines()
        .find(|l| l.starts_with("VmRSS:"))?
        .split_whitespace()
        .nth(1)?
        .parse()
        .ok()
}

fn soak(a: &Args) -> Result<(), String> {
    let instance = format!("soak{}", std::process::id());
    let _ = std::fs::remove_dir_all(&a.out);
    let mut child = Command::new(&a.stance)
        .arg("run")
        .arg(&a.scenario)
        .args(["--rate-hz", &a.rate_hz.to_string()])
        .args(["--duration", &a.duration_s.to_string()])
        .args(["--instance", &instance, "--out"])
        .arg(&a.out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|e| format!("{}: {e}", a.stance.display()))?;
    let launcher = child.id();
    let t0 = Instant::now();
    let roles = ["plant", "estimator", "controller"];
    let mut rss: Vec<Value> = Vec::new();
    loop {
        std::thread::sleep(Duration::from_secs_f64(a.sample_s));
        if child.try_wait().map_err(|e| e.to_string())?.is_some() {
            break;
        }
        let live = stance_common::wire::services::live_nodes_of(&instance);
        let mut row = json!({"t_s": t0.elapsed().as_secs_f64(), "launcher_kib": rss_kib(launcher)});
        for r in roles {
            let pid = live.iter().find(|(n, _)| n == r).map(|(_, p)| *p);
            row[format!("{r}_kib")] = json!(pid.and_then(rss_kib));
        }
        eprint!(
            "\rsoak: {:.0} of {} s",
            t0.elapsed().as_secs_f64(),
            a.duration_s
        );
        rss.push(row);
    }
    eprintln!();
    let status = child.wait().map_err(|e| e.to_string())?;
    let read = |f: &str| -> Result<stance_common::measures::table::Table, String> {
        stance_common::measures::table::Table::read_csv(&a.out.join(f))
            .map_err(|e| format!("{}: {e}", a.out.join(f).display()))
    };
    let summary: Value = serde_json::from_str(
        &std::fs::read_to_string(a.out.join("summary.json")).map_err(|e| e.to_string())?,
    )
    .map_err(|e| e.to_string())?;
    let expected = summary["expected_samples"].as_u64().unwrap_or(0) as usize;
    let mut complete = serde_json::Map::new();
    for f in [
        "plant.csv",
        "estimator.csv",
        "controller.csv",
        "plant.timing.csv",
        "estimator.timing.csv",
        "controller.timing.csv",
        "trajectory.csv",
    ] {
        complete.insert(f.into(), json!(read(f).map(|t| t.rows()).unwrap_or(0)));
    }
    // RSS after the first minute against the last sample: flat means no growth per hour.
    let growth = |key: &str| {
        let v: Vec<(f64, f64)> = rss
            .iter()
            .filter_map(|r| Some((r["t_s"].as_f64()?, r[key].as_f64()?)))
            .filter(|(t, _)| *t >= 60.0)
            .collect();
        match (v.first(), v.last()) {
            (Some(a), Some(b)) => {
                json!({"first_kib": a.1, "last_kib": b.1, "growth_kib": b.1 - a.1})
            }
            _ => Value::Null,
        }
    };
    let mut rss_growth = serde_json::Map::new();
    for r in roles {
        rss_growth.insert(r.into(), growth(&format!("{r}_kib")));
    }
    rss_growth.insert("launcher".into(), growth("launcher_kib"));
    let windows = windows(
        &read("plant.timing.csv")?,
        &read("controller.timing.csv")?,
        a,
    );
    println!(
        "soak: {} s at {} Hz, exit {status}; rows {} (expected {expected})",
        a.duration_s,
        a.rate_hz,
        Value::Object(complete.clone())
    );
    println!(
        "resident set growth after the first minute: {}",
        Value::Object(rss_growth.clone())
    );
    println!(
        "{:>8} | {:>8} {:>7} | {:>8} {:>8} {:>9} | {:>9}",
        "window", "miss %", "events", "e2e p50", "p99", "max µs", "solve p99"
    );
    for w in &windows {
        println!(
            "{:>6.0} s | {:>8.3} {:>7} | {:>8.1} {:>8.1} {:>9.1} | {:>9.1}",
            w["start_s"].as_f64().unwrap_or(0.0),
            w["miss_pct"].as_f64().unwrap_or(f64::NAN),
            w["events"].as_u64().unwrap_or(0),
            w["e2e_p50_us"].as_f64().unwrap_or(f64::NAN),
            w["e2e_p99_us"].as_f64().unwrap_or(f64::NAN),
            w["e2e_max_us"].as_f64().unwrap_or(f64::NAN),
            w["solve_p99_us"].as_f64().unwrap_or(f64::NAN),
        );
    }
    let v = json!({"scenario": a.scenario, "rate_hz": a.rate_hz, "duration_s": a.duration_s,
        "exit": status.code(), "expected_rows": expected, "rows": complete, "rss_growth": rss_growth,
        "rss": rss, "windows": windows, "misses": summary["misses"]});
    let p = a.out.join("soak.json");
    std::fs::write(&p, serde_json::to_string_pretty(&v).expect("plain data"))
        .map_err(|e| format!("{}: {e}", p.display()))?;
    println!("{}", p.display());
    Ok(())
}

/// Per window: miss %, miss events, end to end p50 / p99 / max, solve p99.
fn windows(
    plant: &stance_common::measures::table::Table,
    ctl: &stance_common::measures::table::Table,
    a: &Args,
) -> Vec<Value> {
    let per = (a.window_s * a.rate_hz).round().max(1.0) as usize;
    let q = |v: &mut Vec<f64>, p: f64| percentile(v, p).unwrap_or(f64::NAN) / 1e3;
    let mut out = Vec::new();
    let mut start = 0;
    while start < plant.rows() {
        let end = (start + per).min(plant.rows());
        let (mut e2e, mut misses, mut events, mut prev) = (Vec::new(), 0usize, 0usize, false);
        for i in start..end {
            let r = plant.row(i);
            let miss = r[4] > 0.5;
            misses += usize::from(miss);
            events += usize::from(miss && !prev);
            prev = miss;
            if r[3].is_finite() {
                e2e.push(r[3]);
            }
        }
        let mut solve: Vec<f64> = (0..ctl.rows())
            .map(|i| ctl.row(i))
            .filter(|r| (r[0] as usize) >= start && (r[0] as usize) < end && r[3].is_finite())
            .map(|r| r[3] - r[2])
            .collect();
        out.push(json!({
            "start_s": start as f64 / a.rate_hz,
            "ticks": end - start,
            "miss_pct": 100.0 * misses as f64 / (end - start) as f64,
            "events": events,
            "e2e_p50_us": q(&mut e2e, 0.5),
            "e2e_p99_us": q(&mut e2e, 0.99),
            "e2e_max_us": q(&mut e2e, 1.0),
            "solve_p99_us": q(&mut solve, 0.99),
        }));
        start = end;
    }
    out
}
