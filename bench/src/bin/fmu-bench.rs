//! The FMU as the plant, measured in real time beside the built-in body (docs/fmu.md):
//!
//! * **cost**: the SIP of `sip-2-2-transient.toml` at its 50 Hz and the ankle-hip body of
//!   `ankle-hip-benchmark.toml` at 1 kHz, each body the built-in RK4 or examples/fmu's FMU of
//!   it (the same RK4 in C with the same sub-steps, 20 per sample for the SIP at 50 Hz, one at
//!   1 kHz, behind the FMI calls): `plant.body_step` (p50, p99, max), end to end p99 and
//!   deadline misses;
//! * **mismatch**: the FMU matched to the scenario's body and one 10 % heavier (the SIP's mass
//!   and inertia; the ankle-hip's trunk), the controller planning on the scenario's body:
//!   sway (rms of the angles, of the COP) and misses.
//!
//! The arms run interleaved, rotated every round (no arm always first); each figure is the
//! median over the rounds with its range.
//!
//! ```sh
//! examples/fmu/build.sh
//! cargo build --release -p stance --features fmu -p stance-bench
//! target/release/fmu-bench [--rounds 3] [--duration-s 10] [--out runs/fmu-bench]
//! ```
#![allow(missing_docs)]

use serde_json::{Value, json};
use stance_bench::{root, rotation, stance_beside};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

#[derive(clap::Parser)]
struct Args {
    /// Rounds of all arms.
    #[arg(long, default_value_t = 3)]
    rounds: usize,
    /// Seconds of each SIP run (the ankle-hip runs take their scenario's 20 s).
    #[arg(long, default_value_t = 10.0)]
    duration_s: f64,
    /// Where the FMUs are (examples/fmu/build.sh's output).
    #[arg(long, default_value_os_t = root().join("target/fmu"))]
    fmu_dir: PathBuf,
    /// The stance executable, built with `--features fmu`.
    #[arg(long, default_value_os_t = stance_beside())]
    stance: PathBuf,
    /// The runs, the scenarios and `fmu-bench.json`.
    #[arg(long, default_value = "runs/fmu-bench")]
    out: PathBuf,
}

/// One arm: a scenario, a body, a rate.
struct Arm {
    label: &'static str,
    scenario: PathBuf,
    fmu: Option<&'static str>,
    rate_hz: Option<f64>,
    duration_s: Option<f64>,
}

fn main() -> ExitCode {
    let a = <Args as clap::Parser>::parse();
    stance_bench::exit("fmu-bench", bench(&a))
}

fn bench(a: &Args) -> Result<(), String> {
    for f in ["sip.fmu", "ankle_hip.fmu"] {
        if !a.fmu_dir.join(f).is_file() {
            return Err(format!(
                "{}: not built; run examples/fmu/build.sh",
                a.fmu_dir.join(f).display()
            ));
        }
    }
    std::fs::create_dir_all(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
    let arms = arms(a)?;
    let mut results: Vec<Vec<Value>> = vec![Vec::new(); arms.len()];
    for round in 0..a.rounds {
        for i in rotation(arms.len(), round) {
            let arm = &arms[i];
            let dir = a.out.join(format!("{}-r{round}", arm.label));
            let s = run(a, arm, &dir)?;
            eprintln!(
                "round {round} {}: body step p50 {} ns, misses {}",
                arm.label, s["body_p50_ns"], s["misses"]
            );
            results[i].push(s);
        }
    }
    let table = report(&arms, &results);
    println!("{table}");
    let all: Vec<Value> = arms
        .iter()
        .zip(&results)
        .map(|(arm, r)| json!({"arm": arm.label, "fmu": arm.fmu, "rate_hz": arm.rate_hz, "rounds": r}))
        .collect();
    let path = a.out.join("fmu-bench.json");
    std::fs::write(
        &path,
        serde_json::to_string_pretty(&all).expect("plain data"),
    )
    .map_err(|e| format!("{}: {e}", path.display()))?;
    std::fs::write(a.out.join("fmu-bench.md"), &table).map_err(|e| e.to_string())?;
    Ok(())
}

/// The arms, with the heavier bodies' scenarios written into `--out`.
fn arms(a: &Args) -> Result<Vec<Arm>, String> {
    let sip = root().join("scenarios/sip-2-2-transient.toml");
    let ah = root().join("scenarios/ankle-hip-ankle-strategy.toml");
    let heavy_sip = altered(
        &sip,
        &a.out.join("sip-heavier-body.toml"),
        &[
            ("mass = 76.0", "mass = 83.6"),
            ("inertia = 66.0", "inertia = 72.6"),
        ],
    )?;
    let heavy_ah = altered(
        &ah,
        &a.out.join("ankle-hip-heavier-trunk.toml"),
        &[(
            "trunk_mass_kg = 50.666666666666664",
            "trunk_mass_kg = 55.733333333333334",
        )],
    )?;
    // 1 kHz: the ankle-hip benchmark (its body is the ankle-strategy scenario's), whose
    // built-in body takes one RK4 step per sample there (`[plant] substeps` defaults to one
    // per ms): the FMU the same, so that the difference is the FMI calls'.
    let bench = root().join("scenarios/ankle-hip-benchmark.toml");
    let ah_text = std::fs::read_to_string(&ah).map_err(|e| format!("{}: {e}", ah.display()))?;
    let table = &ah_text[ah_text
        .find("[plant.fmu]")
        .ok_or_else(|| format!("{}: no [plant.fmu]", ah.display()))?..];
    let bench_fmu = a.out.join("ankle-hip-benchmark-fmu.toml");
    let text = std::fs::read_to_string(&bench).map_err(|e| format!("{}: {e}", bench.display()))?;
    std::fs::write(&bench_fmu, format!("{text}\n{table}")).map_err(|e| e.to_string())?;
    let bench_fmu = altered(
        &bench_fmu,
        &bench_fmu,
        &[("substeps = 100", "substeps = 1")],
    )?;
    let d = Some(a.duration_s);
    let arm = |label, scenario: &Path, fmu, rate_hz, duration_s| Arm {
        label,
        scenario: scenario.to_path_buf(),
        fmu,
        rate_hz,
        duration_s,
    };
    Ok(vec![
        arm("sip-50hz-builtin", &sip, None, None, d),
        arm("sip-50hz-fmu", &sip, Some("sip.fmu"), None, d),
        arm("ah-1khz-builtin", &bench, None, Some(1000.0), d),
        arm(
            "ah-1khz-fmu",
            &bench_fmu,
            Some("ankle_hip.fmu"),
            Some(1000.0),
            d,
        ),
        arm("sip-50hz-fmu-heavier", &heavy_sip, Some("sip.fmu"), None, d),
        arm("ah-10hz-fmu", &ah, Some("ankle_hip.fmu"), None, None),
        arm(
            "ah-10hz-fmu-heavier-trunk",
            &heavy_ah,
            Some("ankle_hip.fmu"),
            None,
            None,
        ),
    ])
}

/// `from` with the `[plant.fmu]` parameters of `edits` changed, written to `to`.
fn altered(from: &Path, to: &Path, edits: &[(&str, &str)]) -> Result<PathBuf, String> {
    let mut text = std::fs::read_to_string(from).map_err(|e| format!("{}: {e}", from.display()))?;
    let at = text
        .find("[plant.fmu]")
        .ok_or_else(|| format!("{}: no [plant.fmu] table", from.display()))?;
    for (old, new) in edits {
        let i = text[at..]
            .find(old)
            .ok_or_else(|| format!("{}: no `{old}` in [plant.fmu]", from.display()))?;
        text.replace_range(at + i..at + i + old.len(), new);
    }
    std::fs::write(to, text).map_err(|e| format!("{}: {e}", to.display()))?;
    Ok(to.to_path_buf())
}

/// One real-time run of `arm` into `dir`: its figures from `summary.json`.
fn run(a: &Args, arm: &Arm, dir: &Path) -> Result<Value, String> {
    let _ = std::fs::remove_dir_all(dir);
    let mut c = Command::new(&a.stance);
    c.arg("run").arg(&arm.scenario).arg("--out").arg(dir);
    if let Some(f) = arm.fmu {
        c.arg("--fmu").arg(a.fmu_dir.join(f));
    }
    if let Some(r) = arm.rate_hz {
        c.args(["--rate-hz", &r.to_string()]);
    }
    if let Some(d) = arm.duration_s {
        c.args(["--duration", &d.to_string()]);
    }
    let out = c
        .output()
        .map_err(|e| format!("{}: {e}", a.stance.display()))?;
    let text = std::fs::read_to_string(dir.join("summary.json")).map_err(|e| {
        format!(
            "{}: no summary.json ({e}); stance said: {}",
            arm.label,
            String::from_utf8_lossy(&out.stderr)
        )
    })?;
    let s: Value = serde_json::from_str(&text).map_err(|e| e.to_string())?;
    let body = &s["latency_ns"]["plant.body_step"];
    let sway = s["sway"]
        .as_object()
        .and_then(|m| m.values().next())
        .map_or(Value::Null, |v| v["rms"].clone());
    Ok(json!({
        "exit": out.status.code(),
        "samples": s["samples"],
        "misses": s["deadline_misses"],
        "body_p50_ns": body["p50"],
        "body_p99_ns": body["p99"],
        "body_max_ns": body["max"],
        "end_to_end_p99_ns": s["latency_ns"]["plant.end_to_end"]["p99"],
        "sway_rms_rad": sway,
        "cop_rms_m": s["cop_m"]["rms"],
    }))
}

/// The median and range of `key` over an arm's rounds: `m [lo, hi]`.
fn spread(rounds: &[Value], key: &str, scale: f64, digits: usize) -> String {
    let mut v: Vec<f64> = rounds
        .iter()
        .filter_map(|r| r[key].as_f64())
        .map(|x| x * scale)
        .collect();
    if v.is_empty() {
        return "–".into();
    }
    v.sort_by(f64::total_cmp);
    let m = if v.len() % 2 == 1 {
        v[v.len() / 2]
    } else {
        (v[v.len() / 2 - 1] + v[v.len() / 2]) / 2.0
    };
    format!(
        "{m:.digits$} [{:.digits$}, {:.digits$}]",
        v[0],
        v[v.len() - 1]
    )
}

/// The markdown tables of docs/fmu.md: cost, then mismatch.
fn report(arms: &[Arm], results: &[Vec<Value>]) -> String {
    let rounds = results.first().map_or(0, Vec::len);
    let mut t = format!(
        "Median [min, max] over {rounds} interleaved rounds.\n\n| arm | body step p50, µs | p99, µs | max, µs | end to end p99, µs | misses | samples |\n| --- | --- | --- | --- | --- | --- | --- |\n"
    );
    for (arm, r) in arms.iter().zip(results) {
        t += &format!(
            "| {} | {} | {} | {} | {} | {} | {} |\n",
            arm.label,
            spread(r, "body_p50_ns", 1e-3, 1),
            spread(r, "body_p99_ns", 1e-3, 1),
            spread(r, "body_max_ns", 1e-3, 1),
            spread(r, "end_to_end_p99_ns", 1e-3, 0),
            spread(r, "misses", 1.0, 0),
            spread(r, "samples", 1.0, 0),
        );
    }
    t += "\n| arm | sway rms of the first angle, mrad | COP rms, mm | misses |\n| --- | --- | --- | --- |\n";
    for (arm, r) in arms.iter().zip(results) {
        if arm.fmu.is_none() || arm.rate_hz.is_some() {
            continue;
        }
        t += &format!(
            "| {} | {} | {} | {} |\n",
            arm.label,
            spread(r, "sway_rms_rad", 1e3, 2),
            spread(r, "cop_rms_m", 1e3, 2),
            spread(r, "misses", 1.0, 0),
        );
    }
    t
}
