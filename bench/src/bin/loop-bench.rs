//! Loop benchmark, paired and interleaved: the three-process loop, the bare chain (the same
//! processes, channels and wake-ups doing no work) and a lone timer thread (the host's own
//! limit) alternate in short segments (ABC, BCA, CAB, …), so slow changes of the shared host hit
//! every arm alike, and each comparison is a paired difference with a 95 % interval.
//!
//! ```sh
//! cargo build --release -p stance && cargo run --release -p stance-bench --bin loop-bench -- \
//!     [--scenario scenarios/ankle-hip-benchmark.toml] [--rates 1000] [--segments 10] \
//!     [--segment-s 6] [--arms loop,bare,timer,default] [--loads cpu,memory,io] [--out runs/loop-bench]
//! ```
//!
//! Writes `bench.json` (every segment, the paired intervals, the miss causes, the targets) and
//! merged histograms `<rate>-<arm>.hdr` into `--out`; `stance report <out>` draws them.
#![allow(missing_docs)]

use hdrhistogram::Histogram;
use serde_json::{Value, json};
use stance_bench::hogs::{Hog, Load};
use stance_bench::{Interval, root, rotation, stance_beside};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum Kind {
    /// The loop with the scenario's real-time settings (its profile).
    Loop,
    /// The bare chain with the same settings.
    Bare,
    /// `stance timer` with the plant's settings.
    Timer,
    /// The loop under default scheduling (`profile = "none"`, no per-process settings).
    Default,
    /// The bare chain under default scheduling.
    DefaultBare,
    /// The loop with the deadline budget off.
    NoBudget,
    /// The loop with `--load-us` of busy work in every Newton iteration, budget on.
    Loaded,
    /// The same with the budget off.
    LoadedNoBudget,
    /// The loop with a scenario of `--variants` (another placement, other priorities, …).
    Variant,
    /// The loop without its live statistics (`[realtime] stats_hz = 0`): what publishing
    /// them costs, paired with `loop`.
    NoStats,
    /// The loop recorded into MCAP (`stance run --record`): what recording costs.
    Record,
    /// The loop split across two hosts on this machine: the plant in one iceoryx2 domain,
    /// estimator and controller in another, joined by `stance tunnel` over Zenoh on loopback
    /// (docs/cross-host.md): what the tunnel costs, paired with `loop`.
    Tunnel,
}

impl Kind {
    fn as_str(self) -> &'static str {
        match self {
            Kind::Loop => "loop",
            Kind::Bare => "bare",
            Kind::Timer => "timer",
            Kind::Default => "default",
            Kind::DefaultBare => "default-bare",
            Kind::NoBudget => "no-budget",
            Kind::Loaded => "loaded",
            Kind::LoadedNoBudget => "loaded-no-budget",
            Kind::Variant => "variant",
            Kind::NoStats => "no-stats",
            Kind::Record => "record",
            Kind::Tunnel => "tunnel",
        }
    }
}

#[derive(Clone)]
struct Arm {
    kind: Kind,
    load: Option<Load>,
    /// The scenario of a `variant` arm.
    variant: Option<PathBuf>,
}

impl Arm {
    fn plain(kind: Kind, load: Option<Load>) -> Self {
        Arm {
            kind,
            load,
            variant: None,
        }
    }
    fn label(&self) -> String {
        match (&self.variant, self.load) {
            (Some(v), _) => v
                .file_stem()
                .map_or("variant".into(), |s| s.to_string_lossy().to_string()),
            (None, Some(l)) => format!("{}+{}", self.kind.as_str(), l.as_str()),
            (None, None) => self.kind.as_str().into(),
        }
    }
}

/// Paired, interleaved loop benchmark.
#[derive(clap::Parser)]
#[command(name = "loop-bench")]
struct Args {
    /// The scenario (TOML).
    #[arg(long, default_value_os_t = root().join("scenarios/ankle-hip-benchmark.toml"))]
    scenario: PathBuf,
    /// Sampling rates, Hz, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1000")]
    rates: Vec<f64>,
    /// Segments per arm (each arm runs once per segment, in rotated order).
    #[arg(long, default_value_t = 10)]
    segments: usize,
    /// Seconds per segment.
    #[arg(long, default_value_t = 6.0)]
    segment_s: f64,
    /// The arms, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        value_enum,
        default_value = "loop,bare,timer,default"
    )]
    arms: Vec<Kind>,
    /// Loads: adds `loop+<load>` and `bare+<load>` arms with the load running beside them.
    #[arg(long, value_delimiter = ',', value_enum)]
    loads: Vec<Load>,
    /// Other scenarios, each run as an arm named by its file stem and compared with `loop`.
    #[arg(long, value_delimiter = ',')]
    variants: Vec<PathBuf>,
    /// Synthetic busy work per Newton iteration in the `loaded` arms, µs.
    #[arg(long, default_value_t = 400.0)]
    load_us: f64,
    /// Where the segments' run directories and bench.json go.
    #[arg(long, default_value_os_t = root().join("runs/loop-bench"))]
    out: PathBuf,
    /// Every arm with `[realtime] idle_poll = true` (the loop CPU kept awake by a spinning
    /// SCHED_IDLE thread: it busy-waits a CPU; docs/realtime.md).
    #[arg(long)]
    idle_poll: bool,
    /// The stance executable (a release build).
    #[arg(long, default_value_os_t = stance_beside())]
    stance: PathBuf,
}

/// One segment of one arm.
struct Seg {
    miss_pct: f64,
    /// Miss events (runs of consecutive missed ticks; for the timer, stalls) per minute.
    events_per_min: f64,
    p50_us: f64,
    p99_us: f64,
    p999_us: f64,
    solve_p50_us: f64,
    solve_p99_us: f64,
    causes: Value,
    statuses: Value,
    /// Miss events, and how many keep the modal phase of a 10 Hz period (±2 ticks).
    ten_hz: (u64, u64),
    dir: PathBuf,
}

fn main() -> ExitCode {
    let a = <Args as clap::Parser>::parse();
    stance_bench::exit("loop-bench", bench(&a))
}

/// The scenario of an arm: the given one, or with default scheduling, or without the budget.
fn arm_scenario(a: &Args, arm: &Arm) -> Result<PathBuf, String> {
    let kind = arm.kind;
    let from = arm.variant.as_ref().unwrap_or(&a.scenario);
    let mut sc = stance_common::Scenario::load(from).map_err(|e| e.to_string())?;
    sc.realtime.idle_poll |= a.idle_poll;
    let label = arm.label();
    let name = match kind {
        Kind::Default | Kind::DefaultBare => {
            sc.realtime.profile = stance_common::scenario::RtProfile::None;
            sc.realtime.plant = Default::default();
            sc.realtime.estimator = Default::default();
            sc.realtime.controller = Default::default();
            sc.realtime.lock_memory = false;
            sc.realtime.dma_latency_zero = false;
            "default"
        }
        Kind::NoBudget => {
            sc.realtime.budget = false;
            "no-budget"
        }
        Kind::NoStats => {
            sc.realtime.stats_hz = 0.0;
            "no-stats"
        }
        Kind::Variant => label.as_str(),
        Kind::Loaded | Kind::LoadedNoBudget => {
            sc.realtime.budget = kind == Kind::Loaded;
            sc.realtime.synthetic_iteration_load_us = a.load_us;
            if sc.realtime.budget {
                "loaded"
            } else {
                "loaded-no-budget"
            }
        }
        _ => "as-given",
    };
    let p = a.out.join(format!("{name}.toml"));
    let text = toml::to_string_pretty(&sc).map_err(|e| e.to_string())?;
    std::fs::write(&p, text).map_err(|e| format!("{}: {e}", p.display()))?;
    Ok(p)
}

fn run_segment(a: &Args, arm: &Arm, scenario: &Path, rate: f64, dir: &Path) -> Result<Seg, String> {
    let _ = std::fs::remove_dir_all(dir);
    if arm.kind == Kind::Tunnel {
        return tunnel_segment(a, scenario, rate, dir);
    }
    let mut cmd = Command::new(&a.stance);
    let timer = arm.kind == Kind::Timer;
    cmd.arg(if timer { "timer" } else { "run" })
        .arg(scenario)
        .args(["--rate-hz", &rate.to_string()])
        .args(["--duration", &a.segment_s.to_string(), "--out"])
        .arg(dir);
    if matches!(arm.kind, Kind::Bare | Kind::DefaultBare) {
        cmd.arg("--bare");
    }
    if arm.kind == Kind::Record {
        cmd.arg("--record");
    }
    let hog = arm
        .load
        .map(|l| Hog::start(l, &a.out))
        .transpose()
        .map_err(|e| format!("starting the load: {e}"))?;
    let output = cmd
        .output()
        .map_err(|e| format!("{}: {e}", a.stance.display()))?;
    drop(hog);
    if !output.status.success() {
        return Err(format!(
            "{} failed for {}: {}",
            arm.label(),
            dir.display(),
            String::from_utf8_lossy(&output.stderr)
        ));
    }
    let read = |f: &str| -> Result<Value, String> {
        let p = dir.join(f);
        let t = std::fs::read_to_string(&p).map_err(|e| format!("{}: {e}", p.display()))?;
        serde_json::from_str(&t).map_err(|e| format!("{}: {e}", p.display()))
    };
    let us = |v: &Value, q: &str| v[q].as_f64().unwrap_or(f64::NAN) / 1e3;
    let minutes = a.segment_s / 60.0;
    if timer {
        let v = read("timer.json")?;
        let l = &v["lateness_ns"];
        let wakes =
            v["wakes"].as_f64().unwrap_or(0.0) + v["skipped_deadlines"].as_f64().unwrap_or(0.0);
        return Ok(Seg {
            miss_pct: 100.0 * v["late_beyond_period"].as_f64().unwrap_or(f64::NAN) / wakes.max(1.0),
            events_per_min: v["stalls"].as_f64().unwrap_or(f64::NAN) / minutes,
            p50_us: us(l, "p50"),
            p99_us: us(l, "p99"),
            p999_us: us(l, "p99_9"),
            solve_p50_us: f64::NAN,
            solve_p99_us: f64::NAN,
            causes: Value::Null,
            statuses: Value::Null,
            ten_hz: (0, 0),
            dir: dir.to_path_buf(),
        });
    }
    let s = read("summary.json")?;
    let e = &s["latency_ns"]["plant.end_to_end"];
    let solve = &s["latency_ns"]["controller.solve"];
    Ok(Seg {
        miss_pct: 100.0 * s["miss_rate"].as_f64().unwrap_or(f64::NAN),
        events_per_min: s["misses"]["events"].as_f64().unwrap_or(f64::NAN) / minutes,
        p50_us: us(e, "p50"),
        p99_us: us(e, "p99"),
        p999_us: us(e, "p99_9"),
        solve_p50_us: us(solve, "p50"),
        solve_p99_us: us(solve, "p99"),
        causes: s["misses"]["causes"].clone(),
        statuses: s["controller_statuses"].clone(),
        ten_hz: (
            s["misses"]["events"].as_u64().unwrap_or(0),
            s["misses"]["ten_hz_phase"]["events_within_2_ticks"]
                .as_u64()
                .unwrap_or(0),
        ),
        dir: dir.to_path_buf(),
    })
}

/// A segment of the loop split across two domains (`stance_bench::split`), measured as the
/// plant sees it (its own clock: misses and end to end), the solve from host B.
fn tunnel_segment(a: &Args, scenario: &Path, rate: f64, dir: &Path) -> Result<Seg, String> {
    let host_a = stance_bench::split::run(&a.stance, scenario, rate, a.segment_s, dir)?;
    let read = |p: PathBuf| -> Result<Value, String> {
        let t = std::fs::read_to_string(&p).map_err(|e| format!("{}: {e}", p.display()))?;
        serde_json::from_str(&t).map_err(|e| format!("{}: {e}", p.display()))
    };
    let pj = read(host_a.join("plant.json"))?;
    let s = read(dir.join("summary.json"))?;
    let e2e = stance_common::measures::histograms::load(&host_a.join("plant.end_to_end.hdr"))
        .map_err(|e| format!("{}: {e}", host_a.display()))?;
    let q = |x: f64| e2e.value_at_quantile(x) as f64 / 1e3;
    // Miss events: runs of consecutive missed ticks, from the plant's timing table.
    let timing = std::fs::read_to_string(host_a.join("plant.timing.csv")).unwrap_or_default();
    let (mut events, mut prev) = (0u64, false);
    for l in timing.lines().skip(1) {
        let miss = l.rsplit(',').next() == Some("1");
        events += u64::from(miss && !prev);
        prev = miss;
    }
    let solve = &s["latency_ns"]["controller.solve"];
    let ticks = pj["ticks"].as_f64().unwrap_or(f64::NAN);
    Ok(Seg {
        miss_pct: 100.0 * pj["deadline_misses"].as_f64().unwrap_or(f64::NAN) / ticks,
        events_per_min: events as f64 / (a.segment_s / 60.0),
        p50_us: q(0.5),
        p99_us: q(0.99),
        p999_us: q(0.999),
        solve_p50_us: solve["p50"].as_f64().unwrap_or(f64::NAN) / 1e3,
        solve_p99_us: solve["p99"].as_f64().unwrap_or(f64::NAN) / 1e3,
        causes: Value::Null,
        statuses: s["controller_statuses"].clone(),
        ten_hz: (events, 0),
        dir: host_a,
    })
}

/// The segments' histograms of an arm merged (end to end; the timer's lateness).
fn merged(segs: &[Seg], timer: bool) -> Histogram<u64> {
    let mut h =
        Histogram::<u64>::new_with_bounds(1, stance_common::measures::histograms::HIGHEST_NS, 3)
            .expect("valid bounds");
    let f = if timer {
        "timer.lateness.hdr"
    } else {
        "plant.end_to_end.hdr"
    };
    for s in segs {
        if let Ok(x) = stance_common::measures::histograms::load(&s.dir.join(f)) {
            h.add(&x).expect("same bounds");
        }
    }
    h
}

fn save_hdr(h: &Histogram<u64>, p: &Path) -> Result<(), String> {
    use hdrhistogram::serialization::{Serializer, V2Serializer};
    let mut bin = Vec::new();
    V2Serializer::new()
        .serialize(h, &mut bin)
        .map_err(|e| format!("{e:?}"))?;
    std::fs::write(p, bin).map_err(|e| format!("{}: {e}", p.display()))
}

/// The counts of `field` (miss causes, controller statuses) summed over segments.
fn sum_counts(segs: &[Seg], field: fn(&Seg) -> &Value) -> Value {
    let mut m = serde_json::Map::new();
    for s in segs {
        for (k, v) in field(s).as_object().into_iter().flatten() {
            let n = m.get(k).and_then(Value::as_u64).unwrap_or(0) + v.as_u64().unwrap_or(0);
            m.insert(k.clone(), json!(n));
        }
    }
    Value::Object(m)
}

fn bench(a: &Args) -> Result<(), String> {
    if !a.stance.exists() {
        return Err(format!(
            "{} not found: build it first with `cargo build --release -p stance`",
            a.stance.display()
        ));
    }
    std::fs::create_dir_all(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
    let mut arms: Vec<Arm> = a
        .arms
        .iter()
        .filter(|k| **k != Kind::Variant)
        .map(|&kind| Arm::plain(kind, None))
        .collect();
    for v in &a.variants {
        arms.push(Arm {
            kind: Kind::Variant,
            load: None,
            variant: Some(v.clone()),
        });
    }
    for &l in &a.loads {
        for kind in [Kind::Loop, Kind::Bare] {
            arms.push(Arm::plain(kind, Some(l)));
        }
    }
    let scenarios: Vec<PathBuf> = arms
        .iter()
        .map(|arm| arm_scenario(a, arm))
        .collect::<Result<_, _>>()?;
    let labels: Vec<String> = arms.iter().map(Arm::label).collect();
    println!(
        "loop benchmark: {}, arms {} interleaved in {} segments of {} s per rate",
        a.scenario.display(),
        labels.join(", "),
        a.segments,
        a.segment_s
    );
    let mut report = Vec::new();
    for &rate in &a.rates {
        let mut segs: Vec<Vec<Seg>> = arms.iter().map(|_| Vec::new()).collect();
        for s in 0..a.segments {
            for i in rotation(arms.len(), s) {
                let dir = a.out.join(format!("{rate}/{}/s{s}", labels[i]));
                eprint!(
                    "\r{rate} Hz: segment {} of {}, {:<16}",
                    s + 1,
                    a.segments,
                    labels[i]
                );
                segs[i].push(run_segment(a, &arms[i], &scenarios[i], rate, &dir)?);
            }
        }
        eprintln!();
        report.push(summarise(a, rate, &arms, &labels, &segs)?);
    }
    let path = a.out.join("bench.json");
    let v = json!({"scenario": a.scenario, "segments": a.segments, "segment_s": a.segment_s, "rates": report});
    std::fs::write(&path, serde_json::to_string_pretty(&v).expect("plain data"))
        .map_err(|e| format!("{}: {e}", path.display()))?;
    println!(
        "\n{} (draw it: stance report {})",
        path.display(),
        a.out.display()
    );
    Ok(())
}

/// The median of the segments' values ([`stance_common::measures::analysis::median`]; NaN for none).
fn med(mut v: Vec<f64>) -> f64 {
    stance_common::measures::analysis::median(&mut v).unwrap_or(f64::NAN)
}

fn col(segs: &[Seg], f: fn(&Seg) -> f64) -> Vec<f64> {
    segs.iter().map(f).collect()
}

fn summarise(
    a: &Args,
    rate: f64,
    arms: &[Arm],
    labels: &[String],
    segs: &[Vec<Seg>],
) -> Result<Value, String> {
    println!("\n── {rate} Hz ──");
    println!(
        "{:<14} | {:>8} {:>8} | {:>9} | {:>8} {:>8} {:>8} | {:>8} {:>8}",
        "arm", "miss %", "(max)", "events/min", "p50 µs", "p99", "p99.9", "solve p50", "p99"
    );
    let mut arms_json = serde_json::Map::new();
    let mut hists = Vec::new();
    for (i, arm) in arms.iter().enumerate() {
        let (h, v) = arm_summary(a, rate, arm, &labels[i], &segs[i])?;
        arms_json.insert(labels[i].clone(), v);
        hists.push(h);
    }
    println!(
        "(miss %: mean over segments; p50/p99/p99.9: merged histograms — end to end, t_sample to the torque's arrival; the timer's wake-up lateness)"
    );
    let find =
        |kind: Kind, load: Option<Load>| arms.iter().position(|x| x.kind == kind && x.load == load);
    let pairs = paired(a, arms, labels, segs);
    let (lp, bare) = (find(Kind::Loop, None), find(Kind::Bare, None));
    let causes = notes(a, rate, arms, labels, segs);
    let targets = match (lp, bare) {
        (Some(l), Some(b)) => targets(&segs[l], &segs[b], &hists[l], &hists[b]),
        _ => Value::Null,
    };
    let beyond_host = match (lp, find(Kind::Timer, None)) {
        (Some(l), Some(t)) => beyond_host(&segs[l], &segs[t]),
        _ => Value::Null,
    };
    Ok(
        json!({"rate_hz": rate, "arms": arms_json, "paired": pairs, "loop_causes": causes, "targets": targets, "beyond_host": beyond_host}),
    )
}

/// One arm's line of the table, its merged histogram (saved beside the summary) and its JSON.
fn arm_summary(
    a: &Args,
    rate: f64,
    arm: &Arm,
    label: &str,
    s: &[Seg],
) -> Result<(Histogram<u64>, Value), String> {
    let timer = arm.kind == Kind::Timer;
    let h = merged(s, timer);
    let hp = a.out.join(format!("{rate}-{label}.hdr"));
    save_hdr(&h, &hp)?;
    let q = |x: f64| h.value_at_quantile(x) as f64 / 1e3;
    let miss = Interval::of(&col(s, |x| x.miss_pct));
    let max = col(s, |x| x.miss_pct).into_iter().fold(0.0, f64::max);
    let ev = Interval::of(&col(s, |x| x.events_per_min));
    let solve50 = col(s, |x| x.solve_p50_us);
    let solve99 = col(s, |x| x.solve_p99_us);
    println!(
        "{:<14} | {:>8.3} {:>8.3} | {:>9.1} | {:>8.1} {:>8.1} {:>8.1} | {:>8.1} {:>8.1}",
        label,
        miss.mean,
        max,
        ev.mean,
        q(0.5),
        q(0.99),
        q(0.999),
        med(solve50.clone()),
        med(solve99.clone())
    );
    let v = json!({
        "histogram": hp.file_name().map(|f| f.to_string_lossy().to_string()),
        "what": if timer { "timer wake-up lateness" } else { "end to end" },
        "miss_pct": col(s, |x| x.miss_pct), "events_per_min": col(s, |x| x.events_per_min),
        "p50_us": col(s, |x| x.p50_us), "p99_us": col(s, |x| x.p99_us), "p999_us": col(s, |x| x.p999_us),
        "merged_us": {"p50": q(0.5), "p99": q(0.99), "p99_9": q(0.999), "max": h.max() as f64 / 1e3},
        "solve_p50_us": med(solve50), "solve_p99_us": med(solve99),
        "causes": sum_counts(s, |x| &x.causes),
        "statuses": sum_counts(s, |x| &x.statuses),
        "ten_hz_phase": {
            "events": s.iter().map(|x| x.ten_hz.0).sum::<u64>(),
            "within_2_ticks_of_modal_phase": s.iter().map(|x| x.ten_hz.1).sum::<u64>(),
        },
    });
    Ok((h, v))
}

/// The paired differences between the arms that answer a question, printed and as JSON.
fn paired(a: &Args, arms: &[Arm], labels: &[String], segs: &[Vec<Seg>]) -> Vec<Value> {
    let find =
        |kind: Kind, load: Option<Load>| arms.iter().position(|x| x.kind == kind && x.load == load);
    let mut pairs = Vec::new();
    let mut pair = |x: usize, y: usize| {
        let (sx, sy) = (&segs[x], &segs[y]);
        let d = |f: fn(&Seg) -> f64| Interval::paired(&col(sx, f), &col(sy, f));
        let (m, e, p50, p99) = (
            d(|s| s.miss_pct),
            d(|s| s.events_per_min),
            d(|s| s.p50_us),
            d(|s| s.p99_us),
        );
        println!(
            "{:>14} − {:<14} miss {m} pp, events {e} /min, p50 {p50} µs, p99 {p99} µs",
            labels[x], labels[y]
        );
        let iv = |i: Interval| json!({"mean": i.mean, "lo": i.lo, "hi": i.hi, "n": i.n});
        pairs.push(json!({"a": labels[x], "b": labels[y], "miss_pp": iv(m), "events_per_min": iv(e), "p50_us": iv(p50), "p99_us": iv(p99)}));
    };
    println!("paired differences, mean [95 % interval] over segments:");
    let (lp, bare) = (find(Kind::Loop, None), find(Kind::Bare, None));
    for (x, y) in [
        (lp, bare),
        (find(Kind::Default, None), lp),
        (find(Kind::Default, None), find(Kind::DefaultBare, None)),
        (find(Kind::NoBudget, None), lp),
        (lp, find(Kind::NoStats, None)),
        (find(Kind::Record, None), lp),
        (find(Kind::Tunnel, None), lp),
        (find(Kind::LoadedNoBudget, None), find(Kind::Loaded, None)),
        (bare, find(Kind::Timer, None)),
        // The misses beyond the host's own: what the lone timer misses, the host misses.
        (lp, find(Kind::Timer, None)),
    ] {
        if let (Some(x), Some(y)) = (x, y) {
            pair(x, y);
        }
    }
    for (i, arm) in arms.iter().enumerate() {
        if let (Kind::Variant, Some(l)) = (arm.kind, lp) {
            pair(i, l);
        }
    }
    for &l in &a.loads {
        for (x, y) in [
            (find(Kind::Loop, Some(l)), find(Kind::Bare, Some(l))),
            (find(Kind::Loop, Some(l)), lp),
        ] {
            if let (Some(x), Some(y)) = (x, y) {
                pair(x, y);
            }
        }
    }
    pairs
}

/// The lines after the table: the 10 Hz phase of the miss events, the miss causes, the
/// loaded arms' statuses; the loop arm's causes, for the JSON.
fn notes(a: &Args, rate: f64, arms: &[Arm], labels: &[String], segs: &[Vec<Seg>]) -> Option<Value> {
    let find =
        |kind: Kind, load: Option<Load>| arms.iter().position(|x| x.kind == kind && x.load == load);
    let (lp, bare) = (find(Kind::Loop, None), find(Kind::Bare, None));
    for i in [lp, bare].into_iter().flatten() {
        let (ev, near) = segs[i]
            .iter()
            .fold((0, 0), |(a, b), x| (a + x.ten_hz.0, b + x.ten_hz.1));
        let period = (rate / 10.0).round().max(1.0);
        println!(
            "{}: {near} of {ev} miss events within ±2 ticks of their segment's modal phase of a 10 Hz period ({} ticks; evenly spread events give {:.0} %)",
            labels[i],
            period,
            100.0 * 5.0f64.min(period) / period
        );
    }
    let causes = lp.map(|i| sum_counts(&segs[i], |x| &x.causes));
    if let Some(c) = &causes {
        println!("loop miss causes (ticks): {}", describe(c));
    }
    if let Some(b) = bare {
        println!(
            "bare miss causes (ticks): {}",
            describe(&sum_counts(&segs[b], |x| &x.causes))
        );
    }
    for k in [Kind::Loaded, Kind::LoadedNoBudget] {
        if let Some(i) = find(k, None) {
            println!(
                "{} ({} µs per Newton iteration) controller statuses: {}",
                labels[i],
                a.load_us,
                describe(&sum_counts(&segs[i], |x| &x.statuses))
            );
        }
    }
    causes
}

fn describe(c: &Value) -> String {
    let mut v: Vec<(String, u64)> = c
        .as_object()
        .into_iter()
        .flatten()
        .filter_map(|(k, v)| v.as_u64().filter(|n| *n > 0).map(|n| (k.clone(), n)))
        .collect();
    v.sort_by_key(|(_, n)| std::cmp::Reverse(*n));
    if v.is_empty() {
        return "none".into();
    }
    v.iter()
        .map(|(k, n)| format!("{k} {n}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// The loop's misses beyond the host's own: loop − the lone timer (the timer's share of late
/// wake-ups is what this host misses with no loop at all), printed and returned.
fn beyond_host(l: &[Seg], t: &[Seg]) -> Value {
    let m = Interval::paired(&col(l, |s| s.miss_pct), &col(t, |s| s.miss_pct));
    let (loop_pct, timer_pct) = (med(col(l, |s| s.miss_pct)), med(col(t, |s| s.miss_pct)));
    println!(
        "misses beyond the host's own: loop − timer {m} pp (medians: loop {loop_pct:.3} %, the lone timer {timer_pct:.3} %)"
    );
    json!({"loop_minus_timer_pp": {"mean": m.mean, "lo": m.lo, "hi": m.hi, "n": m.n},
           "loop_median_pct": loop_pct, "timer_median_pct": timer_pct})
}

/// The issue's targets for loop against bare, printed and returned.
fn targets(l: &[Seg], b: &[Seg], hl: &Histogram<u64>, hb: &Histogram<u64>) -> Value {
    let m = Interval::paired(&col(l, |s| s.miss_pct), &col(b, |s| s.miss_pct));
    let q = |h: &Histogram<u64>, x: f64| h.value_at_quantile(x) as f64 / 1e3;
    let (s50, s99) = (
        med(col(l, |s| s.solve_p50_us)),
        med(col(l, |s| s.solve_p99_us)),
    );
    let miss_ok = m.mean <= 0.05 && m.hi <= 0.1;
    let p99_bound = 1.2 * (q(hb, 0.99) + s99);
    let p50_bound = q(hb, 0.5) + s50 + 10.0;
    let (p99_ok, p50_ok) = (q(hl, 0.99) <= p99_bound, q(hl, 0.5) <= p50_bound);
    let yes = |b: bool| if b { "met" } else { "NOT met" };
    println!(
        "targets: loop − bare ≤ 0.05 pp (upper end ≤ 0.1): {m} → {}; loop p99 {:.1} ≤ 1.2 × (bare p99 + solve p99) = {p99_bound:.1} µs → {}; loop p50 {:.1} ≤ bare p50 + solve p50 + 10 = {p50_bound:.1} µs → {}",
        yes(miss_ok),
        q(hl, 0.99),
        yes(p99_ok),
        q(hl, 0.5),
        yes(p50_ok)
    );
    json!({"miss_pp": {"mean": m.mean, "lo": m.lo, "hi": m.hi, "met": miss_ok},
           "p99": {"loop_us": q(hl, 0.99), "bound_us": p99_bound, "met": p99_ok},
           "p50": {"loop_us": q(hl, 0.5), "bound_us": p50_bound, "met": p50_ok}})
}
