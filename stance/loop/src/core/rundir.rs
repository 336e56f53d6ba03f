//! The run directory: resolved scenario, per-role tables, the merged `trajectory.csv`, and
//! `summary.json` (documented in `docs/run-directory.md`).

use super::Role;
use serde_json::{Value, json};
use stance_common::Scenario;
use stance_common::measures::table::Table;
use stance_controller::Status;
use std::path::{Path, PathBuf};

/// `runs/<name>-<unix seconds>`: where a command writes when not told.
pub fn default_dir(name: &str) -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    PathBuf::from("runs").join(format!("{name}-{secs}"))
}

/// Creates the run directory (default `runs/<scenario>-<unix seconds>`) and writes the
/// resolved scenario into it.
pub fn create(out: Option<PathBuf>, scenario: &Scenario) -> Result<PathBuf, super::Failure> {
    let dir = out.unwrap_or_else(|| default_dir(&scenario.name));
    std::fs::create_dir_all(&dir).map_err(|e| {
        super::Failure::runtime(format!(
            "cannot create run directory {}: {e}",
            dir.display()
        ))
    })?;
    write_scenario(&dir, scenario).map_err(super::Failure::io(&dir))?;
    Ok(dir)
}

/// A role's statistics, `<stem>.json`, or `null` when it was not written.
pub fn read_stats(dir: &Path, stem: &str) -> Value {
    std::fs::read_to_string(dir.join(format!("{stem}.json")))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(Value::Null)
}

/// A merged and summarised run: what `run`, `simulate` and `report` hand to the report.
pub struct Summarised {
    /// The merged trajectory (as written to `trajectory.csv`).
    pub trajectory: Table,
    /// `summary.json`.
    pub summary: Value,
}

/// Merges and summarises a run directory again from its files (`stance report`): the
/// mode and processes are those of the `summary.json` already there.
pub fn resummarise(dir: &Path, scenario: &Scenario) -> std::io::Result<Summarised> {
    let previous = read_stats(dir, "summary");
    let (trajectory, _) = merge(dir)?;
    let mode = previous["mode"].as_str().unwrap_or("unknown").to_string();
    let summary = summarize(
        dir,
        scenario,
        &trajectory,
        &mode,
        previous["processes"].clone(),
    )?;
    Ok(Summarised {
        trajectory,
        summary,
    })
}

/// Writes the resolved scenario as TOML, every default a peer must match written out
/// ([`Scenario::resolved`]).
pub fn write_scenario(dir: &Path, scenario: &Scenario) -> std::io::Result<()> {
    let text = toml::to_string_pretty(&scenario.resolved())
        .map_err(|e| std::io::Error::other(e.to_string()))?;
    std::fs::write(dir.join("scenario.toml"), text)
}

/// One role's rows: `<role>.csv`, then each restart's `<role>.r<i>.csv`, each read from its
/// `.partial` spool when the process was killed before finishing it (a torn last line
/// dropped). Later incarnations follow earlier ones. Notes say what was recovered.
fn role_table(dir: &Path, role: Role, notes: &mut Vec<Value>) -> Option<Table> {
    let mut out: Option<Table> = None;
    for i in 0.. {
        let path = dir.join(format!("{}.csv", role.file_stem(i)));
        let partial = stance_common::measures::table::partial_path(&path);
        let t = if path.exists() {
            Table::read_csv(&path).ok()
        } else if partial.exists() {
            match stance_common::measures::table::read_partial_csv(&partial) {
                Ok((t, torn)) => {
                    notes.push(json!({"file": partial.file_name().map(|f| f.to_string_lossy().to_string()), "rows": t.rows(), "torn_lines_dropped": torn}));
                    Some(t)
                }
                Err(e) => {
                    notes.push(json!({"file": partial.file_name().map(|f| f.to_string_lossy().to_string()), "error": e.to_string()}));
                    None
                }
            }
        } else if i == 0 {
            None
        } else {
            break;
        };
        match (&mut out, t) {
            (None, Some(t)) => out = Some(t),
            (Some(o), Some(t)) if o.header == t.header => {
                for r in 0..t.rows() {
                    o.push(t.row(r));
                }
            }
            _ => {}
        }
    }
    out
}

/// Joins the plant's, estimator's and controller's tables by tick into `trajectory.csv`
/// (missing rows and missing tables give NaN; restarted processes' tables are appended, and
/// a tick answered twice keeps the later row). Returns the trajectory and notes on tables
/// recovered from `.partial` spools.
pub fn merge(dir: &Path) -> std::io::Result<(Table, Vec<Value>)> {
    let mut notes = Vec::new();
    // The plant's table is the base (one row per tick); with an external plant, the
    // estimator's (one row per measurement), then the controller's.
    let mut tables: Vec<Table> = Role::ALL
        .iter()
        .filter_map(|r| role_table(dir, *r, &mut notes))
        .collect();
    if tables.is_empty() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::NotFound,
            "none of plant.csv, estimator.csv, controller.csv (or their .partial spools) was written",
        ));
    }
    let plant = tables.remove(0);
    let others: Vec<&Table> = tables.iter().collect();
    let mut header = plant.header.clone();
    for t in &others {
        header.extend(t.header.iter().skip(1).cloned());
    }
    let mut out = Table::with_capacity(header, plant.rows());
    let index = |t: &Table| {
        let mut m = std::collections::HashMap::new();
        for i in 0..t.rows() {
            m.insert(t.row(i)[0] as u64, i);
        }
        m
    };
    let idx: Vec<_> = others.iter().map(|t| index(t)).collect();
    let mut row = Vec::with_capacity(out.cols());
    for i in 0..plant.rows() {
        row.clear();
        row.extend_from_slice(plant.row(i));
        let k = plant.row(i)[0] as u64;
        for (t, m) in others.iter().zip(&idx) {
            match m.get(&k) {
                Some(&j) => row.extend_from_slice(&t.row(j)[1..]),
                None => row.extend(std::iter::repeat_n(f64::NAN, t.cols() - 1)),
            }
        }
        out.push(&row);
    }
    out.write_csv(&dir.join("trajectory.csv"))?;
    Ok((out, notes))
}

/// Where a run's deadline misses are read: the plant's own `deadline_miss` column, else the
/// misses the measurements reported (`reported_miss`, `answered_seq`, since protocol v2: an external
/// plant); the column and its source, or `None` when neither was recorded.
pub fn miss_column(traj: &Table) -> Option<(usize, &'static str)> {
    traj.column("deadline_miss")
        .map(|c| (c, "plant"))
        .or_else(|| {
            traj.column("reported_miss")
                .map(|c| (c, "measurements (answered_seq)"))
        })
}

/// Runs of consecutive missed ticks: count, total, and the longest (up to 20, longest first)
/// as first tick, last tick, length. A run is consecutive rows of the trajectory; a tick that
/// goes back (an external plant's sequence resynchronised after a jump) ends the run.
pub fn miss_gaps(traj: &Table) -> Value {
    let (Some((c, _)), Some(ck)) = (miss_column(traj), traj.column("k")) else {
        return Value::Null;
    };
    let mut runs: Vec<(u64, u64)> = Vec::new();
    let mut open: Option<(u64, u64)> = None;
    for i in 0..traj.rows() {
        let (k, m) = (traj.row(i)[ck] as u64, traj.row(i)[c] > 0.5);
        open = match (open, m) {
            (None, true) => Some((k, k)),
            (Some((a, b)), true) if k > b => Some((a, k)),
            (Some(r), true) => {
                runs.push(r);
                Some((k, k))
            }
            (Some(r), false) => {
                runs.push(r);
                None
            }
            (None, false) => None,
        };
    }
    runs.extend(open);
    let count = runs.len();
    runs.sort_by_key(|(a, b)| std::cmp::Reverse(b - a));
    let longest: Vec<Value> = runs
        .iter()
        .take(20)
        .map(|(a, b)| json!({"first_tick": a, "last_tick": b, "ticks": b - a + 1}))
        .collect();
    json!({"runs": count, "longest": longest})
}

fn stats(v: impl Iterator<Item = f64>) -> Value {
    let v: Vec<f64> = v.filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return json!({"rms": null, "range": null, "mean": null});
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let rms = (v.iter().map(|x| x * x).sum::<f64>() / n).sqrt();
    let (lo, hi) = v
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    json!({"rms": rms, "range": hi - lo, "mean": mean, "min": lo, "max": hi})
}

/// Every histogram saved in the run directory (`<role>.<name>.hdr`), summarised: p50, p90,
/// p99, p99.9, p99.99, max, count (ns, or iterations).
pub fn latency(dir: &Path) -> Value {
    let mut m = serde_json::Map::new();
    let files = histogram_files(dir);
    for f in files {
        let Some(stem) = f.file_stem().map(|s| s.to_string_lossy().to_string()) else {
            continue;
        };
        if let Ok(h) = stance_common::measures::histograms::load(&f) {
            m.insert(stem, stance_common::measures::histograms::summary(&h));
        }
    }
    Value::Object(m)
}

/// The `.hdr` histogram files of a run directory, sorted by name.
pub fn histogram_files(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "hdr"))
        .collect();
    files.sort();
    files
}

/// The percentile columns of the latency table.
pub const LATENCY_COLUMNS: [&str; 6] = ["p50", "p90", "p99", "p99_9", "p99_99", "max"];

/// One row of the latency table per histogram of `l` (`summary.json`'s `latency_ns`): the
/// name, its unit (`µs`, or `iterations`), the columns of [`LATENCY_COLUMNS`] in that unit
/// (`-` where missing, one decimal) and the count.
pub fn latency_rows(l: &Value) -> Vec<(String, &'static str, [String; 6], Value)> {
    let Some(m) = l.as_object() else {
        return Vec::new();
    };
    m.iter()
        .map(|(k, v)| {
            let (unit, scale) = if k.ends_with(".iterations") {
                ("iterations", 1.0)
            } else {
                ("µs", 1e3)
            };
            let cells = LATENCY_COLUMNS.map(|q| {
                v[q].as_f64()
                    .map_or("-".to_string(), |x| format!("{:.1}", x / scale))
            });
            (k.clone(), unit, cells, v["count"].clone())
        })
        .collect()
}

/// Prints the latency table.
pub fn print_latency(l: &Value) {
    let rows = latency_rows(l);
    if rows.is_empty() {
        return;
    }
    println!(
        "{:<30} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>8}",
        "histogram (µs; iterations)", "p50", "p90", "p99", "p99.9", "p99.99", "max", "count"
    );
    for (k, _, c, count) in rows {
        println!(
            "{k:<30} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {count:>8}",
            c[0], c[1], c[2], c[3], c[4], c[5]
        );
    }
}

/// Computes `summary.json` from the merged trajectory and the per-process statistics.
pub fn summarize(
    dir: &Path,
    scenario: &Scenario,
    traj: &Table,
    mode: &str,
    processes: Value,
) -> std::io::Result<Value> {
    let model = scenario.model();
    let col = |name: &str| traj.column(name);
    let samples = traj.rows();
    // Unknown is null, never 0.
    let (misses, misses_source) = match miss_column(traj) {
        Some((c, source)) => (
            Some(traj.values(c).filter(|v| *v > 0.5).count() as u64),
            Some(source),
        ),
        None => (None, None),
    };
    let mut statuses = serde_json::Map::new();
    if let Some(c) = col("status") {
        for s in Status::ALL {
            let n = traj.values(c).filter(|v| *v == s.code() as f64).count();
            statuses.insert(s.as_str().into(), json!(n));
        }
        let missing = traj.values(c).filter(|v| v.is_nan()).count();
        statuses.insert("no_answer".into(), json!(missing));
    }
    let mut sway = serde_json::Map::new();
    for s in model.states() {
        let name = format!(
            "true_{}_{}",
            s.name,
            stance_common::measures::table::unit_suffix(s.unit)
        );
        if let Some(c) = col(&name) {
            sway.insert(name, stats(traj.values(c)));
        }
    }
    let mut energy = serde_json::Map::new();
    let nu = model.nu();
    for (i, u) in model.inputs().iter().enumerate() {
        // Joint i's rate is state nu + i for both models (angles first, then rates).
        let rate = &model.states()[nu + i];
        let (Some(cu), Some(cw)) = (
            col(&format!("applied_{}_nm", u.name)),
            col(&format!(
                "true_{}_{}",
                rate.name,
                stance_common::measures::table::unit_suffix(rate.unit)
            )),
        ) else {
            continue;
        };
        let sum: f64 = (0..samples)
            .map(|k| traj.row(k)[cu] * traj.row(k)[cw])
            .sum();
        energy.insert(
            u.name.into(),
            json!({"sum_u_rate_nm_rad_s": sum, "work_j": sum * scenario.dt_s}),
        );
    }
    let summary = json!({
        "scenario": scenario.name,
        "model": model.name(),
        "mode": mode,
        "dt_s": scenario.dt_s,
        "samples": samples,
        "expected_samples": scenario.samples(),
        // The last tick recorded: a plant on another host may have run to its end with
        // some of its samples lost on the way (an outage), so `samples` alone cannot say.
        "last_tick": col("k").and_then(|c| traj.values(c).filter(|v| v.is_finite()).map(|v| v as u64).max()),
        "deadline_misses": misses,
        "miss_gaps": miss_gaps(traj),
        "misses": super::timeline::Timeline::read(dir).map(|t| t.attribute()),
        "misses_source": misses_source,
        // Of the ticks that could miss: tick 0 has no answer to wait for.
        "miss_rate": misses.map(|m| if samples > 1 { m as f64 / (samples - 1) as f64 } else { 0.0 }),
        "controller": if processes["external"]["role"] == "controller" { "external".to_string() } else { format!("{:?}", scenario.controller.kind).to_lowercase() },
        "controller_statuses": statuses,
        "sway": sway,
        "cop_m": col("cop_m").map(|c| stats(traj.values(c))),
        "com_m": col("com_m").map(|c| stats(traj.values(c))),
        "energy": energy,
        "latency_ns": latency(dir),
        "processes": processes,
    });
    let text = serde_json::to_string_pretty(&summary).expect("plain data");
    let tmp = dir.join("summary.json.partial");
    std::fs::write(&tmp, text)?;
    std::fs::rename(tmp, dir.join("summary.json"))?;
    Ok(summary)
}

/// `12 (0.240 %, from the plant)`, or `unknown` when the run recorded none (a summary's
/// `deadline_misses` is null then, never 0).
pub fn describe_misses(s: &Value) -> String {
    match (s["deadline_misses"].as_u64(), s["miss_rate"].as_f64()) {
        (Some(m), Some(r)) => format!(
            "{m} ({:.3} %, from the {})",
            100.0 * r,
            s["misses_source"].as_str().unwrap_or("?")
        ),
        _ => "unknown (no plant table and no protocol v2 measurements)".into(),
    }
}

/// The short table printed at the end of a run.
pub fn print_summary(s: &Value) {
    print_latency(&s["latency_ns"]);
    println!(
        "── {} ({}, {}) ──",
        s["scenario"].as_str().unwrap_or("?"),
        s["model"].as_str().unwrap_or("?"),
        s["mode"].as_str().unwrap_or("?")
    );
    println!(
        "samples          {} of {}",
        s["samples"], s["expected_samples"]
    );
    println!("deadline misses  {}", describe_misses(s));
    let missed = s["misses"]["missed_ticks"].as_u64().unwrap_or(0);
    if missed > 0 {
        println!(
            "miss causes      {} ({} events)",
            super::timeline::describe(&s["misses"]),
            s["misses"]["events"]
        );
        // The host's (its own timer stalled in the same window) apart from the loop's.
        if s["processes"]["sentinel"].is_null() {
            println!("host / loop      not told apart (no sentinel timer ran)");
        } else {
            let host = s["misses"]["causes"]["host_stall"].as_u64().unwrap_or(0);
            println!(
                "host / loop      {host} the host's (the sentinel timer stalled too), {} the loop's",
                missed.saturating_sub(host)
            );
        }
    }
    if let Some(m) = s["controller_statuses"].as_object() {
        let parts: Vec<String> = m
            .iter()
            .filter(|(_, v)| v.as_u64().unwrap_or(0) > 0)
            .map(|(k, v)| format!("{k} {v}"))
            .collect();
        println!(
            "controller       {} ({})",
            s["controller"].as_str().unwrap_or("?"),
            parts.join(", ")
        );
    }
    if let Some(m) = s["sway"].as_object() {
        for (k, v) in m {
            println!(
                "{k:<26} rms {:>10.3e}  range {:>10.3e}",
                v["rms"].as_f64().unwrap_or(f64::NAN),
                v["range"].as_f64().unwrap_or(f64::NAN)
            );
        }
    }
    for key in ["cop_m", "com_m"] {
        let v = &s[key];
        if v.is_null() {
            continue;
        }
        println!(
            "{key:<26} rms {:>10.3e}  range {:>10.3e}",
            v["rms"].as_f64().unwrap_or(f64::NAN),
            v["range"].as_f64().unwrap_or(f64::NAN)
        );
    }
    if let Some(m) = s["energy"].as_object() {
        for (k, v) in m {
            println!(
                "energy {k:<19} Σu·ω {:>10.3e} N·m·rad/s  work {:>10.3e} J",
                v["sum_u_rate_nm_rad_s"].as_f64().unwrap_or(f64::NAN),
                v["work_j"].as_f64().unwrap_or(f64::NAN)
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn miss_runs_are_consecutive_rows_and_a_tick_that_goes_back_ends_one() {
        let mut t = Table::with_capacity(vec!["k".into(), "deadline_miss".into()], 16);
        // Misses at 3-4, then an external plant's seq jumped far ahead (missed) and came back
        // to 6-7 (missed): three runs, never a negative length.
        for (k, m) in [
            (1, 0),
            (2, 0),
            (3, 1),
            (4, 1),
            (5, 0),
            (1u64 << 40, 1),
            (6, 1),
            (7, 1),
            (8, 0),
        ] {
            t.push(&[k as f64, f64::from(m)]);
        }
        let g = miss_gaps(&t);
        assert_eq!(g["runs"], 3, "{g}");
        let longest = g["longest"].as_array().unwrap();
        assert_eq!(longest[0]["first_tick"], 3);
        assert_eq!(longest[0]["ticks"], 2);
        assert!(
            longest.iter().all(|r| r["ticks"].as_u64().unwrap() >= 1),
            "{g}"
        );
    }
}
