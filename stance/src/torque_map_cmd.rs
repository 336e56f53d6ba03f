//! `stance torque-map SCENARIO`: the first torque `u0(x1, x2)` of the open-loop problem
//! solved from every state of the thesis's grid (Fig. 4.4, Table 4.2), as CSV and SVG.

use crate::{Failure, plots};
use nalgebra::SVector;
use stance_common::Scenario;
use stance_controller::{Solver, WarmStart, setup};
use std::io::Write;
use std::path::Path;

/// The grid of Table 4.2: x1 in [-5°, 5°] step 0.05°, x2 in [-1.5, 1.5] °/s step 0.005 °/s
/// (201 × 601). `coarsen` takes every n-th point of each axis (1: the full grid).
pub fn grid(coarsen: usize) -> (Vec<f64>, Vec<f64>) {
    let c = coarsen.max(1);
    let x1: Vec<f64> = (0..=200)
        .step_by(c)
        .map(|i| -5.0 + 0.05 * i as f64)
        .collect();
    let x2: Vec<f64> = (0..=600)
        .step_by(c)
        .map(|j| -1.5 + 0.005 * j as f64)
        .collect();
    (x1, x2)
}

/// What a map took.
pub struct MapInfo {
    /// Solves.
    pub solves: usize,
    /// Solves that did not converge.
    pub not_converged: usize,
    /// Wall time, s.
    pub seconds: f64,
}

/// Solves the map of a SIP scenario on the grid and writes `<stem>.csv` and `<stem>.svg` into
/// `out`. Units: x1 in degrees, x2 in °/s (as in the thesis's figure), u0 in N·m.
pub fn torque_map(
    scenario: &Scenario,
    coarsen: usize,
    out: &Path,
    stem: &str,
) -> Result<MapInfo, Failure> {
    let model = scenario.model();
    if model.nx() != 2 || model.nu() != 1 {
        return Err(Failure::usage(format!(
            "torque-map: {} has {} states and {} inputs; the map of Fig. 4.4 is over the SIP's (x1, x2)",
            scenario.name,
            model.nx(),
            model.nu()
        )));
    }
    let problem = setup::problem::<2, 1>(scenario, scenario.dt_s, scenario.controller.horizon)
        .map_err(|e| Failure::runtime(format!("{}: {e}", scenario.name)))?;
    let mut solver = Solver::new(problem, setup::settings(scenario))
        .map_err(|e| Failure::runtime(format!("{}: {e}", scenario.name)))?;
    let (x1, x2) = grid(coarsen);
    let t0 = std::time::Instant::now();
    let mut z = Vec::with_capacity(x1.len() * x2.len());
    let mut not_converged = 0;
    for b in &x2 {
        for a in &x1 {
            let x0 = SVector::<f64, 2>::new(a.to_radians(), b.to_radians());
            let info = solver.solve(&x0, WarmStart::Cold);
            if info.status != stance_controller::Status::Converged {
                not_converged += 1;
            }
            z.push(solver.inputs()[0][0]);
        }
    }
    let seconds = t0.elapsed().as_secs_f64();
    std::fs::create_dir_all(out)
        .map_err(|e| Failure::runtime(format!("{}: {e}", out.display())))?;
    let csv = out.join(format!("{stem}.csv"));
    let mut w = std::io::BufWriter::new(
        std::fs::File::create(&csv)
            .map_err(|e| Failure::runtime(format!("{}: {e}", csv.display())))?,
    );
    let io = |e: std::io::Error| Failure::runtime(format!("{}: {e}", csv.display()));
    writeln!(w, "x1_deg,x2_deg_s,u0_nm").map_err(io)?;
    for (j, b) in x2.iter().enumerate() {
        for (i, a) in x1.iter().enumerate() {
            writeln!(w, "{a},{b},{}", z[j * x1.len() + i]).map_err(io)?;
        }
    }
    w.flush().map_err(io)?;
    plots::heatmap(
        &out.join(format!("{stem}.svg")),
        &format!("{}: u0(x1, x2) [N·m]", scenario.name),
        "x1 [deg]",
        "x2 [deg/s]",
        &x1,
        &x2,
        &z,
    )?;
    // The slice through x2 = 0 shows the shape the thesis describes (flat near 0 for m = 2).
    let j0 = x2
        .iter()
        .position(|v| v.abs() < 1e-9)
        .unwrap_or(x2.len() / 2);
    let slice: Vec<(f64, f64)> = x1
        .iter()
        .enumerate()
        .map(|(i, a)| (*a, z[j0 * x1.len() + i]))
        .collect();
    plots::xy(
        &out.join(format!("{stem}-slice.svg")),
        &format!("{}: u0(x1, x2 = 0)", scenario.name),
        "x1 [deg]",
        "u0 [N·m]",
        &[("u0".into(), slice)],
        false,
    )?;
    Ok(MapInfo {
        solves: z.len(),
        not_converged,
        seconds,
    })
}
