//! `stance controller`: the control law between estimate and torque, with the Newton
//! iterations budgeted against the tick's deadline in real-time mode.

use super::plant::reject_json;
use super::{Mode, ProcArgs, write_json};
use crate::Failure;
use crate::records::{controller_header, push_command};
use crate::signals::stop_requested;
use nalgebra::SVector;
use serde_json::json;
use stance_common::Scenario;
use stance_common::histograms::Recorder;
use stance_common::messages::{Estimate, MAX_INPUTS, RejectCounts, Torque, monotonic_ns};
use stance_common::services::{self, Receiver, Sender};
use stance_controller::policy::Policy;
use stance_controller::solver::budget::{Budget, Deadline, MonotonicClock};
use stance_controller::{SolveInfo, Status};

/// Benchmarking aid: busy work at the end of every iteration, counted as iteration cost by
/// the budget it wraps (or by nothing, without a budget).
pub struct SyntheticLoad<'a, B: Budget> {
    /// The gate being loaded.
    pub inner: &'a mut B,
    /// Work per iteration, ns.
    pub spin_ns: u64,
}

impl<B: Budget> Budget for SyntheticLoad<'_, B> {
    fn start(&mut self) {
        self.inner.start()
    }
    fn allows_iteration(&mut self, done: usize) -> bool {
        self.inner.allows_iteration(done)
    }
    fn iteration_done(&mut self, index: usize) {
        if self.spin_ns > 0 {
            let until = monotonic_ns() + self.spin_ns;
            while monotonic_ns() < until {
                std::hint::spin_loop();
            }
        }
        self.inner.iteration_done(index)
    }
}

/// Runs the controller process until SIGTERM / SIGINT.
pub fn run<const NX: usize, const NU: usize>(
    args: &ProcArgs,
    scenario: &Scenario,
) -> Result<(), Failure> {
    let model = scenario.model();
    let (_rt, rt_report) = crate::rt::apply(
        "controller",
        &scenario.realtime,
        &scenario.realtime.controller,
    );
    let mut policy = Policy::<NX, NU>::new(scenario, scenario.dt_s, scenario.controller.horizon)
        .map_err(|e| Failure::runtime(format!("controller: {e}")))?;
    let node = services::node("controller", &args.instance)?;
    let rx = Receiver::<Estimate>::new(&node, &args.instance)?;
    // Created last: the plant starts the clock once this publisher exists.
    let tx = Sender::<Torque>::new(&node, &args.instance)?;
    let mut table = super::live_table(
        args,
        "controller",
        controller_header(&model),
        scenario.samples(),
    )?;
    let mut h_hop = Recorder::new(
        "estimate_hop",
        "estimate hop, estimator publish to controller receive, ns",
        "ns",
    );
    let mut h_solve = Recorder::new("solve", "controller compute time per torque, ns", "ns");
    let mut h_iter = Recorder::new("iterations", "Newton iterations per solve", "iterations");
    let mut rejects = RejectCounts::default();
    let mut last_seq = None::<u64>;
    let (mut solves, mut skipped, mut late_wakeups) = (0u64, 0u64, 0u64);
    let mut statuses = [0u64; Status::ALL.len()];
    let dt_ns = (scenario.dt_s * 1e9).round() as u64;
    let margin_ns = (scenario.realtime.margin_ms * 1e6).round() as u64;
    let budgeted = args.mode == Mode::Realtime && scenario.realtime.budget;
    let spin_ns = (scenario.realtime.synthetic_iteration_load_us * 1e3).round() as u64;
    let mut deadline = Deadline::new(MonotonicClock, 0.0);
    let mut unlimited = stance_controller::solver::Unlimited;
    while !stop_requested() {
        let woke = rx.wait(super::WAIT_SLICE)?;
        let mut newest = None;
        while let Some(e) = rx.take()? {
            let received = monotonic_ns();
            match e.check(NX, last_seq, received) {
                Err(r) => rejects.count(r),
                Ok(()) => {
                    last_seq = Some(e.seq);
                    h_hop.record(received.saturating_sub(e.t_publish_ns));
                    if newest.is_some() {
                        skipped += 1;
                    }
                    newest = Some(e);
                }
            }
        }
        let Some(e) = newest else { continue };
        if woke.samples == 0 {
            late_wakeups += 1;
        }
        let x = SVector::<f64, NX>::from_fn(|i, _| e.x_control[i]);
        let (u, info): (SVector<f64, NU>, SolveInfo) = if args.bare {
            (
                SVector::zeros(),
                SolveInfo {
                    status: Status::Converged,
                    iterations: 0,
                    decrement: 0.0,
                    objective: f64::NAN,
                    solve_ns: 0,
                },
            )
        } else if budgeted {
            deadline.deadline_ns = (e.t_sample_ns + dt_ns).saturating_sub(margin_ns);
            policy.compute_with_budget(
                &x,
                &mut SyntheticLoad {
                    inner: &mut deadline,
                    spin_ns,
                },
            )
        } else {
            policy.compute_with_budget(
                &x,
                &mut SyntheticLoad {
                    inner: &mut unlimited,
                    spin_ns,
                },
            )
        };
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
        t.t_publish_ns = monotonic_ns();
        tx.send(t)?;
        h_solve.record(info.solve_ns);
        h_iter.record(info.iterations as u64);
        push_command(&mut table, e.seq, &u, &info);
        solves += 1;
        statuses[info.status.code() as usize] += 1;
    }
    let written = super::finish_table(table);
    let histograms = super::save_histograms(args, "controller", &[&h_hop, &h_solve, &h_iter]);
    let mut st = serde_json::Map::new();
    for (i, s) in Status::ALL.iter().enumerate() {
        st.insert(s.as_str().into(), json!(statuses[i]));
    }
    let stats = write_json(
        args,
        "controller",
        &json!({"solves": solves, "skipped_stale_estimates": skipped, "late_wakeups": late_wakeups, "statuses": st, "rejected": reject_json(&rejects), "budgeted": budgeted, "margin_ms": scenario.realtime.margin_ms, "synthetic_iteration_load_us": scenario.realtime.synthetic_iteration_load_us, "realtime": rt_report}),
    );
    super::outcome("controller", None, written, histograms, stats)
}
