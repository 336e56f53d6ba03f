//! `stance report DIR` on a `loop-bench` output directory (one with `bench.json`): per rate,
//! `misses-<rate>.svg` (the miss causes of each arm, a bar chart), `cdf-<rate>.svg` (the
//! percentile distributions of the arms' merged histograms: end to end for the loop arms,
//! wake-up lateness for the timer) and `bench.md` (the tables and the paired differences).

use super::plots;
use super::report::percentile_plot;
use serde_json::Value;
use stance_loop::core::Failure;
use stance_loop::core::timeline::CAUSES;
use std::fmt::Write as _;
use std::path::Path;

/// Whether `dir` is a `loop-bench` output directory.
pub fn is_bench_dir(dir: &Path) -> bool {
    dir.join("bench.json").is_file()
}

/// Draws the pictures and writes `bench.md`.
pub fn draw(dir: &Path) -> Result<(), Failure> {
    let path = dir.join("bench.json");
    let text = std::fs::read_to_string(&path).map_err(Failure::io(&path))?;
    let b: Value = serde_json::from_str(&text)
        .map_err(|e| Failure::runtime(format!("{}: {e}", path.display())))?;
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Loop benchmark: {}\n\n{} segments of {} s per arm, arms interleaved in rotated order; \
         intervals are 95 % Student-t intervals of the paired (segment by segment) differences.\n",
        b["scenario"].as_str().unwrap_or("?"),
        b["segments"],
        b["segment_s"]
    );
    for r in b["rates"].as_array().into_iter().flatten() {
        rate_section(dir, r, &mut md)?;
    }
    let p = dir.join("bench.md");
    std::fs::write(&p, md).map_err(Failure::io(&p))
}

/// The mean of a JSON array of numbers (0 for none).
fn mean(v: &Value) -> f64 {
    let a: Vec<f64> = v
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(Value::as_f64)
        .collect();
    a.iter().sum::<f64>() / a.len().max(1) as f64
}

/// A paired difference's mean and 95 % interval.
fn interval(v: &Value) -> String {
    format!(
        "{:+.3} [{:+.3}, {:+.3}]",
        v["mean"].as_f64().unwrap_or(f64::NAN),
        v["lo"].as_f64().unwrap_or(f64::NAN),
        v["hi"].as_f64().unwrap_or(f64::NAN)
    )
}

/// One rate: the arms' table, the paired differences, the pictures and the targets.
fn rate_section(dir: &Path, r: &Value, md: &mut String) -> Result<(), Failure> {
    let rate = r["rate_hz"].as_f64().unwrap_or(0.0);
    let arms = r["arms"].as_object().cloned().unwrap_or_default();
    let _ = writeln!(md, "## {rate} Hz\n");
    let _ = writeln!(
        md,
        "| arm | miss % (mean of segments) | events / min | p50 µs | p99 µs | p99.9 µs | max µs | solve p50 / p99 µs |\n| --- | --- | --- | --- | --- | --- | --- | --- |"
    );
    let mut hists = Vec::new();
    let mut bars = Vec::new();
    for (name, a) in &arms {
        arm_row(name, a, md);
        if let Some(h) = a["histogram"].as_str()
            && let Ok(x) = stance_common::measures::histograms::load(&dir.join(h))
        {
            hists.push((name.clone(), x));
        }
        if let Some(c) = a["causes"].as_object().filter(|c| !c.is_empty()) {
            let v = CAUSES
                .iter()
                .map(|k| c.get(*k).and_then(Value::as_f64).unwrap_or(0.0));
            bars.push((name.clone(), v.collect::<Vec<f64>>()));
        }
    }
    let _ = writeln!(
        md,
        "\n| paired difference | miss pp | events / min | p50 µs | p99 µs |\n| --- | --- | --- | --- | --- |"
    );
    for p in r["paired"].as_array().into_iter().flatten() {
        let _ = writeln!(
            md,
            "| {} − {} | {} | {} | {} | {} |",
            p["a"].as_str().unwrap_or("?"),
            p["b"].as_str().unwrap_or("?"),
            interval(&p["miss_pp"]),
            interval(&p["events_per_min"]),
            interval(&p["p50_us"]),
            interval(&p["p99_us"])
        );
    }
    let cdf = format!("cdf-{rate}.svg");
    if percentile_plot(
        &hists,
        &dir.join(&cdf),
        &format!("{rate} Hz: end to end (loop arms), wake-up lateness (timer)"),
    )? {
        let _ = writeln!(md, "\n![percentile distributions]({cdf})");
    }
    if !bars.is_empty() {
        let f = format!("misses-{rate}.svg");
        plots::grouped_bars(
            &dir.join(&f),
            &format!("{rate} Hz: missed ticks by cause"),
            "missed ticks",
            &CAUSES,
            &bars,
        )?;
        let _ = writeln!(md, "\n![miss causes]({f})");
    }
    targets(&r["targets"], md);
    Ok(())
}

/// One arm's row of the table.
fn arm_row(name: &str, a: &Value, md: &mut String) {
    let m = &a["merged_us"];
    let f = |k: &str| m[k].as_f64().unwrap_or(f64::NAN);
    let _ = writeln!(
        md,
        "| {name}{} | {:.3} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} / {:.1} |",
        if a["what"] == "timer wake-up lateness" {
            " (lateness)"
        } else {
            ""
        },
        mean(&a["miss_pct"]),
        mean(&a["events_per_min"]),
        f("p50"),
        f("p99"),
        f("p99_9"),
        f("max"),
        a["solve_p50_us"].as_f64().unwrap_or(f64::NAN),
        a["solve_p99_us"].as_f64().unwrap_or(f64::NAN),
    );
}

/// The benchmark's targets and whether each was met.
fn targets(t: &Value, md: &mut String) {
    if t.is_null() {
        return;
    }
    let yes = |v: &Value| if v["met"] == true { "met" } else { "not met" };
    let _ = writeln!(
        md,
        "\nTargets: loop − bare ≤ 0.05 pp with the upper end ≤ 0.1 pp: {} ({}); loop p99 {:.1} µs ≤ {:.1}: {}; loop p50 {:.1} µs ≤ {:.1}: {}.\n",
        interval(&t["miss_pp"]),
        yes(&t["miss_pp"]),
        t["p99"]["loop_us"].as_f64().unwrap_or(f64::NAN),
        t["p99"]["bound_us"].as_f64().unwrap_or(f64::NAN),
        yes(&t["p99"]),
        t["p50"]["loop_us"].as_f64().unwrap_or(f64::NAN),
        t["p50"]["bound_us"].as_f64().unwrap_or(f64::NAN),
        yes(&t["p50"]),
    );
}
