//! Joint torque limits (`[plant] torque_limit_nm`): what the controller and the plant both
//! apply to every command, and count.

use crate::Scenario;
use nalgebra::SVector;

/// Saturates commands to the scenario's joint torque limits and counts the commands it cut.
/// Allocation-free.
#[derive(Clone, Debug, PartialEq)]
pub struct TorqueLimit<const NU: usize> {
    limit: SVector<f64, NU>,
    saturated: u64,
}

impl<const NU: usize> TorqueLimit<NU> {
    /// The limits of the scenario ([`Scenario::torque_limits`]).
    pub fn for_scenario(scenario: &Scenario) -> Self {
        TorqueLimit {
            limit: SVector::from_column_slice(&scenario.torque_limits()),
            saturated: 0,
        }
    }

    /// `u` with each torque clamped to `±limit`; counts it when any was beyond.
    pub fn apply(&mut self, u: SVector<f64, NU>) -> SVector<f64, NU> {
        let clamped = u.zip_map(&self.limit, |v, l| v.clamp(-l, l));
        if clamped != u {
            self.saturated += 1;
        }
        clamped
    }

    /// The limits, N·m.
    pub fn limit(&self) -> &SVector<f64, NU> {
        &self.limit
    }

    /// Commands cut so far.
    pub fn saturated(&self) -> u64 {
        self.saturated
    }
}
