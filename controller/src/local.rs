//! The MPC's closed loop linearised about a state near upright: `A + B K_0`, with `K_0` the
//! local feedback gain the Riccati pass gives at the solved plan ([`Solver::feedback_gain`]:
//! at a solution it is `∂u_0/∂x_0`, the derivative of the MPC's law), and its spectral radius.
//!
//! Why not at upright alone: there a term `w v^p` with `p ≥ 4` has no curvature
//! (`w p (p−1) v^{p−2} = 0`), so the MPC's gain at `x = 0` is that of its quadratic terms and
//! terminal cost, whatever the higher-order terms weigh. A few millimetres of COP away the
//! COP⁴ term prices torque far above `r u²`, and a short horizon whose terminal cost does not
//! know it defers the torque past its end: the law's derivative there is unstable, and a
//! disturbance that holds the loop there makes it leave upright (issue 48: `quiet-standing-mpc`
//! with a COP⁴ term fell 9 s in, the lean doubling every 0.5 s, which is the spectral radius
//! 1.012-1.014 per 10-ms sample found here at the run's own states). [`sweep`] solves from leans
//! of [`LEANS_RAD`] in every direction of the joint angles (rates zero), tells a loop unstable
//! from 1° on ([`FALL_LEAN_RAD`]: it falls) from one unstable only near upright (it drifts
//! within a bounded lean, the thesis's quartic costs do) and names the terms whose removal
//! makes the first falling lean stable. It is a local statement at states of the model,
//! with no delay, estimator or activation, not a simulation.

use crate::problem::Problem;
use crate::{Settings, Solver, WarmStart};
use nalgebra::{DMatrix, SMatrix, SVector};

/// Spectral radius of the closed loop `A + B K` (the largest eigenvalue modulus: a deviation
/// grows by this factor per sample when it is above 1).
pub fn spectral_radius<const NX: usize, const NU: usize>(
    a: &SMatrix<f64, NX, NX>,
    b: &SMatrix<f64, NX, NU>,
    k: &SMatrix<f64, NU, NX>,
) -> f64 {
    let acl = DMatrix::from_iterator(NX, NX, (a + b * k).iter().copied());
    acl.complex_eigenvalues()
        .iter()
        .map(|e| e.norm())
        .fold(0.0, f64::max)
}

/// The leans [`sweep`] solves from, rad: upright, then doubling from 1/16° to 4° (a person's
/// quiet sway is about 0.5° rms; beyond 4-5° they step).
pub const LEANS_RAD: [f64; 8] = {
    const DEG: f64 = std::f64::consts::PI / 180.0;
    [
        0.0,
        DEG / 16.0,
        DEG / 8.0,
        DEG / 4.0,
        DEG / 2.0,
        DEG,
        2.0 * DEG,
        4.0 * DEG,
    ]
};

/// The solver settings of the sweep's solves: the scenario's tolerance with room to converge
/// (100 iterations), so each plan is a solution and its gain the law's derivative.
fn converged(settings: &Settings) -> Settings {
    Settings {
        max_iterations: settings.max_iterations.max(100),
        ..*settings
    }
}

/// The MPC's law `u_0(x_0)`, solved cold to the solver's tolerance, and the local gain there.
pub fn law_and_gain<const NX: usize, const NU: usize>(
    solver: &mut Solver<NX, NU>,
    x0: &SVector<f64, NX>,
) -> (SVector<f64, NU>, SMatrix<f64, NU, NX>) {
    solver.solve(x0, WarmStart::Cold);
    let u0 = solver.inputs()[0];
    (u0, solver.feedback_gain())
}

/// The directions of the joint angles (the first `NX / 2` states; rates zero) the sweep leans
/// in: each angle alone, and each pair together and opposed (a policy of an even cost is odd,
/// so `−d` gives `d`'s gain).
pub fn directions<const NX: usize>() -> Vec<SVector<f64, NX>> {
    let nq = NX / 2;
    let mut out = Vec::new();
    for i in 0..nq {
        let mut d = SVector::<f64, NX>::zeros();
        d[i] = 1.0;
        out.push(d);
    }
    for i in 0..nq {
        for j in i + 1..nq {
            for sign in [1.0, -1.0] {
                let mut d = SVector::<f64, NX>::zeros();
                d[i] = std::f64::consts::FRAC_1_SQRT_2;
                d[j] = sign * std::f64::consts::FRAC_1_SQRT_2;
                out.push(d);
            }
        }
    }
    out
}

/// The worst local closed loop at one lean.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Point {
    /// Size of the lean, rad.
    pub lean_rad: f64,
    /// The state of the worst direction, SI.
    pub state: Vec<f64>,
    /// Spectral radius of `A + B K_0` there, the largest over the directions.
    pub spectral_radius: f64,
}

/// The lean from which an unstable local loop means a fall: 1°. Below it a cost of higher
/// order alone is nearly flat (the thesis's "main effects for |x1| < 0.5°", erratum 3), and a
/// loop unstable there but stable beyond drifts about upright within a bounded lean rather
/// than returning to it (the thesis's "cluster, drift, cluster", §4.7.2; erratum 4): the
/// chapter-4 to chapter-6 scenarios with quartic angle costs and no terminal cost do, by
/// design. A loop unstable at 1° or more has nothing left to bring it back.
pub const FALL_LEAN_RAD: f64 = std::f64::consts::PI / 180.0;

/// The local closed loop over [`LEANS_RAD`].
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Sweep {
    /// One point per lean.
    pub points: Vec<Point>,
    /// Index into `points` of the smallest lean whose loop is unstable (spectral radius ≥ 1).
    pub first_unstable: Option<usize>,
    /// Index into `points` of the smallest lean of at least [`FALL_LEAN_RAD`] whose loop is
    /// unstable: the scenario is likely to fall.
    pub falls_from: Option<usize>,
    /// At `falls_from`, the terms (indices into the cost) of power ≥ 4 whose quadratic
    /// counterpart in their place (`weight (v / scale)²`, equal to the term at its scale) makes
    /// the loop at that state stable: their higher order is to blame.
    pub culprits: Vec<usize>,
}

impl Sweep {
    /// The point of the smallest unstable lean.
    pub fn unstable(&self) -> Option<&Point> {
        self.first_unstable.map(|i| &self.points[i])
    }

    /// The point of the smallest unstable lean of at least [`FALL_LEAN_RAD`].
    pub fn falls(&self) -> Option<&Point> {
        self.falls_from.map(|i| &self.points[i])
    }
}

fn radius_at<const NX: usize, const NU: usize>(
    solver: &mut Solver<NX, NU>,
    x0: &SVector<f64, NX>,
) -> f64 {
    let k = law_and_gain(solver, x0).1;
    let pb = solver.problem();
    spectral_radius(&pb.a, &pb.b, &k)
}

/// The local closed loop of `pb` at every lean of [`LEANS_RAD`] in every direction of
/// [`directions`], and the terms to blame at the smallest unstable lean from
/// [`FALL_LEAN_RAD`].
pub fn sweep<const NX: usize, const NU: usize>(
    pb: &Problem<NX, NU>,
    settings: &Settings,
    scales: &[f64],
) -> Sweep {
    assert_eq!(scales.len(), pb.terms.len(), "one scale per term");
    let settings = converged(settings);
    let mut solver = Solver::new(pb.clone(), settings.clone()).expect("valid settings");
    let dirs = directions::<NX>();
    let points: Vec<Point> = LEANS_RAD
        .iter()
        .map(|&lean| {
            let mut worst = (f64::NEG_INFINITY, SVector::<f64, NX>::zeros());
            for d in &dirs {
                let x = d * lean;
                let r = radius_at(&mut solver, &x);
                if r > worst.0 || r.is_nan() {
                    worst = (r, x);
                }
                if lean == 0.0 {
                    break;
                }
            }
            Point {
                lean_rad: lean,
                state: worst.1.as_slice().to_vec(),
                spectral_radius: worst.0,
            }
        })
        .collect();
    let unstable = |p: &Point| p.spectral_radius >= 1.0 || p.spectral_radius.is_nan();
    let first_unstable = points.iter().position(unstable);
    let falls_from = points
        .iter()
        .position(|p| p.lean_rad >= FALL_LEAN_RAD * (1.0 - 1e-12) && unstable(p));
    let culprits = match falls_from {
        Some(i) => {
            let x = SVector::<f64, NX>::from_column_slice(&points[i].state);
            (0..pb.terms.len())
                .filter(|&t| pb.terms[t].power >= 4)
                .filter(|&t| {
                    let mut squared = pb.clone();
                    let term = &mut squared.terms[t];
                    term.weight *= scales[t].powi(term.power as i32 - 2);
                    term.power = 2;
                    let mut s = Solver::new(squared, settings.clone()).expect("valid settings");
                    radius_at(&mut s, &x) < 1.0
                })
                .collect()
        }
        None => Vec::new(),
    };
    Sweep {
        points,
        first_unstable,
        falls_from,
        culprits,
    }
}

/// The sweep of a scenario's MPC at its own `dt_s`, `[controller] horizon` and solver
/// settings. `None` for a controller that is not `mpc`.
pub fn scenario_sweep<const NX: usize, const NU: usize>(
    scenario: &stance_common::Scenario,
) -> Result<Option<Sweep>, crate::from_scenario::SetupError> {
    if scenario.controller.kind != stance_common::scenario::ControllerKind::Mpc {
        return Ok(None);
    }
    let pb = crate::from_scenario::problem::<NX, NU>(
        scenario,
        scenario.dt_s,
        scenario.controller.horizon,
    )?;
    Ok(Some(sweep(
        &pb,
        &crate::from_scenario::settings(scenario),
        &scenario.stage_term_scales(),
    )))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;
    use stance_common::lq::cost::{CostSpec, Term, TermKind};

    /// A sampled unstable two-link body with two inputs, a COP-like linear form with an input
    /// part, quartic angle terms, quadratic rates and inputs, a terminal `P`.
    fn problem(horizon: usize) -> Problem<4, 2> {
        let dt = 0.01;
        #[rustfmt::skip]
        let a = DMatrix::from_row_slice(4, 4, &[
            1.0, 0.0, dt, 0.0,
            0.0, 1.0, 0.0, dt,
            0.2 * dt, -0.05 * dt, 1.0, 0.0,
            -0.1 * dt, 0.3 * dt, 0.0, 1.0,
        ]);
        #[rustfmt::skip]
        let b = DMatrix::from_row_slice(4, 2, &[
            0.0, 0.0,
            0.0, 0.0,
            0.02 * dt, -0.01 * dt,
            -0.01 * dt, 0.04 * dt,
        ]);
        let mut terms = vec![
            Term {
                kind: TermKind::State { index: 0 },
                weight: 3e5,
                power: 4,
            },
            Term {
                kind: TermKind::State { index: 2 },
                weight: 50.0,
                power: 2,
            },
            Term {
                kind: TermKind::Linear {
                    c: vec![0.01, 0.002, 0.0, 0.0],
                    e: vec![-0.0016, 0.0001],
                },
                weight: 1e8,
                power: 4,
            },
        ];
        for i in 0..2 {
            terms.push(Term {
                kind: TermKind::Input { index: i },
                weight: 1e-3,
                power: 2,
            });
        }
        let p = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1e2, 1e2, 10.0, 10.0]));
        let cost = CostSpec {
            terms,
            terminal: Some(p),
            terminal_terms: Vec::new(),
        };
        Problem::from_spec(&a, &b, &cost, horizon).unwrap()
    }

    /// The gain of the Riccati pass at the solution is the law's derivative: against central
    /// differences of the solved first input (step 1e-6 of a 0.02 lean, where the quartic
    /// terms' curvature is far from zero), to 1e-6 of the gain's size.
    #[test]
    fn the_feedback_gain_is_the_solved_laws_derivative() {
        let pb = problem(20);
        let settings = Settings {
            tolerance: 1e-14,
            max_iterations: 100,
            ..Settings::default()
        };
        let mut solver = Solver::new(pb, settings).unwrap();
        for x in [
            SVector::<f64, 4>::zeros(),
            SVector::<f64, 4>::new(0.02, -0.01, 0.003, 0.001),
        ] {
            let (_, k) = law_and_gain(&mut solver, &x);
            let h = 1e-6;
            for j in 0..4 {
                let mut d = SVector::<f64, 4>::zeros();
                d[j] = h;
                let up = law_and_gain(&mut solver, &(x + d)).0;
                let um = law_and_gain(&mut solver, &(x - d)).0;
                let col = (up - um) / (2.0 * h);
                for i in 0..2 {
                    let err = (col[i] - k[(i, j)]).abs();
                    assert!(
                        err <= 1e-6 * k.amax(),
                        "x {x}: K[{i},{j}] {} vs {}",
                        k[(i, j)],
                        col[i]
                    );
                }
            }
        }
    }

    /// The spectral radius against a closed form: a diagonal loop's largest |eigenvalue|.
    #[test]
    fn the_spectral_radius_of_a_diagonal_loop_is_its_largest_entry() {
        let a = SMatrix::<f64, 2, 2>::new(1.1, 0.0, 0.0, 0.5);
        let b = SMatrix::<f64, 2, 1>::new(1.0, 0.0);
        let k = SMatrix::<f64, 1, 2>::new(-0.3, 0.0);
        assert!((spectral_radius(&a, &b, &k) - 0.8).abs() < 1e-15);
        let k = SMatrix::<f64, 1, 2>::new(0.0, 0.0);
        assert!((spectral_radius(&a, &b, &k) - 1.1).abs() < 1e-15);
    }
}
