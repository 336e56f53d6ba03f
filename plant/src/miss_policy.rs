//! What the plant applies on a tick whose torque did not arrive in time.

use nalgebra::{SMatrix, SVector};
use stance_common::Scenario;
use stance_common::lq::lqr::{self, DareError};
use stance_common::scenario::{FallbackConfig, FallbackKind};

/// The plant's own law while torques are missing (`[fallback]`): hold, zero, or
/// `u = -K y` on the plant's last measurement. Allocation-free. (Not the controller's
/// `Status::Fallback`, which is a solve that published its shifted previous plan.)
pub struct MissPolicy<const NX: usize, const NU: usize> {
    kind: FallbackKind,
    after_misses: u32,
    k: SMatrix<f64, NU, NX>,
}

impl<const NX: usize, const NU: usize> MissPolicy<NX, NU> {
    /// The law of the scenario's `[fallback]`; an `lqr` kind gets the DARE gain of
    /// [`Scenario::fallback_weights`] at the scenario's interval (zero gain for `hold`, `zero`).
    pub fn for_scenario(scenario: &Scenario) -> Result<Self, DareError> {
        let k = if scenario.fallback.kind == FallbackKind::Lqr {
            let w = scenario
                .fallback_weights()
                .expect("validated: an lqr fallback has weights");
            let k = lqr::gain_from_weights(&scenario.discrete_model(scenario.dt_s), w)?;
            SMatrix::from_fn(|i, j| k[(i, j)])
        } else {
            SMatrix::zeros()
        };
        Ok(Self::new(&scenario.fallback, k))
    }

    /// The law of `[fallback]` with the gain `k` of its `lqr` kind (ignored otherwise).
    pub fn new(config: &FallbackConfig, k: SMatrix<f64, NU, NX>) -> Self {
        MissPolicy {
            kind: config.kind,
            after_misses: config.after_misses,
            k,
        }
    }

    /// The command after `consecutive` missed ticks, given the last measurement `y`; `None`
    /// holds the last torque.
    pub fn command(&self, consecutive: u32, y: &SVector<f64, NX>) -> Option<SVector<f64, NU>> {
        if consecutive <= self.after_misses {
            return None;
        }
        match self.kind {
            FallbackKind::Hold => None,
            FallbackKind::Zero => Some(SVector::zeros()),
            FallbackKind::Lqr => Some(-self.k * y),
        }
    }
}
