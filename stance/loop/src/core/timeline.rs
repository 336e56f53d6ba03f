//! Why each deadline miss happened, from the per-hop time stamps every process records
//! (`<role>.timing.csv`, see [`crate::core::records::PLANT_TIMING`]) and the launcher's
//! sentinel (`sentinel.stalls.csv`).
//!
//! Tick `k` is a miss when the torque answering tick `j = k − 1` was not at the plant by
//! `t_k = t_j + δ`. The chain of `j` is seven stages, each a difference of two stamps:
//!
//! | cause | stage |
//! | --- | --- |
//! | `plant_late` | `t_j` to the measurement's publish (the plant's wake-up lateness and step) |
//! | `measurement_hop` | plant publish to estimator receive |
//! | `estimator_compute` | estimator receive to the estimate's publish |
//! | `estimate_hop` | estimator publish to controller receive |
//! | `solve` | controller receive to the torque's publish |
//! | `torque_hop` | the torque was published by `t_k` but not taken by the plant in time |
//! | `host_stall` | the sentinel (a lone timer thread on the plant's CPU at its priority) woke more than its stall threshold late in `[t_j − δ, t_k]` |
//!
//! A miss goes to `host_stall` when the sentinel saw one in its window. Otherwise, when the
//! estimator never answered the measurement (it woke so late that it took a newer one with it),
//! to `measurement_hop`; when the controller never answered the estimate, to `estimate_hop`;
//! otherwise to the longest stage that alone outlasts the period, or, where none does, to the
//! stage whose duration exceeds its median over the run's complete chains by the most. A wait in the estimate hop behind a controller still solving an earlier estimate
//! is that solve's (`solve`). Misses are also grouped into
//! **events** (runs of consecutive missed ticks), each attributed to the cause of its first tick.

use serde_json::{Value, json};
use stance_common::measures::table::Table;
use std::collections::BTreeMap;
use std::path::Path;

/// The causes, in chain order (the keys of `misses.causes` in `summary.json`).
pub const CAUSES: [&str; 7] = [
    "host_stall",
    "plant_late",
    "measurement_hop",
    "estimator_compute",
    "estimate_hop",
    "solve",
    "torque_hop",
];

/// One tick's chain: stamps in ns after `t_sample` of the tick (NaN where a stage did not
/// happen or was not recorded).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Chain {
    /// The plant published the measurement.
    pub measurement_publish: f64,
    /// The estimator received it (NaN: never taken).
    pub measurement_receive: f64,
    /// The estimator published its answer (NaN: not answered).
    pub estimate_publish: f64,
    /// The controller received the estimate.
    pub estimate_receive: f64,
    /// The controller published the torque (NaN: skipped).
    pub torque_publish: f64,
    /// The controller was still solving an earlier estimate when this one was published (its
    /// wait in the estimate hop is that solve's).
    pub controller_busy: bool,
}

impl Chain {
    /// The five timed stages (plant, measurement hop, estimator, estimate hop, solve), ns.
    fn stages(&self) -> [f64; 5] {
        [
            self.measurement_publish,
            self.measurement_receive - self.measurement_publish,
            self.estimate_publish - self.measurement_receive,
            self.estimate_receive - self.estimate_publish,
            self.torque_publish - self.estimate_receive,
        ]
    }
}

/// The cause of a miss of the answer to a tick with chain `c` (index into [`CAUSES`]).
/// `medians` are the stages' medians over the run; `stalled` says the sentinel stalled in the
/// tick's window; `period_ns` is δ.
pub fn cause(c: &Chain, medians: &[f64; 5], stalled: bool, period_ns: f64) -> usize {
    if stalled {
        return 0;
    }
    let st = c.stages();
    let stage = if c.measurement_receive.is_nan() || c.estimate_publish.is_nan() {
        // Never taken, or taken together with a newer one and not answered: the estimator
        // woke late.
        1
    } else if c.estimate_receive.is_nan() || c.torque_publish.is_nan() {
        // The same at the controller.
        3
    } else if c.torque_publish <= period_ns {
        return 6;
    } else if let Some(i) = longest_over(&st, period_ns) {
        // A stage longer than the period by itself misses with every other stage at zero: it
        // is the cause, whatever its median (a solve that always outlasts the period has a
        // median above it, and a stage a little over its own small median must not take the
        // blame).
        i
    } else {
        let mut best = (0usize, f64::NEG_INFINITY);
        for (i, (v, m)) in st.iter().zip(medians).enumerate() {
            if v - m > best.1 {
                best = (i, v - m);
            }
        }
        best.0
    };
    // An estimate that waited for a busy controller waited for a solve.
    if stage == 3 && c.controller_busy {
        return 5;
    }
    1 + stage
}

/// The longest of the stages that alone exceed `period_ns`, if any.
fn longest_over(stages: &[f64; 5], period_ns: f64) -> Option<usize> {
    (0..stages.len())
        .filter(|&i| stages[i] > period_ns)
        .max_by(|&a, &b| stages[a].total_cmp(&stages[b]))
}

/// [`stance_common::measures::analysis::median`], 0 where a stage has no samples.
fn median(mut v: Vec<f64>) -> f64 {
    stance_common::measures::analysis::median(&mut v).unwrap_or(0.0)
}

/// The tables a run directory's timeline is read from.
pub struct Timeline {
    /// `plant.timing.csv`.
    pub plant: Table,
    /// `estimator.timing.csv` (absent with an external estimator).
    pub estimator: Option<Table>,
    /// `controller.timing.csv`.
    pub controller: Option<Table>,
    /// Sentinel stall deadlines, CLOCK_MONOTONIC ns.
    pub stalls: Vec<u64>,
    /// `t_0` of the plant's schedule, CLOCK_MONOTONIC ns, and δ.
    pub t0_ns: u64,
    /// The sampling interval, ns.
    pub period_ns: u64,
}

impl Timeline {
    /// Reads a run directory; `None` when it has no plant timeline or no schedule (lockstep,
    /// an external plant, a run from before time stamps were recorded).
    pub fn read(dir: &Path) -> Option<Self> {
        let plant = Table::read_csv(&dir.join("plant.timing.csv")).ok()?;
        let stats: Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("plant.json")).ok()?).ok()?;
        let t0_ns = stats["t0_ns"].as_u64()?;
        let period_ns = stats["dt_ns"].as_u64()?;
        let read = |n: &str| Table::read_csv(&dir.join(format!("{n}.timing.csv"))).ok();
        let stalls = Table::read_csv(&dir.join("sentinel.stalls.csv"))
            .map(|t| t.values(0).map(|v| v as u64).collect())
            .unwrap_or_default();
        Some(Timeline {
            plant,
            estimator: read("estimator"),
            controller: read("controller"),
            stalls,
            t0_ns,
            period_ns,
        })
    }

    /// Each tick's chain of stamps, by tick, from the three timelines.
    fn chains(&self) -> BTreeMap<u64, Chain> {
        let by_k = |t: &Option<Table>| -> BTreeMap<u64, Vec<f64>> {
            t.iter()
                .flat_map(|t| (0..t.rows()).map(move |i| t.row(i).to_vec()))
                .map(|r| (r[0] as u64, r))
                .collect()
        };
        let (est, ctl) = (by_k(&self.estimator), by_k(&self.controller));
        let p = &self.plant;
        let (ck, cpub) = (
            p.column("k").unwrap_or(0),
            p.column("measurement_publish_ns").unwrap_or(2),
        );
        let mut chains = BTreeMap::new();
        let abs = |k: u64, rel: f64| (self.t0_ns + k * self.period_ns) as f64 + rel;
        let mut busy_until = f64::NEG_INFINITY;
        for i in 0..p.rows() {
            let r = p.row(i);
            let k = r[ck] as u64;
            let e = est.get(&k);
            let c = ctl.get(&k);
            let nan = f64::NAN;
            let estimate_publish = e.map_or(nan, |e| e[3]);
            let torque_publish = c.map_or(nan, |c| c[3]);
            chains.insert(
                k,
                Chain {
                    measurement_publish: r[cpub],
                    measurement_receive: e.map_or(nan, |e| e[2]),
                    estimate_publish,
                    estimate_receive: c.map_or(nan, |c| c[2]),
                    torque_publish,
                    controller_busy: busy_until > abs(k, estimate_publish),
                },
            );
            if torque_publish.is_finite() {
                busy_until = busy_until.max(abs(k, torque_publish));
            }
        }
        chains
    }

    /// Every missed tick's cause, and the events: `misses` of `summary.json`.
    pub fn attribute(&self) -> Value {
        let chains = self.chains();
        let p = &self.plant;
        let (ck, cmiss) = (
            p.column("k").unwrap_or(0),
            p.column("deadline_miss").unwrap_or(4),
        );
        let mut cols: [Vec<f64>; 5] = Default::default();
        for c in chains.values() {
            let st = c.stages();
            if st.iter().all(|v| v.is_finite()) {
                for (i, v) in st.iter().enumerate() {
                    cols[i].push(*v);
                }
            }
        }
        let medians = cols.map(median);
        let dt = self.period_ns;
        let stalled = |j: u64| {
            let t = self.t0_ns + j * dt;
            let (a, b) = (t.saturating_sub(dt), t + dt);
            let i = self.stalls.partition_point(|s| *s < a);
            self.stalls.get(i).is_some_and(|s| *s <= b)
        };
        let mut ticks = [0u64; 7];
        let mut events = [0u64; 7];
        let (mut n_events, mut prev_missed, mut missed) = (0u64, false, 0u64);
        let mut phases: BTreeMap<u64, u64> = BTreeMap::new();
        let ten_hz = (100_000_000 / dt.max(1)).max(1);
        for i in 0..p.rows() {
            let r = p.row(i);
            let (k, miss) = (r[ck] as u64, r[cmiss] > 0.5);
            if miss && k > 0 {
                let j = k - 1;
                let ch = chains.get(&j).copied().unwrap_or(Chain {
                    measurement_publish: f64::NAN,
                    measurement_receive: f64::NAN,
                    estimate_publish: f64::NAN,
                    estimate_receive: f64::NAN,
                    torque_publish: f64::NAN,
                    controller_busy: false,
                });
                let c = cause(&ch, &medians, stalled(j), dt as f64);
                ticks[c] += 1;
                missed += 1;
                if !prev_missed {
                    events[c] += 1;
                    n_events += 1;
                    *phases.entry(k % ten_hz).or_default() += 1;
                }
            }
            prev_missed = miss;
        }
        let named = |a: &[u64; 7]| -> Value {
            CAUSES
                .iter()
                .zip(a)
                .map(|(n, v)| ((*n).to_string(), json!(v)))
                .collect::<serde_json::Map<_, _>>()
                .into()
        };
        let (modal, near) = modal_phase(&phases, ten_hz);
        json!({
            "missed_ticks": missed,
            "events": n_events,
            "causes": named(&ticks),
            "event_causes": named(&events),
            "stage_medians_ns": {
                "plant_late": medians[0], "measurement_hop": medians[1],
                "estimator_compute": medians[2], "estimate_hop": medians[3], "solve": medians[4],
            },
            "sentinel_stalls": self.stalls.len(),
            "ten_hz_phase": {"period_ticks": ten_hz, "modal_phase": modal, "events_within_2_ticks": near},
        })
    }
}

/// Whether the events keep a phase of a 10 Hz period (`ten_hz` ticks): the modal phase of
/// k mod `ten_hz` and how many events fall within ±2 ticks of it (on the circle).
fn modal_phase(phases: &BTreeMap<u64, u64>, ten_hz: u64) -> (u64, u64) {
    let (modal, _) = phases
        .iter()
        .max_by_key(|(_, n)| **n)
        .map(|(p, n)| (*p, *n))
        .unwrap_or((0, 0));
    let near = phases
        .iter()
        .filter(|(p, _)| {
            let d = p.abs_diff(modal);
            d.min(ten_hz - d) <= 2
        })
        .map(|(_, n)| n)
        .sum::<u64>();
    (modal, near)
}

/// `solve 3, host_stall 2` (the causes with misses, most first), for the summary line.
pub fn describe(misses: &Value) -> String {
    let mut v: Vec<(String, u64)> = misses["causes"]
        .as_object()
        .into_iter()
        .flatten()
        .filter_map(|(k, v)| v.as_u64().filter(|n| *n > 0).map(|n| (k.clone(), n)))
        .collect();
    v.sort_by_key(|x| std::cmp::Reverse(x.1));
    v.iter()
        .map(|(k, n)| format!("{k} {n}"))
        .collect::<Vec<_>>()
        .join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    const MED: [f64; 5] = [60e3, 50e3, 5e3, 40e3, 40e3];

    fn chain(stages: [f64; 5]) -> Chain {
        let mut t = 0.0;
        let mut s = [0.0; 5];
        for (i, d) in stages.iter().enumerate() {
            t += d;
            s[i] = t;
        }
        Chain {
            measurement_publish: s[0],
            measurement_receive: s[1],
            estimate_publish: s[2],
            estimate_receive: s[3],
            torque_publish: s[4],
            controller_busy: false,
        }
    }

    #[test]
    fn a_miss_goes_to_the_stage_most_over_its_median() {
        // A 1 ms solve at 1 kHz: the chain ends at 1.195 ms.
        let c = chain([60e3, 50e3, 5e3, 40e3, 1.04e6]);
        assert_eq!(CAUSES[cause(&c, &MED, false, 1e6)], "solve");
        // A late wake-up of 1 ms.
        let c = chain([1.06e6, 50e3, 5e3, 40e3, 40e3]);
        assert_eq!(CAUSES[cause(&c, &MED, false, 1e6)], "plant_late");
        let c = chain([60e3, 50e3, 1.2e6, 40e3, 40e3]);
        assert_eq!(CAUSES[cause(&c, &MED, false, 1e6)], "estimator_compute");
        let c = chain([60e3, 900e3, 5e3, 40e3, 40e3]);
        assert_eq!(CAUSES[cause(&c, &MED, false, 1e6)], "measurement_hop");
        let mut c = chain([60e3, 50e3, 5e3, 900e3, 40e3]);
        assert_eq!(CAUSES[cause(&c, &MED, false, 1e6)], "estimate_hop");
        // The same wait behind a controller still busy with the previous solve is the solve's.
        c.controller_busy = true;
        assert_eq!(CAUSES[cause(&c, &MED, false, 1e6)], "solve");
    }

    #[test]
    fn a_stage_longer_than_the_period_is_the_cause_whatever_its_median() {
        // 100 Hz, every solve 18 ms (its median): the estimator 1 ms over its own median must
        // not take the blame for a miss the solve alone makes.
        let med = [70e3, 50e3, 6e3, 5.7e6, 18e6];
        let c = chain([70e3, 50e3, 1.006e6, 40e3, 17.9e6]);
        assert_eq!(CAUSES[cause(&c, &med, false, 10e6)], "solve");
        // Of two stages over the period, the longer.
        let c = chain([11e6, 50e3, 6e3, 40e3, 10.5e6]);
        assert_eq!(CAUSES[cause(&c, &med, false, 10e6)], "plant_late");
        // Under the period, the rule of the medians as before.
        let c = chain([70e3, 50e3, 1.006e6, 40e3, 9.9e6]);
        assert_eq!(CAUSES[cause(&c, &med, false, 10e6)], "estimator_compute");
    }

    #[test]
    fn a_host_stall_wins_and_a_chain_done_in_time_blames_the_torque_hop() {
        let c = chain([60e3, 50e3, 5e3, 40e3, 1.04e6]);
        assert_eq!(CAUSES[cause(&c, &MED, true, 1e6)], "host_stall");
        let c = chain([60e3, 50e3, 5e3, 40e3, 40e3]);
        assert_eq!(CAUSES[cause(&c, &MED, false, 1e6)], "torque_hop");
    }

    #[test]
    fn an_answer_never_given_is_the_late_wake_up_of_who_should_have_given_it() {
        let mut c = chain([60e3, 50e3, 5e3, 40e3, 40e3]);
        c.estimate_publish = f64::NAN; // the estimator answered a newer measurement
        assert_eq!(CAUSES[cause(&c, &MED, false, 1e6)], "measurement_hop");
        c.measurement_receive = f64::NAN;
        assert_eq!(CAUSES[cause(&c, &MED, false, 1e6)], "measurement_hop");
        let mut c = chain([60e3, 50e3, 5e3, 40e3, 40e3]);
        c.torque_publish = f64::NAN; // the controller answered a newer estimate
        assert_eq!(CAUSES[cause(&c, &MED, false, 1e6)], "estimate_hop");
        c.controller_busy = true; // ... because it was still solving
        assert_eq!(CAUSES[cause(&c, &MED, false, 1e6)], "solve");
    }

    fn table(header: &[&str], rows: &[Vec<f64>]) -> Table {
        let mut t = Table::with_capacity(header.iter().map(|s| s.to_string()).collect(), 8);
        rows.iter().for_each(|r| t.push(r));
        t
    }

    #[test]
    fn misses_are_attributed_and_grouped_into_events() {
        use crate::core::records::{CONTROLLER_TIMING, ESTIMATOR_TIMING, PLANT_TIMING};
        let nan = f64::NAN;
        // 1 kHz, 8 ticks. Tick 2's solve takes 1.5 ms: ticks 3 and 4 miss (one event: the
        // controller skips estimate 3 for 4... here simply never answers 3). Tick 6's chain
        // is on time, but the sentinel stalled at t_6: tick 7 misses, host stall.
        let t0 = 1_000_000_000u64;
        let mut plant = vec![];
        let mut est = vec![];
        let mut ctl = vec![];
        for k in 0..8u64 {
            let miss = [3, 4, 7].contains(&k);
            plant.push(vec![k as f64, 60e3, 65e3, nan, f64::from(u8::from(miss))]);
            est.push(vec![k as f64, 65e3, 110e3, 115e3]);
            let solve = if k == 2 { 1.5e6 } else { 40e3 };
            let publish = if k == 3 { nan } else { 160e3 + solve };
            ctl.push(vec![k as f64, 115e3, 160e3, publish]);
        }
        let tl = Timeline {
            plant: table(&PLANT_TIMING, &plant),
            estimator: Some(table(&ESTIMATOR_TIMING, &est)),
            controller: Some(table(&CONTROLLER_TIMING, &ctl)),
            stalls: vec![t0 + 6 * 1_000_000 + 300_000],
            t0_ns: t0,
            period_ns: 1_000_000,
        };
        let m = tl.attribute();
        assert_eq!(m["missed_ticks"], 3);
        assert_eq!(m["events"], 2);
        assert_eq!(m["causes"]["solve"], 2, "{m}");
        assert_eq!(m["causes"]["host_stall"], 1, "{m}");
        assert_eq!(m["event_causes"]["solve"], 1);
        assert_eq!(m["event_causes"]["host_stall"], 1);
        assert_eq!(describe(&m), "solve 2, host_stall 1");
        assert_eq!(m["stage_medians_ns"]["solve"], 40e3);
    }
}
