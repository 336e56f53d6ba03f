//! What each role records per tick (the columns of `<role>.csv`), shared by the processes and
//! `stance simulate`.

use nalgebra::SVector;
use stance_common::Model;
use stance_common::measures::table::{RowSink, unit_suffix};
use stance_controller::SolveInfo;
use stance_plant::Tick;

/// Plant table columns.
pub fn plant_header(model: &Model) -> Vec<String> {
    let mut h = vec!["k".to_string(), "t_s".to_string()];
    for s in model.states() {
        h.push(format!("true_{}_{}", s.name, unit_suffix(s.unit)));
    }
    for s in model.states() {
        h.push(format!("meas_{}_{}", s.name, unit_suffix(s.unit)));
    }
    for u in model.inputs() {
        h.push(format!("applied_{}_nm", u.name));
    }
    for u in model.inputs() {
        h.push(format!("disturbance_{}_nm", u.name));
    }
    for u in model.inputs() {
        h.push(format!("external_{}_nm", u.name));
    }
    h.extend(["cop_m", "com_m", "deadline_miss", "torque_latency_ns"].map(String::from));
    h
}

/// The bare chain's plant table: it has no body, so the tick and the miss flag.
pub fn bare_plant_header(_model: &Model) -> Vec<String> {
    vec!["k".into(), "deadline_miss".into()]
}

/// Records the bare chain's view of a tick (see [`bare_plant_header`]).
pub fn push_bare_plant<const NX: usize, const NU: usize>(
    t: &mut dyn RowSink,
    tick: &Tick<NX, NU>,
    _dt_s: f64,
    miss: bool,
    _latency_ns: f64,
) {
    t.push(&[tick.k as f64, if miss { 1.0 } else { 0.0 }]);
}

/// Estimator table columns.
pub fn estimator_header(model: &Model) -> Vec<String> {
    let mut h = vec!["k".to_string()];
    for s in model.states() {
        h.push(format!("est_{}_{}", s.name, unit_suffix(s.unit)));
    }
    for s in model.states() {
        h.push(format!("pred_{}_{}", s.name, unit_suffix(s.unit)));
    }
    h.push("estimator_ns".into());
    // The miss the measurement reported (`answered_seq`, since protocol v2): how misses are counted
    // when the plant is an external program and there is no plant table.
    h.push("reported_miss".into());
    h
}

/// Controller table columns.
pub fn controller_header(model: &Model) -> Vec<String> {
    let mut h = vec!["k".to_string()];
    for u in model.inputs() {
        h.push(format!("command_{}_nm", u.name));
    }
    h.extend(["status", "iterations", "solve_ns", "objective"].map(String::from));
    h
}

/// The plant's timeline per tick (`plant.timing.csv`), ns after `t_sample` of tick `k`:
/// its wake-up, its measurement's publish; and the arrival of the torque answering tick
/// `k − 1`, ns after that tick's `t_sample` (NaN on a miss).
pub const PLANT_TIMING: [&str; 5] = [
    "k",
    "wake_ns",
    "measurement_publish_ns",
    "answer_arrival_ns",
    "deadline_miss",
];
/// The estimator's timeline per measurement taken (`estimator.timing.csv`), ns after the
/// measurement's `t_sample`; `estimate_publish_ns` is NaN when a newer measurement was taken
/// in the same wake-up (only the newest is answered).
pub const ESTIMATOR_TIMING: [&str; 4] = [
    "k",
    "measurement_publish_ns",
    "measurement_receive_ns",
    "estimate_publish_ns",
];
/// The controller's timeline per estimate taken (`controller.timing.csv`), ns after the
/// estimate's `t_sample`; `torque_publish_ns` is NaN for an estimate skipped for a newer one.
pub const CONTROLLER_TIMING: [&str; 4] = [
    "k",
    "estimate_publish_ns",
    "estimate_receive_ns",
    "torque_publish_ns",
];

/// A time stamp as ns after `t_sample_ns` (exact in f64 below 2^53 ns, 104 days).
pub fn after(t_sample_ns: u64, stamp_ns: u64) -> f64 {
    stamp_ns as f64 - t_sample_ns as f64
}

/// Fixed-size row buffers (no allocation per tick).
pub struct RowBuf<const N: usize> {
    /// The values.
    pub v: [f64; N],
    /// How many are used.
    pub len: usize,
}

impl<const N: usize> Default for RowBuf<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> RowBuf<N> {
    /// Empty.
    pub fn new() -> Self {
        RowBuf {
            v: [0.0; N],
            len: 0,
        }
    }
    /// Appends.
    pub fn put(&mut self, x: f64) {
        self.v[self.len] = x;
        self.len += 1;
    }
    /// The used values.
    pub fn as_slice(&self) -> &[f64] {
        &self.v[..self.len]
    }
}

/// Records the plant's view of a tick.
pub fn push_plant<const NX: usize, const NU: usize>(
    t: &mut dyn RowSink,
    tick: &Tick<NX, NU>,
    dt_s: f64,
    miss: bool,
    latency_ns: f64,
) {
    let mut r = RowBuf::<64>::new();
    r.put(tick.k as f64);
    r.put(tick.k as f64 * dt_s);
    tick.x.iter().for_each(|v| r.put(*v));
    tick.y.iter().for_each(|v| r.put(*v));
    tick.applied.iter().for_each(|v| r.put(*v));
    tick.disturbance.iter().for_each(|v| r.put(*v));
    tick.external.iter().for_each(|v| r.put(*v));
    r.put(tick.cop_m);
    r.put(tick.com_m);
    r.put(if miss { 1.0 } else { 0.0 });
    r.put(latency_ns);
    t.push(r.as_slice());
}

/// Records an estimate.
pub fn push_estimate<const NX: usize>(
    t: &mut dyn RowSink,
    k: u64,
    now: &SVector<f64, NX>,
    control: &SVector<f64, NX>,
    ns: u64,
    reported_miss: bool,
) {
    let mut r = RowBuf::<64>::new();
    r.put(k as f64);
    now.iter().for_each(|v| r.put(*v));
    control.iter().for_each(|v| r.put(*v));
    r.put(ns as f64);
    r.put(if reported_miss { 1.0 } else { 0.0 });
    t.push(r.as_slice());
}

/// Records a command.
pub fn push_command<const NU: usize>(
    t: &mut dyn RowSink,
    k: u64,
    u: &SVector<f64, NU>,
    info: &SolveInfo,
) {
    let mut r = RowBuf::<64>::new();
    r.put(k as f64);
    u.iter().for_each(|v| r.put(*v));
    r.put(info.status.code() as f64);
    r.put(info.iterations as f64);
    r.put(info.solve_ns as f64);
    r.put(info.objective);
    t.push(r.as_slice());
}
