//! A buggy second program on the loop's instance: a rogue publisher on all three channels at
//! 1 kHz, sending every kind of bad sample (NaN, inf, bad lengths, `seq` far ahead, plain
//! copies with `seq = newest + 1`, duplicates, `t_sample_ns` 0 and 2⁶⁴−1, a `t_publish_ns` an
//! hour ahead, absurd but finite values: 1e20, −f64::MAX) and
//! spoofed dead-notifier events, for 4.5 s of an 8 s, 100 Hz real-time run. The loop is
//! compared with the same run without the rogue.

use crate::support;

use iceoryx2::prelude::EventId;
use serde_json::Value;
use stance_common::clock::monotonic_ns;
use stance_common::wire::messages::{
    Estimate, MAX_INPUTS, MAX_STATES, Measurement, NO_ANSWER, Torque,
};
use stance_common::wire::services::{self, Receiver, Sender};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};
use support::*;

/// What the rogue sent, per channel.
#[derive(Default)]
struct Sent {
    measurement: AtomicU64,
    estimate: AtomicU64,
    torque: AtomicU64,
}

fn rogue(name: &str, inst: &str, stop: Arc<AtomicBool>, sent: Arc<Sent>) {
    let node = services::node(name, inst).unwrap();
    let newest = Receiver::<Measurement>::new(&node, inst).unwrap();
    let meas = Sender::<Measurement>::new(&node, inst).unwrap();
    let est = Sender::<Estimate>::new(&node, inst).unwrap();
    let torque = Sender::<Torque>::new(&node, inst).unwrap();
    let t_end = Instant::now() + Duration::from_millis(4500);
    let mut last = 0u64;
    let mut i = 0u64;
    while Instant::now() < t_end && !stop.load(Ordering::Relaxed) {
        while let Some(m) = newest.take().unwrap() {
            last = m.seq;
        }
        let now = monotonic_ns();
        let kind = i % 8;
        // seq: far ahead, or the next real one (a plain copy), or newest.
        let seq = match kind {
            3 => u64::MAX / 2,
            4 | 5 => last + 1,
            _ => last,
        };
        let (t_sample, t_publish) = match kind {
            1 => (now, now + 3_600_000_000_000), // published an hour from now
            6 => (0, now),
            7 => (u64::MAX, now),
            _ => (now, now),
        };
        let value = match kind {
            0 => f64::NAN,
            1 => f64::INFINITY,
            2 => 1e20,
            5 => 0.0,
            _ => -f64::MAX,
        };
        let n = if kind == 2 { 7 } else { 0 }; // 7: a bad length; 0: the model's (below)
        let mut m = Measurement {
            seq,
            t_sample_ns: t_sample,
            t_publish_ns: t_publish,
            n_states: if n > 0 { n } else { 2 },
            n_inputs: 1,
            y: [value; MAX_STATES],
            applied_torque_nm: [value; MAX_INPUTS],
            answered_seq: NO_ANSWER,
        };
        if kind == 5 {
            m.y = [0.0; MAX_STATES];
        }
        meas.send(m).unwrap();
        sent.measurement.fetch_add(1, Ordering::Relaxed);
        est.send(Estimate {
            seq,
            t_sample_ns: t_sample,
            t_publish_ns: t_publish,
            n_states: if n > 0 { n } else { 2 },
            updates: 1,
            x_control: [value; MAX_STATES],
            x_now: [value; MAX_STATES],
            compute_ns: 0,
            command_seq: stance_common::wire::messages::NO_COMMAND,
            update_mask: 1,
        })
        .unwrap();
        sent.estimate.fetch_add(1, Ordering::Relaxed);
        torque
            .send(Torque {
                seq,
                t_sample_ns: t_sample,
                t_publish_ns: t_publish,
                n_inputs: if n > 0 { n } else { 1 },
                status: 0,
                torque_nm: [value; MAX_INPUTS],
                iterations: 1,
                reserved: 0,
                solve_ns: 0,
                objective: 0.0,
            })
            .unwrap();
        sent.torque.fetch_add(1, Ordering::Relaxed);
        if i.is_multiple_of(50) {
            // A spoofed dead-notifier event on every channel.
            for n in [&meas.notifier, &est.notifier, &torque.notifier] {
                let _ = n.notify_with_custom_event_id(EventId::new(2));
            }
        }
        i += 1;
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// When the rogue starts.
#[derive(Clone, Copy, PartialEq)]
enum Rogue {
    None,
    /// Once the loop ticks.
    During,
    /// A second before the loop: it creates the services and is the first publisher every
    /// receiver hears.
    First,
}

/// An 8 s, 100 Hz real-time run of the SIP restoration, with or without the rogue.
fn run(label: &str, rogue_at: Rogue) -> (std::path::PathBuf, Option<Arc<Sent>>) {
    let dir = tmp(label);
    let inst = format!("{label}{}", std::process::id());
    let s = scenario("sip-2-2-transient.toml");
    let mut sent = None;
    let mut thread = None;
    let stop = Arc::new(AtomicBool::new(false));
    let mut start_rogue = |name: &'static str| {
        let s = Arc::new(Sent::default());
        sent = Some(s.clone());
        let (inst, stop) = (inst.clone(), stop.clone());
        thread = Some(std::thread::spawn(move || rogue(name, &inst, stop, s)));
    };
    if rogue_at == Rogue::First {
        // Named so it is no loop process (the launcher would take the instance for in use).
        start_rogue("rogue-first");
        std::thread::sleep(Duration::from_secs(1));
    }
    let child = run_bg(&s, "8", &inst, &dir, &["--rate-hz", "100"]);
    if rogue_at == Rogue::During {
        wait_for_plant(&inst);
        start_rogue("rogue");
    }
    let out = child.wait_with_output().unwrap();
    stop.store(true, Ordering::Relaxed);
    if let Some(t) = thread {
        t.join().unwrap();
    }
    ok(&out);
    (dir, sent)
}

/// Every refusal on every channel is of the rogue's samples as foreign (at least `share` of
/// those it sent, and at least one), none of any other kind: nothing of it reached the checks.
fn only_foreign_refused(dir: &std::path::Path, sent: &Sent, share: f64) {
    let e = json(&dir.join("estimator.json"));
    let c = json(&dir.join("controller.json"));
    let p = json(&dir.join("plant.json"));
    let (m, est, t) = (
        sent.measurement.load(Ordering::Relaxed),
        sent.estimate.load(Ordering::Relaxed),
        sent.torque.load(Ordering::Relaxed),
    );
    for (what, r, n) in [
        ("estimator, measurements", &e["rejected_measurements"], m),
        ("estimator, torques", &e["rejected_torques"], t),
        ("controller, estimates", &c["rejected"], est),
        ("plant, torques", &p["rejected"], t),
    ] {
        let foreign = r["foreign_publisher"].as_u64().unwrap();
        assert!(
            foreign > 0 && foreign as f64 >= share * n as f64 && foreign <= n,
            "{what}: {foreign} foreign of {n} sent: {r}"
        );
        let others: u64 = r
            .as_object()
            .unwrap()
            .iter()
            .filter(|(k, _)| *k != "foreign_publisher")
            .map(|(_, v)| v.as_u64().unwrap())
            .sum();
        assert_eq!(others, 0, "{what}: {r}");
    }
}

fn trajectory_max(dir: &std::path::Path, col: &str) -> f64 {
    let text = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let c = header.iter().position(|h| *h == col).unwrap();
    lines
        .map(|l| l.split(',').nth(c).unwrap().parse::<f64>().unwrap().abs())
        .fold(0.0, f64::max)
}

#[test]
fn a_rogue_publisher_on_every_channel_changes_nothing_the_loop_does() {
    let (base, _) = run("calm", Rogue::None);
    let (dir, sent) = run("rogue", Rogue::During);
    let sent = sent.unwrap();
    let (sb, sr) = (
        json(&base.join("summary.json")),
        json(&dir.join("summary.json")),
    );
    // All 800 ticks; misses within 1 % of the same run without the rogue.
    assert_eq!(sr["samples"], 800, "{sr}");
    let (mb, mr) = (
        sb["deadline_misses"].as_f64().unwrap(),
        sr["deadline_misses"].as_f64().unwrap(),
    );
    assert!(mr <= mb + 8.0, "misses {mr} with the rogue, {mb} without");
    // Upright, and no torque but the controller's (the restoration from 3° needs ~63 N·m).
    assert!(trajectory_max(&dir, "true_theta_rad") < 0.06);
    assert!(trajectory_max(&dir, "applied_ankle_torque_nm") < 100.0);
    // Every rogue sample that arrived was refused as foreign, and nothing else was refused.
    // The subscriber's buffer keeps the latest 4 samples: between two drains (the plant
    // drains only while it waits for a tick's answer) older ones are overwritten unread,
    // never delivered and so never refused: at least a fifth arrive.
    only_foreign_refused(&dir, &sent, 0.2);
    let e = json(&dir.join("estimator.json"));
    // Spoofed dead-notifier events are not deaths.
    assert_eq!(e["peer_deaths_seen"], 0, "{e}");
    assert!(e["unconfirmed_dead_events"].as_u64().unwrap() > 0, "{e}");
    let _: Value = sr;
    std::fs::remove_dir_all(&dir).ok();
    std::fs::remove_dir_all(&base).ok();
}

/// The rogue starts a second before the loop: it creates the services and is the first
/// publisher each of the loop's receivers hears. No receiver binds to it (its node is not
/// named for the channel's role): the loop's peers bind to each other, every rogue sample that
/// arrives is refused as foreign, and the run is the calm run's.
#[test]
fn a_rogue_publisher_that_starts_before_the_loop_is_refused_and_the_peers_bind_to_each_other() {
    let (dir, sent) = run("roguefirst", Rogue::First);
    let sent = sent.unwrap();
    let sr = json(&dir.join("summary.json"));
    assert_eq!(sr["samples"], 800, "{sr}");
    assert!(trajectory_max(&dir, "true_theta_rad") < 0.06);
    assert!(trajectory_max(&dir, "applied_ankle_torque_nm") < 100.0);
    // Before the loop's receivers existed the rogue's samples reached no one: some arrive.
    only_foreign_refused(&dir, &sent, 0.0);
    // Every tick answered, and no solve saw a rogue's input.
    let st = &sr["controller_statuses"];
    for k in ["no_answer", "invalid_input", "numerical_failure"] {
        assert_eq!(st[k], 0, "{k}: {st}");
    }
    std::fs::remove_dir_all(&dir).ok();
}
