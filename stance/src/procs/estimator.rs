//! `stance estimator`: Kalman filter with delay prediction between measurement and estimate.

use super::plant::reject_json;
use super::{ProcArgs, write_json};
use crate::Failure;
use crate::records::{estimator_header, push_estimate};
use crate::signals::stop_requested;
use nalgebra::SVector;
use serde_json::json;
use stance_common::Scenario;
use stance_common::histograms::Recorder;
use stance_common::messages::{
    Estimate, MAX_STATES, Measurement, RejectCounts, Torque, monotonic_ns,
};
use stance_common::services::{self, Receiver, Sender};
use stance_estimator::DelayKalman;
use std::time::Instant;

/// Runs the estimator process until SIGTERM / SIGINT.
pub fn run<const NX: usize, const NU: usize>(
    args: &ProcArgs,
    scenario: &Scenario,
) -> Result<(), Failure> {
    let model = scenario.model();
    let (_rt, rt_report) = crate::rt::apply(
        "estimator",
        &scenario.realtime,
        &scenario.realtime.estimator,
    );
    let mut h_hop = Recorder::new(
        "measurement_hop",
        "measurement hop, plant publish to estimator receive, ns",
        "ns",
    );
    let mut h_compute = Recorder::new(
        "compute",
        "estimator compute time per measurement, ns",
        "ns",
    );
    let mut est = DelayKalman::<NX, NU>::new(
        scenario,
        stance_estimator::Filtering::for_controller(scenario.controller.kind),
    )
    .map_err(|e| Failure::runtime(format!("estimator: {e}")))?;
    let node = services::node("estimator", &args.instance)?;
    let tx = Sender::<Estimate>::new(&node, &args.instance)?;
    let torque = Receiver::<Torque>::new(&node, &args.instance)?;
    // Created last: the plant starts the clock once this subscriber exists.
    let rx = Receiver::<Measurement>::new(&node, &args.instance)?;
    let mut table = super::live_table(
        args,
        "estimator",
        estimator_header(&model),
        scenario.samples(),
    )?;
    let (mut rejects, mut torque_rejects) = (RejectCounts::default(), RejectCounts::default());
    let (mut last_seq, mut last_torque) = (None::<u64>, None::<u64>);
    let (mut updates, mut published, mut peer_deaths, mut late_wakeups) = (0u64, 0u64, 0u64, 0u64);
    while !stop_requested() {
        let w = rx.wait(super::WAIT_SLICE)?;
        if w.peer_died {
            peer_deaths += 1;
        }
        while let Some(t) = torque.take()? {
            match t.check(NU, last_torque, monotonic_ns()) {
                Err(r) => torque_rejects.count(r),
                Ok(()) => {
                    last_torque = Some(t.seq);
                    est.record_command(t.seq, SVector::from_fn(|i, _| t.torque_nm[i]));
                }
            }
        }
        let mut newest = None;
        while let Some(m) = rx.take()? {
            let received = monotonic_ns();
            if let Err(r) = m.check(NX, NU, last_seq, received) {
                rejects.count(r);
                continue;
            }
            last_seq = Some(m.seq);
            h_hop.record(received.saturating_sub(m.t_publish_ns));
            let t0 = Instant::now();
            let y = SVector::<f64, NX>::from_fn(|i, _| m.y[i]);
            let a = SVector::<f64, NU>::from_fn(|i, _| m.applied_torque_nm[i]);
            let out = if args.bare {
                stance_estimator::EstimateOut {
                    now: y,
                    control: y,
                    delayed: y,
                }
            } else {
                est.update(m.seq, &y, &a)
            };
            let ns = t0.elapsed().as_nanos() as u64;
            h_compute.record(ns);
            push_estimate(&mut table, m.seq, &out.now, &out.control, ns);
            updates += 1;
            newest = Some((m, out, ns));
        }
        if newest.is_some() && w.samples == 0 {
            late_wakeups += 1;
        }
        if let Some((m, out, ns)) = newest {
            let mut e = Estimate {
                seq: m.seq,
                t_sample_ns: m.t_sample_ns,
                t_publish_ns: 0,
                n_states: NX as u32,
                reserved: 0,
                x_control: [0.0; MAX_STATES],
                x_now: [0.0; MAX_STATES],
                compute_ns: ns,
            };
            e.x_control[..NX].copy_from_slice(out.control.as_slice());
            e.x_now[..NX].copy_from_slice(out.now.as_slice());
            e.t_publish_ns = monotonic_ns();
            tx.send(e)?;
            published += 1;
        }
    }
    let written = super::finish_table(table);
    let histograms = super::save_histograms(args, "estimator", &[&h_hop, &h_compute]);
    let stats = write_json(
        args,
        "estimator",
        &json!({"updates": updates, "published": published, "peer_deaths_seen": peer_deaths, "late_wakeups": late_wakeups, "rejected_measurements": reject_json(&rejects), "rejected_torques": reject_json(&torque_rejects), "realtime": rt_report}),
    );
    super::outcome("estimator", None, written, histograms, stats)
}
