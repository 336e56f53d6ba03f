//! `stance plant`: the body, the clock, the deadline.

use super::{Mode, ProcArgs, sleep_until, write_json};
use crate::Failure;
use crate::records::{plant_header, push_plant};
use crate::signals::stop_requested;
use nalgebra::SVector;
use serde_json::json;
use stance_common::Scenario;
use stance_common::histograms::Recorder;
use stance_common::messages::{
    MAX_INPUTS, MAX_STATES, Measurement, RejectCounts, Torque, monotonic_ns,
};
use stance_common::services::{self, Receiver, Sender};
use stance_common::table::Table;
use stance_plant::Plant;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// How long the plant waits for the estimator and controller to appear.
pub const PEER_TIMEOUT: Duration = Duration::from_secs(30);
/// In lockstep, how long the plant waits for one torque before giving up.
pub const LOCKSTEP_TIMEOUT: Duration = Duration::from_secs(10);

/// Runs the plant process.
pub fn run<const NX: usize, const NU: usize>(
    args: &ProcArgs,
    scenario: &Scenario,
) -> Result<(), Failure> {
    let model = scenario.model();
    let (_rt, rt_report) = crate::rt::apply("plant", &scenario.realtime, &scenario.realtime.plant);
    let mut h_wake = Recorder::new(
        "wake_lateness",
        "plant wake-up lateness after t_k, ns",
        "ns",
    );
    let mut h_hop = Recorder::new(
        "torque_hop",
        "torque hop, controller publish to plant receive, ns",
        "ns",
    );
    let mut h_e2e = Recorder::new(
        "end_to_end",
        "end to end, t_sample of tick k to its torque's arrival at the plant, ns",
        "ns",
    );
    let mut h_slack = Recorder::new(
        "deadline_slack",
        "deadline slack, t_(k+1) minus the torque's arrival (on-time torques), ns",
        "ns",
    );
    let node = services::node("plant", &args.instance)?;
    let tx = Sender::<Measurement>::new(&node, &args.instance)?;
    let rx = Receiver::<Torque>::new(&node, &args.instance)?;
    let t_wait = Instant::now();
    while tx.subscribers() < 1 || rx.publishers() < 1 {
        if stop_requested() {
            return Ok(());
        }
        if t_wait.elapsed() > PEER_TIMEOUT {
            return Err(Failure::runtime(format!(
                "plant: no estimator and controller on instance `{}` after {} s (measurement subscribers {}, torque publishers {})",
                args.instance,
                PEER_TIMEOUT.as_secs(),
                tx.subscribers(),
                rx.publishers()
            )));
        }
        std::thread::sleep(Duration::from_millis(5));
    }

    let n = scenario.samples();
    let dt_ns = (scenario.dt_s * 1e9).round() as u64;
    let mut plant = Plant::<NX, NU>::new(scenario);
    let mut table = if args.bare {
        None
    } else {
        Some(super::live_table(args, "plant", plant_header(&model), n)?)
    };
    let mut rejects = RejectCounts::default();
    let (mut misses, mut first_miss, mut last_miss, mut stale) =
        (0u64, None::<u64>, None::<u64>, 0u64);
    let mut last_torque_seq: Option<u64> = None;
    let mut command: Option<SVector<f64, NU>> = None;
    let mut latency_ns = f64::NAN;
    let gain = stance_controller::setup::fallback_gain::<NX, NU>(scenario)
        .map_err(|e| Failure::runtime(format!("plant: the lqr fallback's DARE: {e}")))?;
    let fallback = stance_plant::Fallback::<NX, NU>::new(&scenario.fallback, gain);
    let (mut consecutive_misses, mut fallback_ticks) = (0u32, 0u64);
    let mut last_y = SVector::<f64, NX>::zeros();
    let t0 = monotonic_ns() + 20_000_000;
    // Progress is printed by a helper thread from two atomics: no terminal I/O in the loop.
    let progress =
        std::sync::Arc::new((AtomicU64::new(0), AtomicU64::new(0), AtomicBool::new(false)));
    let reporter = {
        let p = progress.clone();
        let dt = scenario.dt_s;
        std::thread::spawn(move || {
            while !p.2.load(Ordering::Relaxed) {
                std::thread::sleep(Duration::from_millis(250));
                let (k, m) = (p.0.load(Ordering::Relaxed), p.1.load(Ordering::Relaxed));
                if k > 0 {
                    eprint!(
                        "\rplant: tick {k} of {n} (t = {:.1} s), {m} misses   ",
                        k as f64 * dt
                    );
                }
            }
        })
    };
    let mut ticks = 0u64;
    let mut fell_at_tick: Option<u64> = None;
    let mut failure = None;
    let mut bare_misses: Vec<f64> = Vec::with_capacity(if args.bare { n } else { 0 });

    // Newest valid torque answering `want`, draining everything buffered.
    let drain = |want: u64,
                 last: &mut Option<u64>,
                 rejects: &mut RejectCounts,
                 stale: &mut u64|
     -> Result<Option<(Torque, u64)>, Failure> {
        let mut found = None;
        while let Some(t) = rx.take()? {
            let now = monotonic_ns();
            match t.check(NU, *last, now) {
                Err(r) => rejects.count(r),
                Ok(()) => {
                    *last = Some(t.seq);
                    if t.seq == want {
                        found = Some((t, now));
                    } else {
                        *stale += 1;
                    }
                }
            }
        }
        Ok(found)
    };

    for k in 0..n as u64 {
        if stop_requested() {
            break;
        }
        let mut miss = false;
        if k == 0 && args.mode == Mode::Realtime {
            sleep_until(t0);
        }
        if k > 0 {
            let deadline = t0 + k * dt_ns;
            let got = match args.mode {
                Mode::Realtime => {
                    // Wait on torque events (no spinning) until shortly before t_k, so the
                    // arrival time is known; then sleep to t_k exactly.
                    const EARLY_NS: u64 = 200_000;
                    let mut got = None;
                    loop {
                        let now = monotonic_ns();
                        if got.is_some() || now + EARLY_NS >= deadline || stop_requested() {
                            break;
                        }
                        rx.wait(Duration::from_nanos(deadline - now - EARLY_NS))?;
                        if let Some(g) =
                            drain(k - 1, &mut last_torque_seq, &mut rejects, &mut stale)?
                        {
                            got = Some(g);
                        }
                    }
                    sleep_until(deadline);
                    let woke = monotonic_ns();
                    h_wake.record(woke.saturating_sub(deadline));
                    if got.is_none() {
                        // Published by t_k counts as on time (arrival ≤ publish + the hop).
                        got = drain(k - 1, &mut last_torque_seq, &mut rejects, &mut stale)?
                            .filter(|(t, _)| t.t_publish_ns <= deadline)
                            .map(|(t, _)| (t, t.t_publish_ns));
                    }
                    got
                }
                Mode::Lockstep => {
                    let start = Instant::now();
                    loop {
                        if let Some(t) =
                            drain(k - 1, &mut last_torque_seq, &mut rejects, &mut stale)?
                        {
                            break Some(t);
                        }
                        if stop_requested() {
                            break None;
                        }
                        if start.elapsed() > LOCKSTEP_TIMEOUT {
                            failure = Some(format!(
                                "plant: no torque answering tick {} within {} s (lockstep)",
                                k - 1,
                                LOCKSTEP_TIMEOUT.as_secs()
                            ));
                            break None;
                        }
                        rx.wait(Duration::from_millis(50))?;
                    }
                }
            };
            if failure.is_some() || (args.mode == Mode::Lockstep && got.is_none()) {
                break;
            }
            match got {
                Some((t, arrival)) => {
                    consecutive_misses = 0;
                    command = Some(SVector::from_fn(|i, _| t.torque_nm[i]));
                    latency_ns = t.t_publish_ns.saturating_sub(t.t_sample_ns) as f64;
                    h_hop.record(arrival.saturating_sub(t.t_publish_ns));
                    h_e2e.record(arrival.saturating_sub(t.t_sample_ns));
                    if args.mode == Mode::Realtime {
                        h_slack.record(deadline.saturating_sub(arrival));
                    }
                }
                None => {
                    miss = true;
                    misses += 1;
                    first_miss.get_or_insert(k);
                    last_miss = Some(k);
                    consecutive_misses = consecutive_misses.saturating_add(1);
                    command = fallback.command(consecutive_misses, &last_y);
                    if command.is_some() {
                        fallback_ticks += 1;
                    }
                    latency_ns = f64::NAN;
                }
            }
        }
        let now = monotonic_ns();
        let t_sample = if args.mode == Mode::Realtime {
            t0 + k * dt_ns
        } else {
            now
        };
        let mut m = Measurement {
            seq: k,
            t_sample_ns: t_sample,
            t_publish_ns: 0,
            n_states: NX as u32,
            n_inputs: NU as u32,
            y: [0.0; MAX_STATES],
            applied_torque_nm: [0.0; MAX_INPUTS],
        };
        if args.bare {
            m.t_publish_ns = monotonic_ns();
            tx.send(m)?;
            bare_misses.push(if miss { 1.0 } else { 0.0 });
        } else {
            let tick = plant.begin_tick(command);
            last_y = tick.y;
            m.y[..NX].copy_from_slice(tick.y.as_slice());
            m.applied_torque_nm[..NU].copy_from_slice(tick.applied.as_slice());
            m.t_publish_ns = monotonic_ns();
            tx.send(m)?;
            if let Some(t) = table.as_mut() {
                push_plant(t, &tick, scenario.dt_s, miss, latency_ns);
            }
            plant.end_tick();
            if plant.fallen() {
                fell_at_tick = Some(k + 1);
                ticks += 1;
                break;
            }
        }
        ticks += 1;
        progress.0.store(ticks, Ordering::Relaxed);
        progress.1.store(misses, Ordering::Relaxed);
    }
    progress.2.store(true, Ordering::Relaxed);
    let _ = reporter.join();
    eprintln!("\rplant: {ticks} ticks, {misses} deadline misses                        ");
    if let Some(k) = fell_at_tick {
        eprintln!(
            "plant: the body fell at tick {k} (t = {:.2} s, a joint beyond 90°); the run stops there",
            k as f64 * scenario.dt_s
        );
    }
    let written = match table {
        Some(t) => super::finish_table(t),
        None => {
            // The bare chain has no body: its table is the tick and the miss flag.
            let mut t =
                Table::with_capacity(vec!["k".into(), "deadline_miss".into()], bare_misses.len());
            for (k, m) in bare_misses.iter().enumerate() {
                t.push(&[k as f64, *m]);
            }
            let path = args.out.join("plant.csv");
            t.write_csv(&path)
                .map_err(|e| format!("{}: {e}", path.display()))
        }
    };
    let histograms = super::save_histograms(args, "plant", &[&h_wake, &h_hop, &h_e2e, &h_slack]);
    let stats = write_json(
        args,
        "plant",
        &json!({
            "ticks": ticks,
            "deadline_misses": misses,
            "first_miss_tick": first_miss,
            "last_miss_tick": last_miss,
            "stale_torques": stale,
            "fell_at_tick": fell_at_tick,
            "fallback": format!("{:?}", scenario.fallback.kind).to_lowercase(),
            "fallback_ticks": fallback_ticks,
            "rejected": reject_json(&rejects),
            "mode": args.mode.as_str(),
            "bare": args.bare,
            "realtime": rt_report,
        }),
    );
    super::outcome("plant", failure, written, histograms, stats)
}

/// Reject counts by kind, as JSON.
pub fn reject_json(r: &RejectCounts) -> serde_json::Value {
    let mut m = serde_json::Map::new();
    for (i, k) in stance_common::messages::Reject::ALL.iter().enumerate() {
        m.insert(k.as_str().into(), json!(r.0[i]));
    }
    serde_json::Value::Object(m)
}
