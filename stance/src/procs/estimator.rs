//! `stance estimator`: between measurement and estimate. Wiring: the measurement, torque and
//! estimate channels around a [`StateEstimator`] (the Kalman filter with delay prediction,
//! or the bare chain's pass-through).

use super::{ProcArgs, ProcessFiles, WAIT_SLICE, stats::Publish};
use crate::core::records::{ESTIMATOR_TIMING, after, estimator_header, push_estimate};
use crate::core::{Failure, Role};
use nalgebra::SVector;
use serde_json::json;
use stance_common::Scenario;
use stance_common::body::FallWatch;
use stance_common::clock::PlantClock;
use stance_common::histograms::Recorder;
use stance_common::limits::{Plausible, TorqueLimit};
use stance_common::messages::{
    Estimate, MAX_STATES, Measurement, NO_COMMAND, RejectCounts, SeqTracker, Torque, UpdateMask,
};
use stance_common::services::{self, Receiver, Sender};
use stance_common::signals::stop_requested;
use stance_common::stats::{MissEvents, Totals};
use stance_common::table::RowSink;
use stance_estimator::{DelayKalman, EstimateOut, Filtering, PassThrough, StateEstimator};
use std::time::Instant;

/// Runs the estimator process until SIGTERM / SIGINT.
pub fn run<const NX: usize, const NU: usize>(
    args: &ProcArgs,
    scenario: &Scenario,
) -> Result<(), Failure> {
    if args.bare {
        return update_loop::<NX, NU, _>(args, scenario, PassThrough);
    }
    let filter = DelayKalman::<NX, NU>::new(
        scenario,
        Filtering::for_controller(scenario.controller.kind),
    )
    .map_err(|e| Failure::runtime(format!("estimator: {e}")))?;
    update_loop::<NX, NU, _>(args, scenario, filter)
}

fn update_loop<const NX: usize, const NU: usize, E: StateEstimator<NX, NU>>(
    args: &ProcArgs,
    scenario: &Scenario,
    mut est: E,
) -> Result<(), Failure> {
    let r = &scenario.realtime;
    let (_rt, rt_report) = super::rt::apply(Role::Estimator, r);
    let mut h_hop = Recorder::new(
        "measurement_hop",
        "measurement hop, plant publish to estimator receive, ns",
        "ns",
    )
    .windowed();
    let mut h_compute = Recorder::new(
        "compute",
        "estimator compute time per measurement, ns",
        "ns",
    )
    .windowed();
    let node = services::node(Role::Estimator.as_str(), &args.instance)?;
    let tx = Sender::<Estimate>::new(&node, &args.instance)?;
    let torque = Receiver::<Torque>::new(&node, &args.instance)?;
    // Created last: the plant starts the clock once this subscriber exists.
    let rx = Receiver::<Measurement>::new(&node, &args.instance)?;
    let mut live = Publish::new(&node, args, scenario, Role::Estimator)?;
    let mut miss_events = MissEvents::default();
    let files = ProcessFiles::new(Role::Estimator, args);
    let mut table = files.live_table(estimator_header(&scenario.model()), scenario.samples())?;
    let mut timing = files.timing_table(&ESTIMATOR_TIMING, scenario.samples())?;
    let (mut rejects, mut torque_rejects) = (RejectCounts::default(), RejectCounts::default());
    let (mut seq, mut torque_seq) = (SeqTracker::default(), SeqTracker::default());
    // The newest command taken (its tick), what each estimate reports as `command_seq`
    // (not `torque_seq.last()`, which a resynchronisation clears).
    let mut command_seq = NO_COMMAND;
    let mut taken = UpdateMask::default();
    let (mut updates, mut published, mut peer_deaths, mut late_wakeups) = (0u64, 0u64, 0u64, 0u64);
    // The plant's clock (another host's with --remote-plant): every time on the wire is on it.
    let mut clock = PlantClock::new(args.remote_plant);
    let (mut reported_misses, mut unconfirmed_dead_events) = (0u64, 0u64);
    // Where the body fell: the first tick of a run of filtered states (so of validated
    // measurements) with a joint beyond 90°, lasting 50 ms: what an external plant's run
    // reports, from the measurements. One absurd sample is no fall.
    let mut fall = FallWatch::new(NU, scenario.dt_s);
    // What no body can do: measurements beyond it are refused (`implausible`).
    let plausible = Plausible::for_scenario(scenario);
    // The plant saturates every command to the limits: so does the efference copy.
    let mut limit = TorqueLimit::<NU>::for_scenario(scenario);
    // A measurement's line of the timeline: its publish and receive, and the publish of the
    // estimate answering it (NaN when a newer one was answered instead).
    let timeline = |m: &(Measurement, u64), e: Option<&Estimate>| {
        let (m, received) = m;
        [
            m.seq as f64,
            after(m.t_sample_ns, m.t_publish_ns),
            after(m.t_sample_ns, *received),
            e.map_or(f64::NAN, |e| after(m.t_sample_ns, e.t_publish_ns)),
        ]
    };
    while !stop_requested() {
        let w = rx.wait(WAIT_SLICE)?;
        // A dead-notifier event is a claim (any process can send it): a death counts when
        // iceoryx2's node registry shows a dead node on the measurement channel.
        if w.peer_died {
            if !services::has_dead_peer(&rx.services.0) {
                unconfirmed_dead_events += 1;
            } else {
                peer_deaths += 1;
            }
        }
        record_commands(
            &torque,
            &clock,
            &mut est,
            &mut limit,
            &mut torque_seq,
            &mut torque_rejects,
            &mut command_seq,
        )?;
        let mut newest: Option<((Measurement, u64), EstimateOut<NX>, u64)> = None;
        // Measurements taken in this wake: how many, and which (a buffer that overflows
        // while it is drained leaves a gap).
        taken.clear();
        while let Some(m) = rx.take()? {
            let arrival = clock.arrived(m.t_publish_ns);
            let received = arrival.at;
            if let Err(r) = m
                .check(NX, NU, seq.last(), received)
                .and_then(|()| plausible.measurement(&m))
            {
                rejects.count(r);
                seq.refused(r);
                continue;
            }
            clock.accepted(m.t_publish_ns, arrival);
            seq.accepted(m.seq);
            h_hop.record(received.saturating_sub(m.t_publish_ns));
            let t0 = Instant::now();
            let y = SVector::<f64, NX>::from_fn(|i, _| m.y[i]);
            let a = SVector::<f64, NU>::from_fn(|i, _| m.applied_torque_nm[i]);
            let out = est.update(m.seq, &y, &a);
            let ns = t0.elapsed().as_nanos() as u64;
            h_compute.record(ns);
            miss_events.tick(m.missed());
            push_estimate(&mut table, m.seq, &out.now, &out.control, ns, m.missed());
            updates += 1;
            taken.took(m.seq);
            reported_misses += u64::from(m.missed());
            fall.observe(m.seq, out.delayed.as_slice());
            if let Some((old, ..)) = &newest {
                timing.push(&timeline(old, None));
            }
            newest = Some(((m, received), out, ns));
        }
        if newest.is_some() && w.samples == 0 {
            late_wakeups += 1;
        }
        if let Some((m, out, ns)) = newest {
            let e = estimate(&m.0, &out, ns, &taken, command_seq, &clock);
            tx.send(e)?;
            timing.push(&timeline(&m, Some(&e)));
            published += 1;
        }
        live.poll(&mut [&mut h_compute, &mut h_hop], None, || Totals {
            samples: updates,
            misses: Some(miss_events.misses),
            miss_events: Some(miss_events.events),
            rejected: rejects.total() + torque_rejects.total() + rx.foreign() + torque.foreign(),
            ..Totals::default()
        });
    }
    let stats = json!({"updates": updates, "seq_resyncs": seq.resyncs() + torque_seq.resyncs(), "gated_measurements": est.gated(), "reinitialisations": est.reinitialised(), "published": published, "reported_misses": reported_misses, "fell_at_tick": fall.fell_at(), "peer_deaths_seen": peer_deaths, "unconfirmed_dead_events": unconfirmed_dead_events, "late_wakeups": late_wakeups, "plant_clock_offset_ns": clock.offset_ns(), "rejected_measurements": rejects.to_json(rx.foreign()), "rejected_torques": torque_rejects.to_json(torque.foreign()), "realtime": rt_report});
    files.finish(None, table, timing, &[&h_hop, &h_compute], &stats)
}

/// Takes every buffered torque into the estimator's record of the commands in the motor
/// pathway (the efference copy), refusing bad ones and saturating the others to the torque
/// limits as the plant does; `newest` becomes the tick the newest taken one answers.
fn record_commands<const NX: usize, const NU: usize, E: StateEstimator<NX, NU>>(
    torque: &Receiver<Torque>,
    clock: &PlantClock,
    est: &mut E,
    limit: &mut TorqueLimit<NU>,
    seq: &mut SeqTracker,
    rejects: &mut RejectCounts,
    newest: &mut u64,
) -> Result<(), Failure> {
    while let Some(t) = torque.take()? {
        match t.check(NU, seq.last(), clock.now_ns()) {
            Err(r) => {
                rejects.count(r);
                seq.refused(r);
            }
            Ok(()) => {
                seq.accepted(t.seq);
                let u = limit.apply(SVector::from_fn(|i, _| t.torque_nm[i]));
                est.record_command(t.seq, u);
                *newest = t.seq;
            }
        }
    }
    Ok(())
}

/// The estimate answering measurement `m`, stamped last with its publish time.
fn estimate<const NX: usize>(
    m: &Measurement,
    out: &EstimateOut<NX>,
    compute_ns: u64,
    taken: &UpdateMask,
    command_seq: u64,
    clock: &PlantClock,
) -> Estimate {
    let mut e = Estimate {
        seq: m.seq,
        t_sample_ns: m.t_sample_ns,
        t_publish_ns: 0,
        n_states: NX as u32,
        updates: taken.count(),
        x_control: [0.0; MAX_STATES],
        x_now: [0.0; MAX_STATES],
        compute_ns,
        command_seq,
        update_mask: taken.mask(),
    };
    e.x_control[..NX].copy_from_slice(out.control.as_slice());
    e.x_now[..NX].copy_from_slice(out.now.as_slice());
    e.t_publish_ns = clock.now_ns();
    e
}
