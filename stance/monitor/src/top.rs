//! `stance top`: every running loop on the machine (or one `--instance`), per process its
//! rate, misses, hop percentiles over the last window, solver statuses and restarts, from the
//! stats each stance process publishes (`stance_common::wire::stats`), with a sparkline of its main
//! hop's p99 over the last minute. A process that publishes no stats (a program of the user's)
//! gets a row of what its neighbours see of it: its rate as the next process receives its
//! samples, and, for a plant, the misses the estimator reads from the measurements.
//! `--once --json` prints one look (after two stats windows) for scripts.

use super::discover::{self, Process};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use serde_json::{Value, json};
use stance_common::wire::role::Role;
use stance_common::wire::services::{self, NodeHandle, PubSub};
use stance_common::wire::stats::{Stats, UNKNOWN};
use stance_controller::Status;
use stance_loop::core::Failure;
use std::collections::{BTreeMap, VecDeque};
use std::time::{Duration, Instant};

/// Points of each sparkline (one per refresh).
const HISTORY: usize = 120;
/// Stats older than this are not shown (the process stopped publishing).
const STALE: Duration = Duration::from_secs(3);

/// One process's row.
#[derive(Clone, Debug)]
pub struct Row {
    /// `plant`, `estimator`, `controller`.
    pub role: &'static str,
    /// The live process in that role, if any.
    pub process: Option<Process>,
    /// Its latest stats, if it publishes them.
    pub stats: Option<Stats>,
    /// Rate, Hz: its own, or as its consumer receives its samples.
    pub rate_hz: Option<f64>,
    /// Misses and miss events: its own, or (a plant) as the estimator reads them.
    pub misses: Option<(u64, u64)>,
}

/// One instance's view.
#[derive(Clone, Debug)]
pub struct InstanceView {
    /// The instance name.
    pub instance: String,
    /// Plant, estimator, controller.
    pub rows: Vec<Row>,
    /// Other live nodes on its services (recorders, probes, monitors).
    pub others: Vec<Process>,
}

type StatsSub = (Subscriber<ipc::Service, Stats, ()>, PubSub<Stats>);

/// The monitor: a node, a stats subscriber per instance, the latest sample per process.
pub struct Monitor {
    node: NodeHandle,
    subs: BTreeMap<String, StatsSub>,
    latest: BTreeMap<(String, u32), (Stats, Instant)>,
    history: BTreeMap<(String, &'static str), VecDeque<u64>>,
}

impl Monitor {
    /// A monitor with its own node.
    pub fn new() -> Result<Self, Failure> {
        let node = services::node("monitor", &format!("top{}", std::process::id()))?;
        Ok(Monitor {
            node,
            subs: BTreeMap::new(),
            latest: BTreeMap::new(),
            history: BTreeMap::new(),
        })
    }

    /// Finds the instances, takes every stats sample that arrived, and returns the views.
    pub fn look(&mut self, only: Option<&str>) -> Result<Vec<InstanceView>, Failure> {
        let found = discover::instances();
        let now = Instant::now();
        let mut views = Vec::new();
        for (instance, procs) in found {
            if only.is_some_and(|o| o != instance) {
                continue;
            }
            if !self.subs.contains_key(&instance) {
                let (ps, _ev) = services::open::<Stats>(&self.node, &instance)?;
                let sub = ps.subscriber_builder().create().map_err(|e| {
                    Failure::runtime(format!("subscribe to stance/{instance}/stats: {e:?}"))
                })?;
                self.subs.insert(instance.clone(), (sub, ps));
            }
            let (sub, _) = &self.subs[&instance];
            while let Ok(Some(s)) = sub.receive() {
                let s = *s.payload();
                self.latest.insert((instance.clone(), s.pid), (s, now));
            }
            views.push(self.view(&instance, procs, now));
        }
        Ok(views)
    }

    fn view(&mut self, instance: &str, procs: Vec<Process>, now: Instant) -> InstanceView {
        let fresh = |pid: u32| {
            self.latest
                .get(&(instance.to_string(), pid))
                .filter(|(_, at)| now.duration_since(*at) < STALE)
                .map(|(s, _)| *s)
        };
        let mut rows: Vec<Row> = Role::ALL
            .iter()
            .map(|r| {
                let role = r.as_str();
                // A stance process of the role first (a restarted one: the newest incarnation).
                let mut cands: Vec<&Process> =
                    procs.iter().filter(|p| p.role == Some(*r)).collect();
                cands.sort_by_key(|p| {
                    (
                        p.named,
                        fresh(p.pid).map_or(0, |s| s.incarnation as i64 + 1),
                    )
                });
                let process = cands.last().map(|p| (*p).clone());
                let stats = process.as_ref().and_then(|p| fresh(p.pid));
                Row {
                    role,
                    rate_hz: stats.map(|s| s.rate_hz()),
                    misses: stats
                        .filter(|s| s.misses != UNKNOWN)
                        .map(|s| (s.misses, s.miss_events)),
                    process,
                    stats,
                }
            })
            .collect();
        // What the neighbours see of a process without stats.
        let seen_by = |rows: &[Row], consumer: usize, hop: &str| {
            rows[consumer].stats.and_then(|s| {
                s.hops()
                    .iter()
                    .find(|h| h.name() == hop)
                    .filter(|_| s.window_ns > 0)
                    .map(|h| h.count as f64 * 1e9 / s.window_ns as f64)
            })
        };
        for (i, consumer, hop) in [
            (0, 1, "measurement_hop"),
            (1, 2, "estimate_hop"),
            (2, 0, "torque_hop"),
        ] {
            if rows[i].stats.is_none() && rows[i].process.is_some() {
                rows[i].rate_hz = seen_by(&rows, consumer, hop);
            }
        }
        if rows[0].stats.is_none()
            && let Some(s) = rows[1].stats
            && s.misses != UNKNOWN
        {
            rows[0].misses = Some((s.misses, s.miss_events));
        }
        for r in &rows {
            let h = self
                .history
                .entry((instance.to_string(), r.role))
                .or_default();
            if h.len() == HISTORY {
                h.pop_front();
            }
            let main = r.stats.and_then(|s| s.hops().first().map(|h| h.p99_ns));
            h.push_back(main.unwrap_or(0));
        }
        let others = procs.into_iter().filter(|p| p.role.is_none()).collect();
        InstanceView {
            instance: instance.to_string(),
            rows,
            others,
        }
    }

    /// The sparkline points of `role` on `instance` (main hop p99, ns).
    pub fn history(&self, instance: &str, role: &'static str) -> Vec<u64> {
        self.history
            .get(&(instance.to_string(), role))
            .map(|h| h.iter().copied().collect())
            .unwrap_or_default()
    }
}

fn status_counts(s: &Stats) -> Value {
    let mut m = serde_json::Map::new();
    for (i, st) in Status::ALL.iter().enumerate() {
        if s.statuses[i] > 0 {
            m.insert(st.as_str().into(), json!(s.statuses[i]));
        }
    }
    Value::Object(m)
}

/// A view as JSON (`--once --json`); times in µs.
pub fn to_json(views: &[InstanceView]) -> Value {
    let us = |ns: u64| ns as f64 / 1e3;
    let inst: Vec<Value> = views
        .iter()
        .map(|v| {
            let rows: Vec<Value> = v
                .rows
                .iter()
                .map(|r| {
                    let mut o = json!({
                        "role": r.role,
                        "pid": r.process.as_ref().map(|p| p.pid),
                        "node": r.process.as_ref().map(|p| p.node.clone()),
                        "source": match (&r.process, &r.stats) {
                            (None, _) => "absent",
                            (Some(_), Some(_)) => "stats",
                            (Some(_), None) => "neighbours",
                        },
                        "rate_hz": r.rate_hz,
                        "misses": r.misses.map(|m| m.0),
                        "miss_events": r.misses.map(|m| m.1),
                    });
                    if let Some(s) = &r.stats {
                        let hops: serde_json::Map<String, Value> = s
                            .hops()
                            .iter()
                            .map(|h| {
                                (
                                    h.name().to_string(),
                                    json!({"count": h.count, "p50_us": us(h.p50_ns), "p99_us": us(h.p99_ns), "max_us": us(h.max_ns)}),
                                )
                            })
                            .collect();
                        o["samples"] = json!(s.samples);
                        o["rejected"] = json!(s.rejected);
                        o["restarts"] = json!(s.incarnation);
                        o["hops"] = Value::Object(hops);
                        if s.role() == Some(Role::Controller) {
                            o["statuses"] = status_counts(s);
                            o["iterations"] =
                                json!({"p50": s.iterations_p50, "max": s.iterations_max});
                        }
                    }
                    o
                })
                .collect();
            let others: Vec<Value> = v
                .others
                .iter()
                .map(|p| json!({"node": p.node, "pid": p.pid, "channels": p.channels}))
                .collect();
            json!({"instance": v.instance, "processes": rows, "others": others})
        })
        .collect();
    json!({ "instances": inst })
}

/// `stance top --once`: one look after two stats windows (1.2 s at the default 2 Hz).
pub fn once(instance: Option<&str>, json_out: bool) -> Result<(), Failure> {
    let mut m = Monitor::new()?;
    let t0 = Instant::now();
    let mut views = m.look(instance)?;
    while t0.elapsed() < Duration::from_millis(1200) {
        std::thread::sleep(Duration::from_millis(100));
        views = m.look(instance)?;
    }
    if json_out {
        println!(
            "{}",
            serde_json::to_string_pretty(&to_json(&views)).expect("JSON")
        );
    } else {
        for v in &views {
            for line in text_lines(v) {
                println!("{line}");
            }
        }
        if views.is_empty() {
            println!("no running stance loop{}", describe_only(instance));
        }
    }
    Ok(())
}

fn describe_only(instance: Option<&str>) -> String {
    instance.map_or(String::new(), |i| format!(" with instance `{i}`"))
}

/// The table's columns.
pub const COLUMNS: [&str; 10] = [
    "process",
    "pid",
    "rate Hz",
    "misses",
    "events",
    "main hop",
    "p50 µs",
    "p99 µs",
    "max µs",
    "solver / notes",
];

/// A row's cells.
pub fn cells(r: &Row) -> [String; 10] {
    let dash = || "—".to_string();
    let main = r.stats.and_then(|s| s.hops().first().copied());
    let us = |v: u64| format!("{:.1}", v as f64 / 1e3);
    let notes = match (&r.process, &r.stats) {
        (None, _) => "not running".to_string(),
        (Some(p), None) => format!("no stats (node `{}`): seen by its neighbours", p.node),
        (Some(_), Some(s)) => {
            let mut n = Vec::new();
            if s.role() == Some(Role::Controller) {
                let st: Vec<String> = Status::ALL
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| s.statuses[*i] > 0)
                    .map(|(i, st)| format!("{} {}", st.as_str(), s.statuses[i]))
                    .collect();
                n.push(st.join(", "));
                n.push(format!(
                    "iter p50 {} max {}",
                    s.iterations_p50, s.iterations_max
                ));
            }
            if s.rejected > 0 {
                n.push(format!("rejected {}", s.rejected));
            }
            if s.incarnation > 0 {
                n.push(format!("restart {}", s.incarnation));
            }
            n.join("; ")
        }
    };
    [
        r.role.to_string(),
        r.process.as_ref().map_or_else(dash, |p| p.pid.to_string()),
        r.rate_hz.map_or_else(dash, |v| format!("{v:.1}")),
        r.misses.map_or_else(dash, |m| m.0.to_string()),
        r.misses.map_or_else(dash, |m| m.1.to_string()),
        main.map_or_else(dash, |h| h.name().to_string()),
        main.map_or_else(dash, |h| us(h.p50_ns)),
        main.map_or_else(dash, |h| us(h.p99_ns)),
        main.map_or_else(dash, |h| us(h.max_ns)),
        notes,
    ]
}

/// The view as plain text lines (`--once` without `--json`).
pub fn text_lines(v: &InstanceView) -> Vec<String> {
    let mut lines = vec![format!("instance {}", v.instance)];
    lines.push(COLUMNS.join(" | "));
    for r in &v.rows {
        lines.push(cells(r).join(" | "));
    }
    for p in &v.others {
        lines.push(format!("  also attached: `{}` (pid {})", p.node, p.pid));
    }
    lines
}
