//! `stance controller`: between estimate and torque. Wiring: the estimate and torque channels
//! around a [`ControlLaw`] (the scenario's [`Policy`], or the bare chain's zero torque), with
//! the Newton iterations budgeted against the tick's deadline in real-time mode.

use super::{ProcArgs, ProcessFiles, WAIT_SLICE, stats::Publish};
use crate::core::records::{CONTROLLER_TIMING, after, controller_header, push_command};
use crate::core::{Failure, Role};
use nalgebra::SVector;
use serde_json::json;
use stance_common::clock::PlantClock;
use stance_common::histograms::Recorder;
use stance_common::limits::Plausible;
use stance_common::messages::{Estimate, MAX_INPUTS, RejectCounts, SeqTracker, Torque};
use stance_common::services::{self, Receiver, Sender};
use stance_common::signals::stop_requested;
use stance_common::stats::{MAX_STATUSES, Totals};
use stance_common::table::RowSink;
use stance_common::{Mode, Scenario};
use stance_controller::policy::{ControlLaw, Policy, ZeroTorque};
use stance_controller::solver::Unlimited;
use stance_controller::solver::budget::{Deadline, IterationCap, MonotonicClock, SyntheticLoad};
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
    let r = &scenario.realtime;
    let (_rt, rt_report) = super::rt::apply(Role::Controller, r);
    let node = services::node(Role::Controller.as_str(), &args.instance)?;
    let rx = Receiver::<Estimate>::new(&node, &args.instance)?;
    // Created last: the plant starts the clock once this publisher exists.
    let tx = Sender::<Torque>::new(&node, &args.instance)?;
    let mut live = Publish::new(&node, args, scenario, Role::Controller)?;
    let files = ProcessFiles::new(Role::Controller, args);
    let mut table = files.live_table(controller_header(&scenario.model()), scenario.samples())?;
    let mut timing = files.timing_table(&CONTROLLER_TIMING, scenario.samples())?;
    // An estimate's line of the timeline: its publish and receive, and the publish of the
    // torque answering it (NaN when skipped for a newer one).
    let timeline = |e: &Estimate, received: u64, t: Option<&Torque>| {
        [
            e.seq as f64,
            after(e.t_sample_ns, e.t_publish_ns),
            after(e.t_sample_ns, received),
            t.map_or(f64::NAN, |t| after(e.t_sample_ns, t.t_publish_ns)),
        ]
    };
    let mut h_hop = Recorder::new(
        "estimate_hop",
        "estimate hop, estimator publish to controller receive, ns",
        "ns",
    )
    .windowed();
    let mut h_solve =
        Recorder::new("solve", "controller compute time per torque, ns", "ns").windowed();
    let mut h_iter =
        Recorder::new("iterations", "Newton iterations per solve", "iterations").windowed();
    let mut rejects = RejectCounts::default();
    // What no body can do: estimates beyond it are refused (`implausible`), never solved.
    let plausible = Plausible::for_scenario(scenario);
    let mut seq = SeqTracker::default();
    let (mut solves, mut skipped, mut late_wakeups) = (0u64, 0u64, 0u64);
    let mut statuses = [0u64; Status::ALL.len()];
    let dt_ns = (scenario.dt_s * 1e9).round() as u64;
    let margin_ns = (r.margin_ms * 1e6).round() as u64;
    let budgeted = args.mode == Mode::Realtime && r.budget;
    let spin_ns = (r.synthetic_iteration_load_us * 1e3).round() as u64;
    let mut deadline = Deadline::new(MonotonicClock, 0.0);
    // The plant's clock (another host's with --remote-plant): every time on the wire is on it.
    let mut clock = PlantClock::new(args.remote_plant);
    let caps = args
        .iteration_caps
        .as_deref()
        .map(load_caps)
        .transpose()?
        .unwrap_or_default();
    while !stop_requested() {
        let woke = rx.wait(WAIT_SLICE)?;
        live.poll(&mut [&mut h_solve, &mut h_hop], Some(&mut h_iter), || {
            let mut st = [0u64; MAX_STATUSES];
            st[..statuses.len()].copy_from_slice(&statuses);
            Totals {
                samples: solves,
                rejected: rejects.total() + rx.foreign(),
                statuses: st,
                ..Totals::default()
            }
        });
        let mut newest = None;
        while let Some(e) = rx.take()? {
            let arrival = clock.arrived(e.t_publish_ns);
            let received = arrival.at;
            match e
                .check(NX, seq.last(), received)
                .and_then(|()| plausible.estimate(&e))
            {
                Err(r) => {
                    rejects.count(r);
                    seq.refused(r);
                }
                Ok(()) => {
                    clock.accepted(e.t_publish_ns, arrival);
                    seq.accepted(e.seq);
                    h_hop.record(received.saturating_sub(e.t_publish_ns));
                    if let Some((old, at)) = &newest {
                        skipped += 1;
                        timing.push(&timeline(old, *at, None));
                    }
                    newest = Some((e, received));
                }
            }
        }
        let Some((e, received)) = newest else {
            continue;
        };
        if woke.samples == 0 {
            late_wakeups += 1;
        }
        let x = SVector::<f64, NX>::from_fn(|i, _| e.x_control[i]);
        let (u, info) = if let Some(&cap) = caps.get(&e.seq) {
            law.compute_with_budget(&x, &mut SyntheticLoad::new(&mut IterationCap(cap), spin_ns))
        } else if budgeted {
            deadline.deadline_ns = clock.local_of(
                e.t_sample_ns
                    .saturating_add(dt_ns)
                    .saturating_sub(margin_ns),
            );
            law.compute_with_budget(&x, &mut SyntheticLoad::new(&mut deadline, spin_ns))
        } else {
            law.compute_with_budget(&x, &mut SyntheticLoad::new(&mut Unlimited, spin_ns))
        };
        let t = torque(&e, &u, &info, &clock);
        tx.send(t)?;
        timing.push(&timeline(&e, received, Some(&t)));
        h_solve.record(info.solve_ns);
        h_iter.record(info.iterations as u64);
        push_command(&mut table, e.seq, &u, &info);
        solves += 1;
        statuses[info.status.code() as usize] += 1;
    }
    let mut st = serde_json::Map::new();
    for (i, s) in Status::ALL.iter().enumerate() {
        st.insert(s.as_str().into(), json!(statuses[i]));
    }
    let stats = json!({"solves": solves, "seq_resyncs": seq.resyncs(), "saturated_commands": law.saturated(), "non_finite_commands": law.non_finite(), "dropped_warm_starts": law.dropped_warm_starts(), "skipped_stale_estimates": skipped, "late_wakeups": late_wakeups, "plant_clock_offset_ns": clock.offset_ns(), "statuses": st, "rejected": rejects.to_json(rx.foreign()), "budgeted": budgeted, "margin_ms": r.margin_ms, "synthetic_iteration_load_us": r.synthetic_iteration_load_us, "realtime": rt_report});
    files.finish(None, table, timing, &[&h_hop, &h_solve, &h_iter], &stats)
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
    t.torque_nm[..NU].copy_from_slice(u.as_slice());
    t.t_publish_ns = clock.now_ns();
    t
}
