//! The bare chain's body: the benchmark baseline's no-work [`Simulator`].

use crate::simulation::{Simulator, Tick};
use nalgebra::SVector;

/// The bare chain's plant (the benchmark baseline): the same ticks and messages, no body;
/// every value is zero and it never falls.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoBody {
    k: u64,
}

impl<const NX: usize, const NU: usize> Simulator<NX, NU> for NoBody {
    fn begin_tick(&mut self, _command: Option<SVector<f64, NU>>) -> Tick<NX, NU> {
        Tick {
            k: self.k,
            x: SVector::zeros(),
            y: SVector::zeros(),
            applied: SVector::zeros(),
            disturbance: SVector::zeros(),
            external: SVector::zeros(),
            cop_m: 0.0,
            com_m: 0.0,
        }
    }
    fn end_tick(&mut self) {
        self.k += 1;
    }
    fn fallen(&self) -> bool {
        false
    }
    fn saturated(&self) -> u64 {
        0
    }
}
