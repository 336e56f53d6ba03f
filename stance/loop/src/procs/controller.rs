//! `stance controller`: between estimate and torque. Wiring: the estimate and torque channels
//! around a [`ControlLaw`] (the scenario's [`Policy`], or the bare chain's zero torque), with
//! the Newton iterations budgeted against the tick's deadline in real-time mode.

use super::{ProcArgs, ProcessFiles, WAIT_SLICE, stats::Publish};
use crate::core::records::{CONTROLLER_TIMING, after, controller_header, push_command};
use crate::core::{Failure, Role};
use nalgebra::SVector;
use serde_json::json;
use stance_common::clock::PlantClock;
use stance_common::limits::Plausible;
use stance_common::measures::histograms::Recorder;
use stance_common::measures::table::LiveTable;
use stance_common::measures::table::RowSink;
use stance_common::signals::stop_requested;
use stance_common::wire::intake::Newest;
use stance_common::wire::messages::{Estimate, MAX_INPUTS, RejectCounts, SeqTracker, Torque};
use stance_common::wire::services::{self, Receiver, Sender};
use stance_common::wire::stats::{MAX_STATUSES, Totals};
use stance_common::{Mode, Scenario};
use stance_controller::policy::{ControlLaw, Policy, ZeroTorque};
use stance_controller::solver::Unlimited;
use stance_controller::solver::budget::{
    Deadline, IterationCap, MonotonicClock, SyntheticLoad, tick_deadline_ns,
};
use stance_controller::{SolveInfo, Status};

/// Runs the controller process until SIGTERM / SIGINT.
pub fn run<const NX: usize, const NU: usize>(
    args: &ProcArgs,
    scenario: &Scenario,
) -> Result<(), Failure> {
    if args.bare {
        return solve_loop::<NX, NU, _>(args, scenario, ZeroTorque);
    }
    let policy = Policy::<NX, NU>::new(scenario, scenario.dt_s, scenario.controller.horizon)
        .map_err(|e| Failure::runtime(format!("controller: {e}")))?;
    solve_loop::<NX, NU, _>(args, scenario, policy)
}

fn solve_loop<const NX: usize, const NU: usize, L: ControlLaw<NX, NU>>(
    args: &ProcArgs,
    scenario: &Scenario,
    mut law: L,
) -> Result<(), Failure> {
    let (_rt, rt_report) = super::rt::apply(Role::Controller, &scenario.realtime);
    let node = services::node(Role::Controller.as_str(), &args.instance)?;
    let rx = Receiver::<Estimate>::new(&node, &args.instance)?;
    // Created last: the plant starts the clock once this publisher exists.
    let tx = Sender::<Torque>::new(&node, &args.instance)?;
    let mut live = Publish::new(&node, args, scenario, Role::Controller)?;
    let files = ProcessFiles::new(Role::Controller, args);
    let mut rec = Records::open(&files, scenario)?;
    let mut intake = Intake::new(scenario, args.remote_plant);
    let mut budget = Budgeting::new(args, scenario)?;
    let (mut solves, mut late_wakeups) = (0u64, 0u64);
    let mut statuses = [0u64; Status::ALL.len()];
    let last_tick = scenario.samples().saturating_sub(1) as u64;
    // `--last-tick-ends`: done once the estimator has said its last estimate is sent (its end
    // event) and the last tick is answered.
    let (mut estimator_ended, mut answered) = (false, None::<u64>);
    let ended = |estimator_ended: bool, answered: Option<u64>| {
        args.last_tick_ends && estimator_ended && answered >= Some(last_tick)
    };
    while !stop_requested() && !ended(estimator_ended, answered) {
        let woke = rx.wait(WAIT_SLICE)?;
        estimator_ended |= woke.ended;
        live.poll(
            &mut [&mut rec.solve, &mut rec.hop],
            Some(&mut rec.iter),
            || {
                let mut st = [0u64; MAX_STATUSES];
                st[..statuses.len()].copy_from_slice(&statuses);
                Totals {
                    samples: solves,
                    rejected: intake.rejects.total() + rx.foreign(),
                    statuses: st,
                    ..Totals::default()
                }
            },
        );
        let Some((e, received)) = intake.newest::<NX>(&rx, &mut rec)? else {
            continue;
        };
        late_wakeups += u64::from(woke.samples == 0);
        let (u, info) = budget.solve(&mut law, &e, &intake.clock);
        let t = torque(&e, &u, &info, &intake.clock);
        tx.send(t)?;
        rec.answered(&e, received, &t, &u, &info);
        solves += 1;
        statuses[info.status.code() as usize] += 1;
        answered = answered.max(Some(e.seq));
    }
    let mut st = serde_json::Map::new();
    for (i, s) in Status::ALL.iter().enumerate() {
        st.insert(s.as_str().into(), json!(statuses[i]));
    }
    let r = &scenario.realtime;
    let stats = json!({"solves": solves, "seq_resyncs": intake.seq.resyncs(), "saturated_commands": law.saturated(), "non_finite_commands": law.non_finite(), "dropped_warm_starts": law.dropped_warm_starts(), "skipped_stale_estimates": intake.newest.superseded(), "late_wakeups": late_wakeups, "ended_at_last_tick": ended(estimator_ended, answered), "plant_clock_offset_ns": intake.clock.offset_ns(), "statuses": st, "rejected": intake.rejects.to_json(rx.foreign()), "budgeted": budget.budgeted, "margin_ms": r.margin_ms, "synthetic_iteration_load_us": r.synthetic_iteration_load_us, "realtime": rt_report});
    let Records {
        table,
        timing,
        hop,
        solve,
        iter,
    } = rec;
    files.finish(None, table, timing, &[&hop, &solve, &iter], &stats)
}

/// The controller's table, timeline and histograms.
struct Records {
    table: LiveTable,
    timing: LiveTable,
    hop: Recorder,
    solve: Recorder,
    iter: Recorder,
}

impl Records {
    fn open(files: &ProcessFiles, scenario: &Scenario) -> Result<Self, Failure> {
        Ok(Records {
            table: files.live_table(controller_header(&scenario.model()), scenario.samples())?,
            timing: files.timing_table(&CONTROLLER_TIMING, scenario.samples())?,
            hop: Recorder::new(
                "estimate_hop",
                "estimate hop, estimator publish to controller receive, ns",
                "ns",
            )
            .windowed(),
            solve: Recorder::new("solve", "controller compute time per torque, ns", "ns")
                .windowed(),
            iter: Recorder::new("iterations", "Newton iterations per solve", "iterations")
                .windowed(),
        })
    }

    /// An estimate's line of the timeline: its publish and receive, and the publish of the
    /// torque answering it (NaN when skipped for a newer one).
    fn timeline(&mut self, e: &Estimate, received: u64, t: Option<&Torque>) {
        self.timing.push(&[
            e.seq as f64,
            after(e.t_sample_ns, e.t_publish_ns),
            after(e.t_sample_ns, received),
            t.map_or(f64::NAN, |t| after(e.t_sample_ns, t.t_publish_ns)),
        ]);
    }

    /// Estimate `e`, received at `received`, answered by torque `t` (command `u`).
    fn answered<const NU: usize>(
        &mut self,
        e: &Estimate,
        received: u64,
        t: &Torque,
        u: &SVector<f64, NU>,
        info: &SolveInfo,
    ) {
        self.timeline(e, received, Some(t));
        self.solve.record(info.solve_ns);
        self.iter.record(info.iterations as u64);
        push_command(&mut self.table, e.seq, u, info);
    }
}

/// The estimates a wake-up brings: checked, refusals counted, the newest answered.
struct Intake {
    rejects: RejectCounts,
    seq: SeqTracker,
    // What no body can do: estimates beyond it are refused (`implausible`), never solved.
    plausible: Plausible,
    // The plant's clock (another host's with --remote-plant): every time on the wire is on it.
    clock: PlantClock,
    newest: Newest<(Estimate, u64)>,
}

impl Intake {
    fn new(scenario: &Scenario, remote_plant: bool) -> Self {
        Intake {
            rejects: RejectCounts::default(),
            seq: SeqTracker::default(),
            plausible: Plausible::for_scenario(scenario),
            clock: PlantClock::new(remote_plant),
            newest: Newest::default(),
        }
    }

    /// Takes every waiting estimate; the newest accepted one with its receive time, each
    /// older one's timeline line written without an answer.
    fn newest<const NX: usize>(
        &mut self,
        rx: &Receiver<Estimate>,
        rec: &mut Records,
    ) -> Result<Option<(Estimate, u64)>, Failure> {
        while let Some(e) = rx.take()? {
            let arrival = self.clock.arrived(e.t_publish_ns);
            let received = arrival.at;
            let checked = e
                .check(NX, self.seq.last(), received)
                .and_then(|()| self.plausible.estimate(&e));
            if !self.seq.admit(e.seq, checked, &mut self.rejects) {
                continue;
            }
            self.clock.accepted(e.t_publish_ns, arrival);
            rec.hop.record(received.saturating_sub(e.t_publish_ns));
            if let Some((old, at)) = self.newest.offer((e, received)) {
                rec.timeline(&old, at, None);
            }
        }
        Ok(self.newest.take())
    }
}

/// How many Newton iterations a solve may take: a recorded cap (`stance replay`), the tick's
/// deadline (real-time mode with `[realtime] budget`), or no limit.
struct Budgeting {
    caps: std::collections::HashMap<u64, usize>,
    budgeted: bool,
    deadline: Deadline<MonotonicClock>,
    dt_ns: u64,
    margin_ns: u64,
    spin_ns: u64,
}

impl Budgeting {
    fn new(args: &ProcArgs, scenario: &Scenario) -> Result<Self, Failure> {
        let r = &scenario.realtime;
        Ok(Budgeting {
            caps: args
                .iteration_caps
                .as_deref()
                .map(load_caps)
                .transpose()?
                .unwrap_or_default(),
            budgeted: args.mode == Mode::Realtime && r.budget,
            deadline: Deadline::new(MonotonicClock, 0.0),
            dt_ns: (scenario.dt_s * 1e9).round() as u64,
            margin_ns: (r.margin_ms * 1e6).round() as u64,
            spin_ns: (r.synthetic_iteration_load_us * 1e3).round() as u64,
        })
    }

    /// The command answering estimate `e`, within its budget.
    fn solve<const NX: usize, const NU: usize, L: ControlLaw<NX, NU>>(
        &mut self,
        law: &mut L,
        e: &Estimate,
        clock: &PlantClock,
    ) -> (SVector<f64, NU>, SolveInfo) {
        let x = e.control_state::<NX>();
        let spin = self.spin_ns;
        if let Some(&cap) = self.caps.get(&e.seq) {
            law.compute_with_budget(&x, &mut SyntheticLoad::new(&mut IterationCap(cap), spin))
        } else if self.budgeted {
            let due = tick_deadline_ns(e.t_sample_ns, self.dt_ns, self.margin_ns);
            self.deadline.deadline_ns = clock.local_of(due);
            law.compute_with_budget(&x, &mut SyntheticLoad::new(&mut self.deadline, spin))
        } else {
            law.compute_with_budget(&x, &mut SyntheticLoad::new(&mut Unlimited, spin))
        }
    }
}

/// `seq,iterations` lines (`--iteration-caps`, written by `stance replay`).
fn load_caps(path: &std::path::Path) -> Result<std::collections::HashMap<u64, usize>, Failure> {
    let text = std::fs::read_to_string(path).map_err(Failure::io(path))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            let bad = || {
                Failure::usage(format!(
                    "{} line {}: `{l}`: expected `seq,iterations` (two unsigned integers)",
                    path.display(),
                    i + 1
                ))
            };
            let (a, b) = l.split_once(',').ok_or_else(bad)?;
            Ok((
                a.trim().parse().map_err(|_| bad())?,
                b.trim().parse().map_err(|_| bad())?,
            ))
        })
        .collect()
}

/// The torque answering estimate `e`, stamped last with its publish time.
fn torque<const NU: usize>(
    e: &Estimate,
    u: &SVector<f64, NU>,
    info: &SolveInfo,
    clock: &PlantClock,
) -> Torque {
    let mut t = Torque {
        seq: e.seq,
        t_sample_ns: e.t_sample_ns,
        t_publish_ns: 0,
        n_inputs: NU as u32,
        status: info.status.code(),
        torque_nm: [0.0; MAX_INPUTS],
        iterations: info.iterations as u32,
        reserved: 0,
        solve_ns: info.solve_ns,
        objective: info.objective,
    };
    t.set_command(u);
    t.t_publish_ns = clock.now_ns();
    t
}
