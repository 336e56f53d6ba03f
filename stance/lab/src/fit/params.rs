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

/// How many distinct starts [`other_start`] has: 7 patterns, each with its mirror.
pub const OTHER_STARTS: usize = 2 * LINES.len();

/// The parameters [`other_start`] moves up, per pattern: the 7 lines of a Fano plane on the 7
/// parameters (every two lines share exactly one parameter; the first line, 0, 3 and 6, is the
/// design's first start before 2026-12-24, so the `--start 1` table stayed valid).
const LINES: [[usize; 3]; 7] = [
    [0, 3, 6],
    [1, 2, 3],
    [1, 4, 6],
    [2, 5, 6],
    [0, 2, 4],
    [3, 4, 5],
    [0, 1, 5],
];

/// Another start of the search: the log start `z0` with every parameter moved by ±1 (a factor
/// e). A fixed fold-over design: start `2k` moves the three parameters of line `k` of
/// [`LINES`] up and the other four down, start `2k + 1` is its mirror. So each pair of starts
/// moves every parameter both ways, and any two of the [`OTHER_STARTS`] starts differ in at
/// least 3 of the 7 parameters (they are the 14 words of the [7, 4] Hamming code other than
/// all-up and all-down). The Whittle fit's refits and `stance fit --start` both use it
/// (`--start K` is start `K − 1`).
///
/// Start 0 is the design's start 0 before 2026-12-24. That design's starts 1 and 2 were start
/// 0 again and its mirror, a defect; they are now the mirror and the second line.
///
/// # Panics
/// If `z0` does not hold one value per parameter of [`PARAMS`], or `r ≥ OTHER_STARTS`
/// (`stance fit --start` refuses such a `K` first).
pub fn other_start(z0: &[f64], r: usize) -> Vec<f64> {
    assert_eq!(z0.len(), PARAMS.len(), "one log value per fitted parameter");
    assert!(
        r < OTHER_STARTS,
        "other start {r}: the design has {OTHER_STARTS}"
    );
    let (line, mirror) = (LINES[r / 2], r % 2 == 1);
    z0.iter()
        .enumerate()
        .map(|(i, z)| {
            let up = line.contains(&i) != mirror;
            z + if up { 1.0 } else { -1.0 }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::{LINES, OTHER_STARTS, other_start};

    #[test]
    fn the_other_starts_move_every_parameter_by_one_and_all_differ() {
        let z0 = [0.0; 7];
        let starts: Vec<Vec<f64>> = (0..OTHER_STARTS).map(|r| other_start(&z0, r)).collect();
        assert_eq!(starts.len(), 14);
        for s in &starts {
            assert!(s.iter().all(|z| z.abs() == 1.0), "{s:?}");
        }
        // Each fold-over pair moves every parameter both ways.
        for pair in starts.chunks(2) {
            assert!(
                pair[0].iter().zip(&pair[1]).all(|(a, b)| *a == -*b),
                "{pair:?}"
            );
        }
        // Every two lines of the design share exactly one parameter.
        for (a, la) in LINES.iter().enumerate() {
            assert!(la.iter().all(|i| *i < 7), "{la:?}");
            for lb in &LINES[a + 1..] {
                assert_eq!(
                    la.iter().filter(|i| lb.contains(i)).count(),
                    1,
                    "{la:?} {lb:?}"
                );
            }
        }
        // All starts differ, in at least 3 of the 7 parameters.
        for (a, sa) in starts.iter().enumerate() {
            for sb in &starts[a + 1..] {
                let differ = sa.iter().zip(sb).filter(|(x, y)| x != y).count();
                assert!(differ >= 3, "{sa:?} and {sb:?} differ in {differ}");
            }
        }
        // Start 0 is the design's start 0 before the fold-over (the committed
        // `--start 1` table was fitted from it).
        assert_eq!(starts[0], [1.0, -1.0, -1.0, 1.0, -1.0, -1.0, 1.0]);
        // It moves the log start, not replaces it.
        let z = [0.5, -2.0, 0.0, 1.0, 3.0, -1.0, 2.0];
        let moved = other_start(&z, 3);
        for i in 0..7 {
            assert_eq!(moved[i] - z[i], starts[3][i]);
        }
    }

    #[test]
    #[should_panic(expected = "the design has 14")]
    fn a_start_beyond_the_design_is_refused() {
        other_start(&[0.0; 7], OTHER_STARTS);
    }
}
