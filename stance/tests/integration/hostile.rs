//! A hostile external plant: the only plant publisher of a `stance run --external plant` loop
//! (so nothing it sends is dropped as a foreign publisher's), integrating the nonlinear body
//! honestly with the torques it receives, and from 1.5 s to 6 s of an 8-s, 100 Hz run slipping
//! every kind of bad sample among the correct ones: NaN and ±inf, absurd finite values
//! (`y` ±1e20 and ±f64::MAX, `applied_torque_nm` ±1.7e308), bad lengths, `seq` jumps and
//! repeats, `t_sample_ns` 0 and 2⁶⁴−1, a `t_publish_ns` an hour ahead, nonsense
//! `answered_seq`, a 50-sample burst and 300 ms of silence. Several seeds, beside a calm run of
//! the same plant: the loop never publishes a non-finite torque or one beyond the limit, the
//! body stays upright, the torques are the calm run's again within 1 s of the last bad sample,
//! and no fall is reported (issue: one absurd sample had jammed the controller for good).

use crate::support;

use nalgebra::SVector;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;
use stance_common::Scenario;
use stance_common::clock::monotonic_ns;
use stance_common::wire::messages::{
    MAX_INPUTS, MAX_STATES, Measurement, NO_ANSWER, RejectCounts, SeqTracker, Torque,
};
use stance_common::wire::services::{self, Receiver, Sender};
use stance_plant::simulation::Plant;
use std::path::Path;
use std::time::{Duration, Instant};
use support::*;

/// The hostile window, s.
const BAD_FROM_S: f64 = 1.5;
const BAD_UNTIL_S: f64 = 6.0;

/// The kinds of bad sample, each sent at least once per hostile run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum Kind {
    NanY,
    InfY,
    AbsurdY,
    MaxY,
    AbsurdApplied,
    BadLength,
    SeqJump,
    SeqRepeat,
    SampleTimeZero,
    SampleTimeMax,
    PublishHourAhead,
    NonsenseAnswered,
    Burst,
    Silence,
}

const KINDS: [Kind; 14] = [
    Kind::NanY,
    Kind::InfY,
    Kind::AbsurdY,
    Kind::MaxY,
    Kind::AbsurdApplied,
    Kind::BadLength,
    Kind::SeqJump,
    Kind::SeqRepeat,
    Kind::SampleTimeZero,
    Kind::SampleTimeMax,
    Kind::PublishHourAhead,
    Kind::NonsenseAnswered,
    Kind::Burst,
    Kind::Silence,
];

/// What the plant saw of the loop.
struct PlantLog {
    /// Every torque received (before any check), with the tick at which it arrived.
    torques: Vec<(u64, Torque)>,
    /// The true state at each tick.
    states: Vec<SVector<f64, 2>>,
    /// The last tick a bad sample was sent at.
    last_bad_tick: Option<u64>,
    /// Kind samples sent, by kind.
    sent: Vec<(Kind, u64)>,
}

fn wait_for_file(p: &Path) {
    let t = Instant::now();
    while !p.exists() {
        assert!(
            t.elapsed() < Duration::from_secs(30),
            "{} not written",
            p.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // Written whole before the processes start; give the writer its moment.
    std::thread::sleep(Duration::from_millis(50));
}

/// Runs the plant of `scenario` on `instance` until its last tick: honest, or (`hostile`
/// seeded by `seed`) slipping bad samples in its window.
fn plant(instance: &str, scenario: &Scenario, hostile: Option<u64>) -> PlantLog {
    let node = services::node("hostile-plant", instance).unwrap();
    let tx = Sender::<Measurement>::new(&node, instance).unwrap();
    let rx = Receiver::<Torque>::new(&node, instance).unwrap();
    let t = Instant::now();
    while tx.subscribers() == 0 || rx.publishers() == 0 {
        assert!(
            t.elapsed() < Duration::from_secs(30),
            "the loop did not open its ports"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut body = Plant::<2, 1>::new(scenario);
    let mut rng = ChaCha8Rng::seed_from_u64(hostile.unwrap_or(0));
    let n = scenario.samples() as u64;
    let dt_ns = (scenario.dt_s * 1e9).round() as u64;
    let (bad_from, bad_until) = (
        (BAD_FROM_S / scenario.dt_s) as u64,
        (BAD_UNTIL_S / scenario.dt_s) as u64,
    );
    // Every kind once, at ticks spread over the window, and more drawn at random between.
    let mut planned: Vec<(u64, Kind)> = KINDS
        .iter()
        .enumerate()
        .map(|(i, k)| {
            (
                bad_from + 10 + i as u64 * (bad_until - bad_from - 40) / 14,
                *k,
            )
        })
        .collect();
    let mut log = PlantLog {
        torques: Vec::new(),
        states: Vec::new(),
        last_bad_tick: None,
        sent: Vec::new(),
    };
    let t0 = monotonic_ns() + 20_000_000;
    // As stance's own plant: a torque seq far ahead (the answer to a measurement whose seq
    // jumped) puts the later ones out of order until the tracker resynchronises.
    let (mut torque_seq, mut torque_rejects) = (SeqTracker::default(), RejectCounts::default());
    let mut silent_until = 0u64;
    let mut prev: Option<Measurement> = None;
    for k in 0..n {
        let at = t0 + k * dt_ns;
        let now = monotonic_ns();
        if at > now {
            std::thread::sleep(Duration::from_nanos(at - now));
        }
        // The torque answering tick k-1, if it came in time; the newest valid one otherwise
        // ignored (a late answer is stale).
        let mut answered = NO_ANSWER;
        let mut fresh = None;
        while let Some(t) = rx.take().unwrap() {
            log.torques.push((k, t));
            let checked = t.check(1, torque_seq.last(), monotonic_ns());
            if torque_seq.admit(t.seq, checked, &mut torque_rejects) && k > 0 && t.seq == k - 1 {
                fresh = Some(SVector::from([t.torque_nm[0]]));
                answered = k - 1;
            }
        }
        // No answer in time: the body holds the last torque.
        let tick = body.begin_tick(fresh);
        log.states.push(tick.x);
        let mut m = Measurement {
            seq: k,
            t_sample_ns: at,
            t_publish_ns: 0,
            n_states: 2,
            n_inputs: 1,
            y: [0.0; MAX_STATES],
            applied_torque_nm: [0.0; MAX_INPUTS],
            answered_seq: answered,
        };
        m.y[..2].copy_from_slice(tick.y.as_slice());
        m.applied_torque_nm[0] = tick.applied[0];
        body.end_tick();
        let in_window = hostile.is_some() && (bad_from..bad_until).contains(&k);
        let planned_now = planned
            .iter()
            .position(|(tk, _)| *tk == k)
            .map(|i| planned.remove(i).1);
        let bad = if !in_window {
            None
        } else if planned_now.is_some() {
            planned_now
        } else if rng.random_bool(0.12) {
            Some(KINDS[rng.random_range(0..KINDS.len())])
        } else {
            None
        };
        if k < silent_until {
            prev = Some(m);
            continue;
        }
        let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        let send = |mut m: Measurement| {
            m.t_publish_ns = m.t_publish_ns.max(monotonic_ns());
            tx.send(m).unwrap();
        };
        match bad {
            None => send(m),
            Some(kind) => {
                log.last_bad_tick = Some(k);
                log.sent.push((kind, k));
                let mut b = m;
                match kind {
                    // Values: the bad sample in place of the tick's correct one.
                    Kind::NanY => b.y[rng.random_range(0..2)] = f64::NAN,
                    Kind::InfY => b.y[rng.random_range(0..2)] = sign * f64::INFINITY,
                    Kind::AbsurdY => b.y[rng.random_range(0..2)] = sign * 1e20,
                    Kind::MaxY => b.y[rng.random_range(0..2)] = sign * f64::MAX,
                    Kind::AbsurdApplied => b.applied_torque_nm[0] = sign * 1.7e308,
                    Kind::BadLength => b.n_states = 7,
                    Kind::SampleTimeZero => b.t_sample_ns = 0,
                    Kind::SampleTimeMax => b.t_sample_ns = u64::MAX,
                    Kind::PublishHourAhead => b.t_publish_ns = monotonic_ns() + 3_600_000_000_000,
                    Kind::NonsenseAnswered => b.answered_seq = rng.random(),
                    // Sequence: a jump far ahead (then the correct ones are out of order until
                    // the receiver resynchronises), the previous sample again, a burst of
                    // copies, a silence.
                    Kind::SeqJump => b.seq = k + (1 << 62),
                    Kind::SeqRepeat => {
                        if let Some(p) = prev {
                            send(p);
                        }
                        b = m;
                    }
                    Kind::Burst => {
                        for _ in 0..49 {
                            send(m);
                        }
                    }
                    Kind::Silence => {
                        silent_until = k + (0.3 / scenario.dt_s) as u64;
                        prev = Some(m);
                        continue;
                    }
                }
                send(b);
            }
        }
        prev = Some(m);
    }
    let _ = tx.end();
    log
}

/// `stance run sip-2-2-transient.toml --external plant --rate-hz 100 --duration 8` with this
/// test as its plant; the run directory's files and what the plant saw.
fn run(label: &str, hostile: Option<u64>) -> (PlantLog, Value, Value, Value, std::path::PathBuf) {
    let dir = tmp(label);
    let inst = format!("{label}{}", std::process::id());
    let run = external_run(
        &scenario("sip-2-2-transient.toml"),
        "plant",
        &inst,
        &dir,
        &["--rate-hz", "100", "--duration", "8"],
    );
    wait_for_file(&dir.join("scenario.toml"));
    let sc = Scenario::load(dir.join("scenario.toml")).unwrap();
    assert_eq!(sc.dt_s, 0.01);
    let log = plant(&inst, &sc, hostile);
    let out = run.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "{label}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (e, c, s) = (
        json(&dir.join("estimator.json")),
        json(&dir.join("controller.json")),
        json(&dir.join("summary.json")),
    );
    (log, e, c, s, dir)
}

/// RMS of the torques the plant received answering ticks in `from..`.
fn rms_from(log: &PlantLog, from: u64) -> f64 {
    let v: Vec<f64> = log
        .torques
        .iter()
        .filter(|(_, t)| t.seq >= from && t.seq < 1 << 40)
        .map(|(_, t)| t.torque_nm[0])
        .collect();
    assert!(v.len() > 50, "{} torques from tick {from}", v.len());
    (v.iter().map(|u| u * u).sum::<f64>() / v.len() as f64).sqrt()
}

#[test]
fn a_hostile_plant_never_jams_the_controller_nor_fells_the_body() {
    let _guard = serial();
    let (calm, ce, cc, cs, cdir) = run("hostilecalm", None);
    assert!(calm.sent.is_empty());
    assert!(ce["fell_at_tick"].is_null() && cs["processes"]["fell_at_s"].is_null());
    let limit = stance_common::scenario::DEFAULT_TORQUE_LIMIT_NM;
    for seed in [1u64, 5, 1_106_901_894] {
        let label = format!("hostile{seed}");
        let (log, e, c, s, dir) = run(&label, Some(seed));
        let kinds: std::collections::HashSet<_> = log.sent.iter().map(|(k, _)| *k).collect();
        assert_eq!(kinds.len(), KINDS.len(), "seed {seed}: every kind sent");
        // Every torque the loop published is finite and within the limit.
        for (k, t) in &log.torques {
            assert!(
                t.torque_nm[0].is_finite() && t.torque_nm[0].abs() <= limit,
                "seed {seed}: torque {t:?} at tick {k}"
            );
            assert!(
                t.objective.is_finite() || t.status != 0,
                "seed {seed}: {t:?}"
            );
        }
        // Upright all the way, and no fall reported.
        let max_lean = log.states.iter().map(|x| x[0].abs()).fold(0.0, f64::max);
        assert!(max_lean < 0.2, "seed {seed}: lean {max_lean} rad");
        assert!(
            e["fell_at_tick"].is_null(),
            "seed {seed}: {}",
            e["fell_at_tick"]
        );
        assert!(s["processes"]["fell_at_s"].is_null(), "seed {seed}");
        // The absurd ones were refused as such, the non-finite ones as such; nothing
        // non-finite was solved or published.
        let r = &e["rejected_measurements"];
        for kind in ["implausible", "non_finite", "bad_length", "bad_sample_time"] {
            assert!(r[kind].as_u64().unwrap() > 0, "seed {seed}: {kind}: {r}");
        }
        assert_eq!(c["non_finite_commands"], 0, "seed {seed}");
        assert_eq!(c["statuses"]["numerical_failure"], 0, "seed {seed}");
        assert_eq!(c["statuses"]["invalid_input"], 0, "seed {seed}");
        assert_eq!(e["rejected_torques"]["non_finite"], 0, "seed {seed}");
        // A second after the last bad sample, the torques are the calm run's.
        let from = log.last_bad_tick.unwrap() + 100;
        let ratio = rms_from(&log, from) / rms_from(&calm, from);
        assert!(
            (0.5..2.0).contains(&ratio),
            "seed {seed}: torque RMS from tick {from} {ratio}× the calm run's"
        );
        std::fs::remove_dir_all(&dir).ok();
    }
    assert_eq!(
        cc["dropped_warm_starts"], 0,
        "the calm run keeps its warm starts"
    );
    std::fs::remove_dir_all(&cdir).ok();
}
