//! What `stance fit` compares: the sway measures and the SDF curve of a COP, the error of
//! each against a recording's over its tolerance, and the model's side (simulated with
//! `stance simulate`'s step code over common random numbers).

use super::super::analyze::VELOCITY_RATE_HZ;
use super::super::recording::Recording;
use serde::{Deserialize, Serialize};
use stance_common::Scenario;
use stance_common::measures::analysis::nan_or_number;
use stance_common::measures::analysis::{self, SwayMeasures};
use stance_loop::core::Failure;
use stance_loop::core::sizes::with_sizes;
use stance_loop::launcher::simulate;

/// Lags the SDF curves are compared at: 30 log-spaced from 0.05 to 10 s.
pub fn curve_lags() -> Vec<f64> {
    (0..30)
        .map(|i| 0.05 * (200.0f64).powf(i as f64 / 29.0))
        .collect()
}

/// `<Δx²>` of `x` (mm) at each lag (rounded to samples).
fn sdf_at(x_mm: &[f64], dt_s: f64, lags: &[f64]) -> Vec<f64> {
    lags.iter()
        .map(|l| {
            let j = ((l / dt_s).round() as usize).max(1);
            let n = x_mm.len().saturating_sub(j);
            (0..n).map(|i| (x_mm[i + j] - x_mm[i]).powi(2)).sum::<f64>() / n.max(1) as f64
        })
        .collect()
}

/// What the fit compares: the measures and the SDF curve of one COP (or their mean over
/// seeds).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Target {
    /// The sway measures.
    pub measures: SwayMeasures,
    /// `<Δx²>` at [`curve_lags`], mm².
    pub curve_mm2: Vec<f64>,
}

impl Target {
    /// The target of a COP (m) sampled every `dt_s`.
    pub fn of(cop_m: &[f64], dt_s: f64) -> Target {
        let mm: Vec<f64> = cop_m.iter().map(|v| v * 1000.0).collect();
        Target {
            measures: analysis::sway_measures_fixed_regions(cop_m, dt_s, Some(VELOCITY_RATE_HZ)),
            curve_mm2: sdf_at(&mm, dt_s, &curve_lags()),
        }
    }
}

/// The SDF curve's weight in the objective against the measures' (1 each): the curve keeps
/// the shape between the measures' lags, the measures are the targets.
const CURVE_WEIGHT: f64 = 0.25;

/// Each term of the objective, divided by its tolerance.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
pub struct Errors {
    /// ln(model / recording) of the RMS, over ln 1.25.
    #[serde(deserialize_with = "nan_or_number")]
    pub rms: f64,
    /// The same for the mean velocity.
    #[serde(deserialize_with = "nan_or_number")]
    pub mean_velocity: f64,
    /// The same for D_s.
    #[serde(deserialize_with = "nan_or_number")]
    pub d_short: f64,
    /// H_s difference over 0.08.
    #[serde(deserialize_with = "nan_or_number")]
    pub h_short: f64,
    /// H_l difference over 0.1.
    #[serde(deserialize_with = "nan_or_number")]
    pub h_long: f64,
    /// ln of the Δt_c ratio over ln 1.5.
    #[serde(deserialize_with = "nan_or_number")]
    pub critical_dt: f64,
    /// RMS of the SDF curves' log ratio, over ln 1.25.
    #[serde(deserialize_with = "nan_or_number")]
    pub curve: f64,
}

impl Errors {
    pub(super) fn between(model: &Target, rec: &Target) -> Errors {
        let (m, r) = (&model.measures, &rec.measures);
        let lr = |a: f64, b: f64, tol: f64| (a / b).ln() / tol.ln();
        let curve = (model
            .curve_mm2
            .iter()
            .zip(&rec.curve_mm2)
            .map(|(a, b)| (a / b).ln().powi(2))
            .sum::<f64>()
            / rec.curve_mm2.len() as f64)
            .sqrt()
            / 1.25f64.ln();
        Errors {
            rms: lr(m.rms_mm, r.rms_mm, 1.25),
            mean_velocity: lr(m.mean_velocity_mm_s, r.mean_velocity_mm_s, 1.25),
            d_short: lr(m.d_short_mm2_s.max(1e-9), r.d_short_mm2_s.max(1e-9), 1.25),
            h_short: (m.h_short - r.h_short) / 0.08,
            h_long: (m.h_long - r.h_long) / 0.1,
            critical_dt: lr(m.critical_dt_s.max(1e-3), r.critical_dt_s.max(1e-3), 1.5),
            curve,
        }
    }
    /// The objective: the sum of the squared terms (NaN counts as far off).
    pub(super) fn objective(&self) -> f64 {
        let v = [
            self.rms,
            self.mean_velocity,
            self.d_short,
            self.h_short,
            self.h_long,
            self.critical_dt,
            self.curve * CURVE_WEIGHT,
        ];
        v.iter()
            .map(|e| if e.is_finite() { e * e } else { 1e4 })
            .sum()
    }
}

/// The COP of one simulated run of `s` (`None`: the body fell).
pub fn simulate_cop(s: &Scenario) -> Result<Option<Vec<f64>>, Failure> {
    let model = s.model();
    with_sizes!(model, |NX, NU| {
        let n = s.samples();
        let mut cop = Vec::with_capacity(n);
        let done = simulate::step::<NX, NU>(s, n, |st| cop.push(st.tick.cop_m))?;
        Ok(done.fell_at_s.is_none().then_some(cop))
    })
}

/// The model's target (mean of the measures and curves over the seeds), or `None` if the
/// body fell in any of them. The seeds run in parallel.
pub fn model_target(s: &Scenario, seeds: &[u64]) -> Result<Option<(Target, Vec<Target>)>, Failure> {
    let runs: Vec<Result<Option<Vec<f64>>, Failure>> = std::thread::scope(|sc| {
        let handles: Vec<_> = seeds
            .iter()
            .map(|seed| {
                let mut one = s.clone();
                one.seed = *seed;
                sc.spawn(move || simulate_cop(&one))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("a simulation thread panicked"))
            .collect()
    });
    let mut each = Vec::new();
    for r in runs {
        match r? {
            Some(cop) => each.push(Target::of(&cop, s.dt_s)),
            None => return Ok(None),
        }
    }
    Ok(Some((mean_target(&each), each)))
}

fn mean_target(each: &[Target]) -> Target {
    let n = each.len() as f64;
    let avg =
        |f: &dyn Fn(&SwayMeasures) -> f64| each.iter().map(|t| f(&t.measures)).sum::<f64>() / n;
    let m0 = each[0].measures;
    Target {
        measures: SwayMeasures {
            rms_mm: avg(&|m| m.rms_mm),
            mean_velocity_mm_s: avg(&|m| m.mean_velocity_mm_s),
            d_short_mm2_s: avg(&|m| m.d_short_mm2_s),
            d_long_mm2_s: avg(&|m| m.d_long_mm2_s),
            h_short: avg(&|m| m.h_short),
            h_long: avg(&|m| m.h_long),
            critical_dt_s: avg(&|m| m.critical_dt_s),
            critical_msd_mm2: avg(&|m| m.critical_msd_mm2),
            breakpoint: None,
            ..m0
        },
        curve_mm2: (0..each[0].curve_mm2.len())
            .map(|i| each.iter().map(|t| t.curve_mm2[i]).sum::<f64>() / n)
            .collect(),
    }
}

/// The target of a recording (its measures and SDF curve).
pub fn target_of(rec: &Recording) -> Target {
    Target::of(&rec.cop_m, rec.dt_s)
}
