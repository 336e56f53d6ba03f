//! `stance controller`: the control law between estimate and torque.

use super::plant::reject_json;
use super::{ProcArgs, write_json};
use crate::Failure;
use crate::records::{controller_header, push_command};
use crate::signals::stop_requested;
use crate::table::Table;
use nalgebra::SVector;
use serde_json::json;
use stance_common::Scenario;
use stance_common::messages::{Estimate, MAX_INPUTS, RejectCounts, Torque, monotonic_ns};
use stance_common::services::{self, Receiver, Sender};
use stance_controller::Status;
use stance_controller::policy::Policy;
use std::time::Duration;

/// Runs the controller process until SIGTERM / SIGINT.
pub fn run<const NX: usize, const NU: usize>(
    args: &ProcArgs,
    scenario: &Scenario,
) -> Result<(), Failure> {
    let model = scenario.model();
    let mut policy = Policy::<NX, NU>::new(scenario, scenario.dt_s, scenario.controller.horizon)
        .map_err(|e| Failure::runtime(format!("controller: {e}")))?;
    let node = services::node("controller", &args.instance)?;
    let rx = Receiver::<Estimate>::new(&node, &args.instance)?;
    // Created last: the plant starts the clock once this publisher exists.
    let tx = Sender::<Torque>::new(&node, &args.instance)?;
    let mut table = Table::with_capacity(controller_header(&model), scenario.samples());
    let mut rejects = RejectCounts::default();
    let mut last_seq = None::<u64>;
    let (mut solves, mut skipped) = (0u64, 0u64);
    let mut statuses = [0u64; Status::ALL.len()];
    while !stop_requested() {
        rx.wait(Duration::from_millis(100))?;
        let mut newest = None;
        while let Some(e) = rx.take()? {
            match e.check(NX, last_seq, monotonic_ns()) {
                Err(r) => rejects.count(r),
                Ok(()) => {
                    last_seq = Some(e.seq);
                    if newest.is_some() {
                        skipped += 1;
                    }
                    newest = Some(e);
                }
            }
        }
        let Some(e) = newest else { continue };
        let x = SVector::<f64, NX>::from_fn(|i, _| e.x_control[i]);
        let (u, info) = policy.compute(&x);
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
        push_command(&mut table, e.seq, &u, &info);
        solves += 1;
        statuses[info.status.code() as usize] += 1;
    }
    let path = args.out.join("controller.csv");
    table
        .write_csv(&path)
        .map_err(|e| Failure::runtime(format!("{}: {e}", path.display())))?;
    let mut st = serde_json::Map::new();
    for (i, s) in Status::ALL.iter().enumerate() {
        st.insert(s.as_str().into(), json!(statuses[i]));
    }
    write_json(
        args,
        "controller.json",
        &json!({"solves": solves, "skipped_stale_estimates": skipped, "statuses": st, "rejected": reject_json(&rejects)}),
    )
}
