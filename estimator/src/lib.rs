//! Steady-state Kalman filter on the sensory-delayed state, with forward prediction through the
//! delays using the stored torques (DESIGN, "The estimator").
//!
//! Model: `x_{j+1} = Ā x_j + B̄ (a_j + w_j)`, `w_j ~ N(0, Σ_w)` (the plant's disturbance torque,
//! held over the sample), so the process noise covariance is `W = B̄ Σ_w B̄'`. The measurement
//! at tick `k` is `y_k = x_{k-n_s} + v_k`, `v_k ~ N(0, V)` (C = I).
//!
//! The prediction covariance `P` solves the filter DARE `P = Ā P Ā' - Ā P (P + V)⁻¹ P Ā' + W`
//! (the dual of the control DARE, solved once at start-up); the filtered gain is
//! `K = P (P + V)⁻¹` (MATLAB's `dlqe` M). With `V = 0` the measurement is exact and `K = I`.
//!
//! For a pure delay this is the optimal estimate, at O((n_s + n_m) nx²) per step, where the
//! thesis's augmented state of dimension `3 n_d + 2` costs cubically:
//! * filter: `x̂_{j|j} = x̂_{j|j-1} + K (y_k - x̂_{j|j-1})`, `j = k - n_s`;
//! * now: `x̂_{k|k}` = `x̂_{j|j}` propagated through `a_j .. a_{k-1}`;
//! * control: `x̂_{k+1+n_m|k}` = `x̂_{k|k}` propagated through `a_k` and the commands
//!   `u_{k-n_m} .. u_{k-1}` still in the motor pathway.

use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use stance_common::lq::lqr::{self, DareError};
use stance_common::{Scenario, discretize};
use std::collections::VecDeque;

/// How much more accurate than the process noise a perfect channel (`measurement_std` 0) is
/// taken to be: its standard deviation is this times the one-sample spread the process noise
/// gives that state, `√W_ii`. The filter of a partly exact sensor is the limit of this ratio
/// going to 0 (the channel's filtered gain goes to 1); the filter DARE needs `V ≻ 0`.
pub const PERFECT_CHANNEL_RATIO: f64 = 1e-3;

/// The measurement standard deviations with each exact channel (0) given
/// [`PERFECT_CHANNEL_RATIO`]` · √W_ii` (`w_diag`: the process noise covariance's diagonal;
/// `1e-12` where it is 0 too). All zeros stay zeros: the filter is then `K = I`.
pub fn perfect_channel_floor(std: &[f64], w_diag: &[f64]) -> Vec<f64> {
    if std.iter().all(|s| *s == 0.0) {
        return std.to_vec();
    }
    std.iter()
        .zip(w_diag)
        .map(|(&s, &w)| {
            if s > 0.0 {
                s
            } else if w > 0.0 {
                PERFECT_CHANNEL_RATIO * w.sqrt()
            } else {
                1e-12
            }
        })
        .collect()
}

/// Steady-state Kalman filter with delay prediction.
pub struct DelayKalman<const NX: usize, const NU: usize> {
    a: SMatrix<f64, NX, NX>,
    b: SMatrix<f64, NX, NU>,
    gain: SMatrix<f64, NX, NX>,
    p_pred: SMatrix<f64, NX, NX>,
    n_s: usize,
    n_m: usize,
    /// Filtered delayed state `x̂_{j|j}`, once initialised.
    x_filt: Option<SVector<f64, NX>>,
    /// Applied torques `a_{j-1} .. a_k` (front oldest), `n_s + 2` entries when full.
    applied: VecDeque<SVector<f64, NU>>,
    /// Commands by answered tick, the last `n_m` (front oldest).
    commands: VecDeque<(u64, SVector<f64, NU>)>,
    /// `(P + V)⁻¹`, the inverse innovation covariance, when the filter has one.
    innovation_info: Option<SMatrix<f64, NX, NX>>,
    /// Measurements refused by the innovation gate, in all and in a row.
    gated: u64,
    gated_in_a_row: u32,
    /// Times the filter started again from a measurement (gate or non-finite state).
    reinitialised: u64,
}

/// The innovation gate: a measurement whose innovation `r = y - x̂_{j|j-1}` has
/// `r' (P + V)⁻¹ r` above this (100 σ) is refused as a gross error (the filter predicts over
/// it). Far beyond the chi-square quantiles (1 - 1e-6: 24-43 for 1 to 8 states) on purpose:
/// the filter's noise model is fixed, and a legitimate change of the noise (the 10× step of
/// the chapter 6 coordination experiment) gives innovations of tens of σ, which a gate at the
/// 1e-6 quantile refused (21 samples, 4 restarts, a COP SDF 300× larger in that run).
pub const INNOVATION_GATE: f64 = 1e4;

/// After this many refusals in a row the filter starts again from the measurement: the
/// body is where the sensors say, not where the model predicted (a push, a model error).
pub const REINIT_AFTER: u32 = 5;

/// What one update gives.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EstimateOut<const NX: usize> {
    /// `x̂_{k|k}`.
    pub now: SVector<f64, NX>,
    /// `x̂_{k+1+n_m|k}`, the state at which the answering torque takes effect.
    pub control: SVector<f64, NX>,
    /// The filtered delayed state `x̂_{k-n_s|k-n_s}`.
    pub delayed: SVector<f64, NX>,
}

/// How the estimator filters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Filtering {
    /// Steady-state Kalman gain from the scenario's noise.
    Kalman,
    /// No filtering (`K = I`): delay prediction on the raw measurement (the LQR baseline's
    /// full-state feedback).
    None,
}

impl Filtering {
    /// The filtering the scenario's controller expects upstream: none for `lqr` (full-state
    /// feedback on the delay-compensated measurement), Kalman otherwise.
    pub fn for_controller(kind: stance_common::scenario::ControllerKind) -> Self {
        if kind == stance_common::scenario::ControllerKind::Lqr {
            Filtering::None
        } else {
            Filtering::Kalman
        }
    }
}

impl<const NX: usize, const NU: usize> DelayKalman<NX, NU> {
    /// Builds the estimator for the scenario at its own sampling interval.
    pub fn new(scenario: &Scenario, filtering: Filtering) -> Result<Self, DareError> {
        let model = scenario.model();
        let (ac, bc) = model.continuous();
        let d = discretize(&ac, &bc, scenario.dt_s);
        let (n_s, n_m) = scenario.delay_samples();
        let (sw, sv) = (scenario.estimator_torque_std(), scenario.measurement_std());
        let w = &d.b
            * DMatrix::from_diagonal(&DVector::from_iterator(NU, sw.iter().map(|s| s * s)))
            * d.b.transpose();
        let v = DMatrix::from_diagonal(&DVector::from_iterator(
            NX,
            perfect_channel_floor(&sv, w.diagonal().as_slice())
                .iter()
                .map(|s| s * s),
        ));
        let (gain, p_pred) = match filtering {
            Filtering::None => (DMatrix::identity(NX, NX), DMatrix::zeros(NX, NX)),
            Filtering::Kalman if v.iter().all(|&e| e == 0.0) => {
                (DMatrix::identity(NX, NX), DMatrix::zeros(NX, NX))
            }
            Filtering::Kalman => {
                // A floor keeps the DARE's stabilising solution unique when W is singular
                // (e.g. no process noise on an unstable body).
                let floor = 1e-12 * v.trace() / NX as f64;
                let w_reg = &w + DMatrix::identity(NX, NX) * floor;
                // Dual DARE: (A', C' = I, W, V).
                let p = lqr::dare(&d.a.transpose(), &DMatrix::identity(NX, NX), &w_reg, &v)?;
                let s = (&p + &v).try_inverse().expect("P + V is positive definite");
                (&p * s, p)
            }
        };
        Ok(DelayKalman {
            a: SMatrix::from_fn(|i, j| d.a[(i, j)]),
            b: SMatrix::from_fn(|i, j| d.b[(i, j)]),
            gain: SMatrix::from_fn(|i, j| gain[(i, j)]),
            p_pred: SMatrix::from_fn(|i, j| p_pred[(i, j)]),
            n_s,
            n_m,
            x_filt: None,
            applied: VecDeque::with_capacity(n_s + 3),
            commands: VecDeque::with_capacity(n_m + 1),
            innovation_info: SMatrix::<f64, NX, NX>::from_fn(|i, j| p_pred[(i, j)] + v[(i, j)])
                .try_inverse()
                .filter(|_| filtering == Filtering::Kalman && v.iter().any(|&e| e != 0.0)),
            gated: 0,
            gated_in_a_row: 0,
            reinitialised: 0,
        })
    }

    /// The filtered gain `K`.
    pub fn gain(&self) -> &SMatrix<f64, NX, NX> {
        &self.gain
    }

    /// The steady-state filtered covariance `(I - K) P` of `x - x̂_{j|j}`.
    pub fn filtered_covariance(&self) -> SMatrix<f64, NX, NX> {
        (SMatrix::<f64, NX, NX>::identity() - self.gain) * self.p_pred
    }

    /// Records the command answering tick `seq` (efference copy of the torque channel).
    pub fn record_command(&mut self, seq: u64, u: SVector<f64, NU>) {
        if self.n_m == 0 {
            return;
        }
        if self.commands.len() == self.n_m {
            self.commands.pop_front();
        }
        self.commands.push_back((seq, u));
    }

    /// The command answering tick `seq`: the newest recorded one not after it (the plant's
    /// hold rule for a missing command), zero before the first.
    fn command_for(&self, seq: i64) -> SVector<f64, NU> {
        self.commands
            .iter()
            .rev()
            .find(|(s, _)| (*s as i64) <= seq)
            .map_or_else(SVector::zeros, |(_, u)| *u)
    }

    /// The filtered state from the prediction `pred` and the measurement `y`, through the
    /// innovation gate.
    fn gate(&mut self, y: &SVector<f64, NX>, pred: SVector<f64, NX>) -> SVector<f64, NX> {
        let r = y - pred;
        let refused = self.innovation_info.is_some_and(|info| {
            let d2 = (r.transpose() * info * r)[0];
            d2.is_nan() || d2 > INNOVATION_GATE
        });
        if !refused {
            self.gated_in_a_row = 0;
            return pred + self.gain * r;
        }
        self.gated += 1;
        self.gated_in_a_row += 1;
        if self.gated_in_a_row >= REINIT_AFTER {
            self.gated_in_a_row = 0;
            self.reinitialised += 1;
            return *y;
        }
        pred
    }

    /// Measurements refused by the innovation gate so far.
    pub fn gated(&self) -> u64 {
        self.gated
    }

    /// Times the filter started again from a measurement so far.
    pub fn reinitialised(&self) -> u64 {
        self.reinitialised
    }

    /// Updates on measurement `y_k` with the applied torque `a_k`; allocates nothing.
    pub fn update(
        &mut self,
        k: u64,
        y: &SVector<f64, NX>,
        applied: &SVector<f64, NU>,
    ) -> EstimateOut<NX> {
        if self.applied.len() == self.n_s + 2 {
            self.applied.pop_front();
        }
        self.applied.push_back(*applied);
        let x_filt = match self.x_filt {
            None => *y,
            Some(prev) => {
                // a_{j-1}: the entry n_s + 1 back from a_k (zero before the start).
                let len = self.applied.len();
                let a_prev = if len >= self.n_s + 2 {
                    self.applied[len - self.n_s - 2]
                } else {
                    SVector::zeros()
                };
                let pred = self.a * prev + self.b * a_prev;
                self.gate(y, pred)
            }
        };
        // Never stays non-finite: start again from the measurement.
        let x_filt = if x_filt.iter().all(|v| v.is_finite()) {
            x_filt
        } else {
            self.reinitialised += 1;
            *y
        };
        self.x_filt = Some(x_filt);
        // Propagate through a_j .. a_{k-1}.
        let len = self.applied.len();
        let mut x = x_filt;
        for i in 0..self.n_s {
            let idx = len as i64 - 1 - self.n_s as i64 + i as i64;
            let a = if idx >= 0 {
                self.applied[idx as usize]
            } else {
                SVector::zeros()
            };
            x = self.a * x + self.b * a;
        }
        let now = x;
        // Through a_k, then u_{k-n_m} .. u_{k-1}.
        let mut xc = self.a * now + self.b * applied;
        for i in 0..self.n_m {
            // `k` is a received sequence number: saturating, so no value of it can overflow.
            let seq = (k as i64)
                .saturating_sub(self.n_m as i64)
                .saturating_add(i as i64);
            xc = self.a * xc + self.b * self.command_for(seq);
        }
        EstimateOut {
            now,
            control: xc,
            delayed: x_filt,
        }
    }
}

/// What the estimator process runs: the filter, or the bare chain's pass-through.
pub trait StateEstimator<const NX: usize, const NU: usize> {
    /// Updates on measurement `y_k` with the applied torque `a_k`; allocates nothing.
    fn update(
        &mut self,
        k: u64,
        y: &SVector<f64, NX>,
        applied: &SVector<f64, NU>,
    ) -> EstimateOut<NX>;
    /// Records the command answering tick `seq` (efference copy of the torque channel).
    fn record_command(&mut self, seq: u64, u: SVector<f64, NU>);
    /// Measurements refused by the innovation gate so far.
    fn gated(&self) -> u64 {
        0
    }
    /// Times the estimate started again from a measurement so far.
    fn reinitialised(&self) -> u64 {
        0
    }
}

impl<const NX: usize, const NU: usize> StateEstimator<NX, NU> for DelayKalman<NX, NU> {
    fn update(
        &mut self,
        k: u64,
        y: &SVector<f64, NX>,
        applied: &SVector<f64, NU>,
    ) -> EstimateOut<NX> {
        DelayKalman::update(self, k, y, applied)
    }
    fn record_command(&mut self, seq: u64, u: SVector<f64, NU>) {
        DelayKalman::record_command(self, seq, u)
    }
    fn gated(&self) -> u64 {
        DelayKalman::gated(self)
    }
    fn reinitialised(&self) -> u64 {
        DelayKalman::reinitialised(self)
    }
}

/// The bare chain's estimator (the benchmark baseline): every estimate is the measurement,
/// no work.
#[derive(Clone, Copy, Debug, Default)]
pub struct PassThrough;

impl<const NX: usize, const NU: usize> StateEstimator<NX, NU> for PassThrough {
    fn update(&mut self, _k: u64, y: &SVector<f64, NX>, _: &SVector<f64, NU>) -> EstimateOut<NX> {
        EstimateOut {
            now: *y,
            control: *y,
            delayed: *y,
        }
    }
    fn record_command(&mut self, _seq: u64, _u: SVector<f64, NU>) {}
}
