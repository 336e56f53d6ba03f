//! `stance estimator`: between measurement and estimate. Wiring: the measurement, torque and
//! estimate channels around a [`StateEstimator`] (the Kalman filter with delay prediction,
//! or the bare chain's pass-through).

use super::{ProcArgs, ProcessFiles, WAIT_SLICE, stats::Publish};
use crate::core::records::{ESTIMATOR_TIMING, after, estimator_header, push_estimate};
use crate::core::{Failure, Role};
use serde_json::json;
use stance_common::Scenario;
use stance_common::body::FallWatch;
use stance_common::clock::PlantClock;
use stance_common::limits::{Plausible, TorqueLimit};
use stance_common::measures::histograms::Recorder;
use stance_common::measures::table::{LiveTable, RowSink};
use stance_common::signals::stop_requested;
use stance_common::wire::intake::{Newest, PeerDeaths};
use stance_common::wire::messages::{
    Estimate, MAX_STATES, Measurement, NO_COMMAND, RejectCounts, SeqTracker, Torque, UpdateMask,
};
use stance_common::wire::services::{self, Receiver, Sender};
use stance_common::wire::stats::{MissEvents, Totals};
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
    let (_rt, rt_report) = super::rt::apply(Role::Estimator, &scenario.realtime);
    let node = services::node(Role::Estimator.as_str(), &args.instance)?;
    let tx = Sender::<Estimate>::new(&node, &args.instance)?;
    let torque = Receiver::<Torque>::new(&node, &args.instance)?;
    // Created last: the plant starts the clock once this subscriber exists.
    let rx = Receiver::<Measurement>::new(&node, &args.instance)?;
    let mut live = Publish::new(&node, args, scenario, Role::Estimator)?;
    let files = ProcessFiles::new(Role::Estimator, args);
    let mut rec = Records::open(&files, scenario)?;
    let mut intake = Intake::<NU>::new(scenario, args.remote_plant);
    let mut deaths = PeerDeaths::default();
    let mut published = 0u64;
    let last_tick = scenario.samples().saturating_sub(1) as u64;
    let (mut ended_at_last_tick, mut previous) = (false, None::<u64>);
    while !stop_requested() && !ended_at_last_tick {
        let w = rx.wait(WAIT_SLICE)?;
        deaths.claim(w.peer_died, || services::has_dead_peer(&rx.services.0));
        intake.commands(&torque, &mut est)?;
        if let Some(((m, received), out, ns)) = intake.measurements(&rx, &mut est, &mut rec)? {
            intake.late_wakeups += u64::from(w.samples == 0);
            let e = estimate(
                &m,
                &out,
                ns,
                &intake.taken,
                intake.command_seq,
                &intake.clock,
            );
            tx.send(e)?;
            rec.timeline(&(m, received), Some(&e));
            published += 1;
            // The last tick, reached tick by tick (a hostile sample far ahead, taken on a
            // resynchronisation, is no end).
            let in_step = e.update_mask & 2 != 0 || previous == m.seq.checked_sub(1);
            ended_at_last_tick = args.last_tick_ends && m.seq >= last_tick && in_step;
            previous = Some(m.seq);
        }
        live.poll(&mut [&mut rec.compute, &mut rec.hop], None, || Totals {
            samples: intake.updates,
            misses: Some(intake.miss_events.misses),
            miss_events: Some(intake.miss_events.events),
            rejected: intake.rejects.total()
                + intake.torque_rejects.total()
                + rx.foreign()
                + torque.foreign(),
            ..Totals::default()
        });
    }
    if ended_at_last_tick {
        // The controller's cue: its last estimate has been sent.
        let _ = tx.end();
    }
    let i = &intake;
    let stats = json!({"updates": i.updates, "seq_resyncs": i.seq.resyncs() + i.torque_seq.resyncs(), "gated_measurements": est.gated(), "reinitialisations": est.reinitialised(), "published": published, "reported_misses": i.reported_misses, "fell_at_tick": i.fall.fell_at(), "peer_deaths_seen": deaths.confirmed, "unconfirmed_dead_events": deaths.unconfirmed, "late_wakeups": i.late_wakeups, "ended_at_last_tick": ended_at_last_tick, "plant_clock_offset_ns": i.clock.offset_ns(), "rejected_measurements": i.rejects.to_json(rx.foreign()), "rejected_torques": i.torque_rejects.to_json(torque.foreign()), "realtime": rt_report});
    let Records {
        table,
        timing,
        hop,
        compute,
    } = rec;
    files.finish(None, table, timing, &[&hop, &compute], &stats)
}

/// The estimator's table, timeline and histograms.
struct Records {
    table: LiveTable,
    timing: LiveTable,
    hop: Recorder,
    compute: Recorder,
}

impl Records {
    fn open(files: &ProcessFiles, scenario: &Scenario) -> Result<Self, Failure> {
        Ok(Records {
            table: files.live_table(estimator_header(&scenario.model()), scenario.samples())?,
            timing: files.timing_table(&ESTIMATOR_TIMING, scenario.samples())?,
            hop: Recorder::new(
                "measurement_hop",
                "measurement hop, plant publish to estimator receive, ns",
                "ns",
            )
            .windowed(),
            compute: Recorder::new(
                "compute",
                "estimator compute time per measurement, ns",
                "ns",
            )
            .windowed(),
        })
    }

    /// A measurement's line of the timeline: its publish and receive, and the publish of the
    /// estimate answering it (NaN when a newer one was answered instead).
    fn timeline(&mut self, m: &(Measurement, u64), e: Option<&Estimate>) {
        let (m, received) = m;
        self.timing.push(&[
            m.seq as f64,
            after(m.t_sample_ns, m.t_publish_ns),
            after(m.t_sample_ns, *received),
            e.map_or(f64::NAN, |e| after(m.t_sample_ns, e.t_publish_ns)),
        ]);
    }
}

/// A measurement taken with its receive time, the filter's output and its compute time.
type Update<const NX: usize> = ((Measurement, u64), EstimateOut<NX>, u64);

/// What a wake-up brings the estimator: commands (the efference copy) and measurements,
/// checked and counted; every accepted measurement updates the filter, the newest is answered.
struct Intake<const NU: usize> {
    rejects: RejectCounts,
    torque_rejects: RejectCounts,
    seq: SeqTracker,
    torque_seq: SeqTracker,
    // The newest command taken (its tick), what each estimate reports as `command_seq`
    // (not `torque_seq.last()`, which a resynchronisation clears).
    command_seq: u64,
    // Measurements taken in this wake: how many, and which (a buffer that overflows while it
    // is drained leaves a gap).
    taken: UpdateMask,
    // The plant's clock (another host's with --remote-plant): every time on the wire is on it.
    clock: PlantClock,
    // Where the body fell: the first tick of a run of filtered states (so of validated
    // measurements) with a joint beyond 90°, lasting 50 ms: what an external plant's run
    // reports, from the measurements. One absurd sample is no fall.
    fall: FallWatch,
    // What no body can do: measurements beyond it are refused (`implausible`).
    plausible: Plausible,
    // The plant saturates every command to the limits: so does the efference copy.
    limit: TorqueLimit<NU>,
    miss_events: MissEvents,
    updates: u64,
    reported_misses: u64,
    late_wakeups: u64,
}

impl<const NU: usize> Intake<NU> {
    fn new(scenario: &Scenario, remote_plant: bool) -> Self {
        Intake {
            rejects: RejectCounts::default(),
            torque_rejects: RejectCounts::default(),
            seq: SeqTracker::default(),
            torque_seq: SeqTracker::default(),
            command_seq: NO_COMMAND,
            taken: UpdateMask::default(),
            clock: PlantClock::new(remote_plant),
            fall: FallWatch::new(NU, scenario.dt_s),
            plausible: Plausible::for_scenario(scenario),
            limit: TorqueLimit::<NU>::for_scenario(scenario),
            miss_events: MissEvents::default(),
            updates: 0,
            reported_misses: 0,
            late_wakeups: 0,
        }
    }

    /// Takes every buffered torque into the estimator's record of the commands in the motor
    /// pathway (the efference copy), refusing bad ones and saturating the others to the
    /// torque limits as the plant does; `command_seq` becomes the tick the newest answers.
    fn commands<const NX: usize, E: StateEstimator<NX, NU>>(
        &mut self,
        torque: &Receiver<Torque>,
        est: &mut E,
    ) -> Result<(), Failure> {
        while let Some(t) = torque.take()? {
            let checked = t.check(NU, self.torque_seq.last(), self.clock.now_ns());
            if self
                .torque_seq
                .admit(t.seq, checked, &mut self.torque_rejects)
            {
                est.record_command(t.seq, self.limit.apply(t.command::<NU>()));
                self.command_seq = t.seq;
            }
        }
        Ok(())
    }

    /// Takes every waiting measurement: each accepted one updates the filter; the newest is
    /// returned to answer, each older one's timeline line written without an answer.
    fn measurements<const NX: usize, E: StateEstimator<NX, NU>>(
        &mut self,
        rx: &Receiver<Measurement>,
        est: &mut E,
        rec: &mut Records,
    ) -> Result<Option<Update<NX>>, Failure> {
        let mut newest = Newest::<Update<NX>>::default();
        self.taken.clear();
        while let Some(m) = rx.take()? {
            let arrival = self.clock.arrived(m.t_publish_ns);
            let received = arrival.at;
            let checked = m
                .check(NX, NU, self.seq.last(), received)
                .and_then(|()| self.plausible.measurement(&m));
            if !self.seq.admit(m.seq, checked, &mut self.rejects) {
                continue;
            }
            self.clock.accepted(m.t_publish_ns, arrival);
            rec.hop.record(received.saturating_sub(m.t_publish_ns));
            let t0 = Instant::now();
            let out = est.update(m.seq, &m.outputs::<NX>(), &m.applied::<NU>());
            let ns = t0.elapsed().as_nanos() as u64;
            rec.compute.record(ns);
            self.miss_events.tick(m.missed());
            push_estimate(
                &mut rec.table,
                m.seq,
                &out.now,
                &out.control,
                ns,
                m.missed(),
            );
            self.updates += 1;
            self.taken.took(m.seq);
            self.reported_misses += u64::from(m.missed());
            self.fall.observe(m.seq, out.delayed.as_slice());
            if let Some((old, ..)) = newest.offer(((m, received), out, ns)) {
                rec.timeline(&old, None);
            }
        }
        Ok(newest.take())
    }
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
    e.set_states(&out.control, &out.now);
    e.t_publish_ns = clock.now_ns();
    e
}
