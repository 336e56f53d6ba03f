//! The free parameters of `stance fit`: bounds, starts, and how a value vector sets a
//! template scenario.

use serde::Serialize;
use stance_common::Scenario;
use stance_common::scenario::{ControllerKind, CostTermConfig};

/// One free parameter.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Param {
    /// Name (the scenario key it sets).
    pub name: &'static str,
    /// Unit.
    pub unit: &'static str,
    /// Lower bound.
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
    /// Start when the template has none (zero).
    pub start: f64,
    /// A factor on the template's values (1 at the template) rather than a value.
    pub relative: bool,
}

/// The free parameters, in the order of the search vector.
pub const PARAMS: [Param; 7] = [
    Param {
        name: "external_torque_std_nm",
        unit: "N*m",
        lo: 0.01,
        hi: 50.0,
        start: 1.0,
        relative: false,
    },
    Param {
        name: "external_tau_ms",
        unit: "ms",
        lo: 20.0,
        hi: 30_000.0,
        start: 1000.0,
        relative: false,
    },
    Param {
        name: "input_weight_scale",
        unit: "1",
        lo: 1e-3,
        hi: 1e3,
        start: 1.0,
        relative: true,
    },
    Param {
        name: "rate_weight_scale",
        unit: "1",
        lo: 1e-3,
        hi: 1e3,
        start: 1.0,
        relative: true,
    },
    Param {
        name: "activation_ms",
        unit: "ms",
        lo: 5.0,
        hi: 150.0,
        start: 40.0,
        relative: false,
    },
    Param {
        name: "sensory_drift_std_rad",
        unit: "rad",
        lo: 1e-5,
        hi: 0.02,
        start: 3e-4,
        relative: false,
    },
    Param {
        name: "sensory_drift_tau_ms",
        unit: "ms",
        lo: 500.0,
        hi: 60_000.0,
        start: 10_000.0,
        relative: false,
    },
];

/// The template with parameter values `p` (in [`PARAMS`] order, natural units).
pub fn apply(template: &Scenario, p: &[f64]) -> Scenario {
    let mut s = template.clone();
    let nu = s.model().nu();
    let ext = template.external_torque_std();
    s.noise.external_torque_std_nm = template_ratio(&ext).iter().map(|r| r * p[0]).collect();
    s.noise.external_tau_ms = p[1];
    if let Some(w) = s.controller.lqr.as_mut() {
        for r in &mut w.input_weights {
            *r *= p[2];
        }
        for q in w.state_weights.iter_mut().skip(nu) {
            *q *= p[3];
        }
    }
    if s.controller.kind == ControllerKind::Mpc {
        for t in &mut s.cost {
            match t {
                CostTermConfig::Input { weight, .. } => *weight *= p[2],
                CostTermConfig::State { index, weight, .. } if *index >= nu => *weight *= p[3],
                _ => {}
            }
        }
    }
    s.actuation.activation_ms = p[4];
    s.noise.sensory_drift_std_rad = template_ratio(&template.sensory_drift_std())
        .iter()
        .map(|r| r * p[5])
        .collect();
    s.noise.sensory_drift_tau_ms = p[6];
    // A template without a drift of its own gets the smooth (second-order) one: the
    // first-order drift's increments are white, so at the amplitude a drifting trial needs
    // it adds fast COP motion the recordings do not have (with it BDS00028 failed on RMS and
    // Δt_c; with the smooth one every shared trial fits).
    if template.sensory_drift_std().iter().all(|v| *v == 0.0) {
        s.noise.sensory_drift_order = 2;
    }
    s
}

/// The template's levels per joint over the ankle's (the ankle alone when it has none): the
/// fit scales one level and keeps the template's split between the joints.
fn template_ratio(levels: &[f64]) -> Vec<f64> {
    if levels[0] > 0.0 {
        levels.iter().map(|e| e / levels[0]).collect()
    } else {
        (0..levels.len())
            .map(|i| if i == 0 { 1.0 } else { 0.0 })
            .collect()
    }
}

/// The start of the search: the template's values, or each parameter's start where the
/// template has none.
pub(super) fn start(template: &Scenario) -> Vec<f64> {
    // The value parameters as the template has them (the relative ones start at 1).
    let given = [
        template.external_torque_std()[0],
        template.noise.external_tau_ms,
        1.0,
        1.0,
        template.actuation.activation_ms,
        template.sensory_drift_std()[0],
        template.noise.sensory_drift_tau_ms,
    ];
    given
        .iter()
        .zip(PARAMS)
        .map(|(g, p)| match (p.relative, *g > 0.0) {
            (true, _) => 1.0,
            (false, true) => g.clamp(p.lo, p.hi),
            (false, false) => p.start,
        })
        .collect()
}

/// Another start of the search: the log start `z0` with every parameter moved by ±1 (a factor
/// e), parameter `i` of start `r` (from 0) with the sign of bit `(i + r) mod 3` of `r + 1`: a
/// fixed design, every parameter moved both ways over the first three starts. The Whittle fit's
/// refits and `stance fit --start` both use it.
///
/// Known defect: starts 0 and 1 are the same (for both, `+1` where `i mod 3 = 0`, `−1`
/// elsewhere; start 2 is their mirror, start 3 another). So `--start 2` differs from
/// `--start 1` only in its seeds, and the Whittle fit's first two refits coincide. A design
/// whose starts all differ changes the committed refit and Whittle tables, which must then be
/// made again (docs/POPULATION.md says so).
pub fn other_start(z0: &[f64], r: usize) -> Vec<f64> {
    z0.iter()
        .enumerate()
        .map(|(i, z)| {
            let bit = ((r + 1) >> ((i + r) % 3)) & 1;
            z + if bit == 1 { 1.0 } else { -1.0 }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::other_start;

    #[test]
    fn the_other_starts_move_every_parameter_by_one_and_both_ways() {
        let z0 = [0.0; 7];
        let starts: Vec<Vec<f64>> = (0..4).map(|r| other_start(&z0, r)).collect();
        for s in &starts {
            assert!(s.iter().all(|z| z.abs() == 1.0), "{s:?}");
        }
        for i in 0..7 {
            let signs: Vec<f64> = starts[..3].iter().map(|s| s[i]).collect();
            assert!(
                signs.contains(&1.0) && signs.contains(&-1.0),
                "parameter {i}: {signs:?}"
            );
        }
        // The design's defect, as documented on `other_start`: starts 0 and 1 coincide; 2 is
        // their mirror and 3 differs from all three.
        assert_eq!(starts[0], starts[1]);
        assert!(starts[0].iter().zip(&starts[2]).all(|(a, b)| *a == -*b));
        assert!((0..3).all(|r| starts[3] != starts[r]));
    }
}
