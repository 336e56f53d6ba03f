//! `stance torque-map SCENARIO`: the first torque `u0(x1, x2)` of the open-loop problem
//! solved from every state of the thesis's grid (Fig. 4.4, Table 4.2), as CSV and SVG.

use super::plots;
use stance_common::Scenario;
use stance_common::measures::analysis::percentile;
use stance_loop::core::Failure;
use std::io::Write;
use std::path::Path;

/// What a map took.
pub struct MapInfo {
    /// Solves.
    pub solves: usize,
    /// Solves that did not converge.
    pub not_converged: usize,
    /// Wall time, s.
    pub seconds: f64,
    /// Newton iterations per cold solve.
    pub iterations: Iterations,
}

/// The distribution of Newton iterations over a map's cold solves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Iterations {
    /// Median.
    pub median: u32,
    /// 99th percentile (nearest rank).
    pub p99: u32,
    /// Maximum.
    pub max: u32,
}

impl Iterations {
    /// The distribution of `counts` (all zero when empty).
    pub fn of(counts: &[u32]) -> Self {
        let mut it: Vec<f64> = counts.iter().map(|&c| f64::from(c)).collect();
        let mut rank = |q: f64| percentile(&mut it, q).map_or(0, |v| v as u32);
        Iterations {
            median: rank(0.5),
            p99: rank(0.99),
            max: rank(1.0),
        }
    }
}

/// One line on what a map took, as `stance torque-map` prints it.
pub fn print(i: &MapInfo, s: &Scenario, out: &Path, stem: &str) {
    println!(
        "torque map: {} solves ({} not converged; {} line search, Newton iterations median {}, p99 {}, max {}) in {:.1} s → {}/{stem}.csv, .svg",
        i.solves,
        i.not_converged,
        s.controller.line_search.as_str(),
        i.iterations.median,
        i.iterations.p99,
        i.iterations.max,
        i.seconds,
        out.display()
    );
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
    let (x1, x2) = stance_controller::map::thesis_grid_deg(coarsen);
    let t0 = std::time::Instant::now();
    let map = stance_controller::map::TorqueMap::build(
        scenario,
        scenario.dt_s,
        scenario.controller.horizon,
        &x1,
        &x2,
    )
    .map_err(|e| Failure::runtime(format!("{}: {e}", scenario.name)))?;
    let seconds = t0.elapsed().as_secs_f64();
    let (z, not_converged) = (&map.u0_nm, map.not_converged);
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
        z,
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
        iterations: Iterations::of(&map.iterations),
    })
}
