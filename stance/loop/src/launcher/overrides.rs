//! The overrides `stance run` and `stance simulate` share: duration, rate, horizon.

use crate::core::Failure;
use stance_common::Scenario;
use std::path::Path;

/// Overrides of a scenario's duration, sampling rate and horizon (flattened into the
/// `run` and `simulate` commands).
#[derive(Clone, Copy, Debug, Default, clap::Args)]
pub struct Overrides {
    /// Duration in seconds, overriding the scenario's.
    #[arg(long = "duration")]
    pub duration_s: Option<f64>,
    /// Run at this sampling rate instead of the scenario's (re-discretised; delays kept in ms).
    #[arg(long)]
    pub rate_hz: Option<f64>,
    /// Horizon in stages, overriding the scenario's.
    #[arg(long)]
    pub horizon: Option<usize>,
}

impl Overrides {
    /// Loads the scenario at `path` with the overrides applied and validated: `--duration`,
    /// and `--rate-hz` (the model is re-discretised at `1/F`, delays stay in milliseconds and
    /// are re-rounded to samples, the horizon stays in steps unless `--horizon` says
    /// otherwise, a DARE terminal cost is recomputed at the new interval).
    pub fn resolve(&self, path: &Path) -> Result<Scenario, Failure> {
        let mut s = Scenario::load(path)?;
        if let Some(f) = self.rate_hz {
            if !(f.is_finite() && (1.0..=100_000.0).contains(&f)) {
                return Err(Failure::usage(format!(
                    "--rate-hz {f}: expected a rate from 1 to 100000 Hz"
                )));
            }
            s.dt_s = 1.0 / f;
        }
        if let Some(n) = self.horizon {
            s.controller.horizon = n;
        }
        if let Some(d) = self.duration_s {
            if !(d.is_finite() && d > 0.0) {
                return Err(Failure::usage(format!(
                    "--duration {d}: expected a number of seconds > 0"
                )));
            }
            s.duration_s = d;
        }
        s.validate(&path.display().to_string())?;
        Ok(s)
    }
}
