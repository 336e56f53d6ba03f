//! The torque map of the thesis (§4.7.1, Fig. 4.4): the first torque `u0` of the open-loop
//! problem solved cold from every state of a grid over `(x1, x2)`, and its bilinear
//! interpolation as a feedback law (how the thesis closed the loop in chapter 4).

use crate::from_scenario::{self, SetupError};
use crate::solver::Status;
use crate::{Solver, WarmStart};
use nalgebra::SVector;
use stance_common::Scenario;

/// Table 4.2's grid: x1 in [-5°, 5°] step 0.05° (201 points), x2 in [-1.5, 1.5] °/s step
/// 0.005 °/s (601 points). `coarsen` keeps every n-th point of each axis (1: the whole grid).
/// Returned in degrees and degrees per second, as the thesis states them.
pub fn thesis_grid_deg(coarsen: usize) -> (Vec<f64>, Vec<f64>) {
    let c = coarsen.max(1);
    let x1 = (0..=200)
        .step_by(c)
        .map(|i| -5.0 + 0.05 * i as f64)
        .collect();
    let x2 = (0..=600)
        .step_by(c)
        .map(|j| -1.5 + 0.005 * j as f64)
        .collect();
    (x1, x2)
}

/// `u0` over a grid of SIP states.
#[derive(Clone, Debug)]
pub struct TorqueMap {
    /// Grid of x1, rad (increasing).
    pub x1_rad: Vec<f64>,
    /// Grid of x2, rad/s (increasing).
    pub x2_rad_s: Vec<f64>,
    /// `u0` in N·m, row-major over x2 then x1: `u0[j * x1.len() + i]` at `(x1[i], x2[j])`.
    pub u0_nm: Vec<f64>,
    /// Grid points whose solve did not converge (their `u0` is the solver's last iterate).
    pub not_converged: usize,
    /// Newton iterations of each grid point's cold solve, in the order of `u0_nm`.
    pub iterations: Vec<u32>,
}

impl TorqueMap {
    /// Solves the scenario's MPC problem (SIP: 2 states, 1 input), discretised at `dt_s` with
    /// `horizon` stages, cold from every grid point.
    pub fn build(
        scenario: &Scenario,
        dt_s: f64,
        horizon: usize,
        x1_deg: &[f64],
        x2_deg_s: &[f64],
    ) -> Result<Self, SetupError> {
        let problem = from_scenario::problem::<2, 1>(scenario, dt_s, horizon)?;
        let mut solver = Solver::new(problem, from_scenario::settings(scenario))?;
        let mut u0_nm = Vec::with_capacity(x1_deg.len() * x2_deg_s.len());
        let mut not_converged = 0;
        let mut iterations = Vec::with_capacity(u0_nm.capacity());
        for b in x2_deg_s {
            for a in x1_deg {
                let x0 = SVector::<f64, 2>::new(a.to_radians(), b.to_radians());
                let info = solver.solve(&x0, WarmStart::Cold);
                if info.status != Status::Converged {
                    not_converged += 1;
                }
                iterations.push(info.iterations as u32);
                u0_nm.push(solver.inputs()[0][0]);
            }
        }
        Ok(TorqueMap {
            x1_rad: x1_deg.iter().map(|v| v.to_radians()).collect(),
            x2_rad_s: x2_deg_s.iter().map(|v| v.to_radians()).collect(),
            u0_nm,
            not_converged,
            iterations,
        })
    }

    /// Whether `(x1, x2)` lies inside the grid.
    pub fn contains(&self, x1: f64, x2: f64) -> bool {
        let inside = |g: &[f64], v: f64| v >= g[0] && v <= g[g.len() - 1];
        inside(&self.x1_rad, x1) && inside(&self.x2_rad_s, x2)
    }

    /// Bilinear interpolation of `u0` at `(x1, x2)` inside the grid (`None` outside).
    /// Allocates nothing.
    pub fn interpolate(&self, x1: f64, x2: f64) -> Option<f64> {
        if !self.contains(x1, x2) {
            return None;
        }
        // Index of the cell's lower corner and the fraction across it.
        let cell = |g: &[f64], v: f64| -> (usize, f64) {
            let i = g.partition_point(|p| *p <= v).clamp(1, g.len() - 1) - 1;
            let w = g[i + 1] - g[i];
            (i, if w > 0.0 { (v - g[i]) / w } else { 0.0 })
        };
        let (i, s) = cell(&self.x1_rad, x1);
        let (j, t) = cell(&self.x2_rad_s, x2);
        let n = self.x1_rad.len();
        let at = |i: usize, j: usize| self.u0_nm[j * n + i];
        Some(
            (1.0 - s) * (1.0 - t) * at(i, j)
                + s * (1.0 - t) * at(i + 1, j)
                + (1.0 - s) * t * at(i, j + 1)
                + s * t * at(i + 1, j + 1),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolation_is_exact_on_grid_points_and_bilinear_between() {
        // u0 = 2 x1 - 3 x2 + x1 x2 is bilinear: reproduced exactly everywhere in the grid.
        let x1_rad: Vec<f64> = vec![-1.0, 0.0, 0.5, 2.0];
        let x2_rad_s: Vec<f64> = vec![-1.0, 1.0, 3.0];
        let f = |a: f64, b: f64| 2.0 * a - 3.0 * b + a * b;
        let u0_nm = x2_rad_s
            .iter()
            .flat_map(|b| x1_rad.iter().map(move |a| f(*a, *b)))
            .collect();
        let m = TorqueMap {
            x1_rad,
            x2_rad_s,
            u0_nm,
            not_converged: 0,
            iterations: Vec::new(),
        };
        for (a, b) in [
            (-1.0, -1.0),
            (2.0, 3.0),
            (0.25, 0.0),
            (1.7, 2.9),
            (0.5, 1.0),
        ] {
            let u = m.interpolate(a, b).unwrap();
            assert!(
                (u - f(a, b)).abs() < 1e-12,
                "({a}, {b}): {u} vs {}",
                f(a, b)
            );
        }
        assert_eq!(m.interpolate(2.01, 0.0), None);
        assert_eq!(m.interpolate(0.0, -1.01), None);
    }
}
