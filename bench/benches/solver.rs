//! Solver kernels against baselines measured in the same run:
//! one Newton iteration, a Riccati step, full cold and shifted-warm solves, the dense faer
//! KKT step, and Clarabel solving the same quartic problem as an SOCP.
//!
//! `cargo bench -p stance-bench --bench solver` prints criterion's report, then a table of
//! medians and ratios read from criterion's own estimates, for both model sizes at horizons
//! N = 10, 20, 40, 80, 160 (the scaling table: time per stage shows the O(N) growth of the
//! structured step against the dense KKT and Clarabel in the same run).
#![allow(missing_docs)]

#[path = "../socp/mod.rs"]
mod socp;

use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, BenchmarkId, Criterion};
use nalgebra::SVector;
use stance_bench::estimates::{self, GroupMedians};
use stance_common::Scenario;
use stance_controller::solver::LineSearch;
use stance_controller::solver::riccati::{self, Workspace};
use stance_controller::{Settings, Solver, WarmStart, dense, from_scenario};
use std::hint::black_box;
use std::path::Path;
use std::time::{Duration, SystemTime};

fn scenario(name: &str) -> Scenario {
    Scenario::load(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../scenarios")
            .join(name),
    )
    .expect("shipped scenario")
}

fn bench_case<const NX: usize, const NU: usize>(
    c: &mut Criterion,
    label: &str,
    file: &str,
    horizon: usize,
) {
    let sc = scenario(file);
    let pb = from_scenario::problem::<NX, NU>(&sc, sc.dt_s, horizon).unwrap();
    let settings = Settings {
        max_iterations: 100,
        ..Settings::default()
    };
    let x0 = SVector::<f64, NX>::from_column_slice(&sc.initial_state());
    let mut solver = Solver::new(pb.clone(), settings.clone()).unwrap();
    let info = solver.solve(&x0, WarmStart::Cold);
    eprintln!(
        "{label}: cold solve {:?} in {} iterations, J = {:.6e}",
        info.status, info.iterations, info.objective
    );
    let x1 = solver.states()[1];

    // A non-optimal starting plan for the one-iteration benchmarks: the LQ seed.
    let mut seed_u = vec![SVector::<f64, NU>::zeros(); horizon];
    let mut seed_x = vec![SVector::<f64, NX>::zeros(); horizon + 1];
    let mut ws = Workspace::<NX, NU>::new(&pb);
    riccati::lq_seed(&pb, &x0, &mut ws, &mut seed_u, &mut seed_x);

    let mut g = c.benchmark_group(label);
    g.warm_up_time(Duration::from_millis(700))
        .measurement_time(Duration::from_secs(2))
        .sample_size(50);
    let mut one = Solver::new(
        pb.clone(),
        Settings {
            max_iterations: 1,
            ..settings.clone()
        },
    )
    .unwrap();
    g.bench_function("newton_iteration", |b| {
        b.iter(|| black_box(one.solve(black_box(&x0), WarmStart::Given(&seed_u))))
    });
    let mut dx = vec![SVector::<f64, NX>::zeros(); horizon + 1];
    let mut du = vec![SVector::<f64, NU>::zeros(); horizon];
    g.bench_function("riccati_step", |b| {
        b.iter(|| {
            black_box(riccati::newton_step(
                &pb, &seed_x, &seed_u, &mut ws, &mut dx, &mut du,
            ))
        })
    });
    g.bench_function("dense_kkt_step", |b| {
        b.iter(|| black_box(dense::newton_step(&pb, &seed_x, &seed_u)))
    });
    // Cold and shifted-warm solves from Table 6.2's state and a cold solve from a small lean
    // (0.02 rad at the ankle, 0.01 rad at the hip), with Armijo (the default) and with the exact
    // line search (opt-in, `line_search = "exact"`).
    let lean = SVector::<f64, NX>::from_fn(|i, _| [0.02, 0.01].get(i).copied().unwrap_or(0.0));
    let mut sx = Solver::new(
        pb.clone(),
        Settings {
            line_search: LineSearch::Exact,
            ..settings.clone()
        },
    )
    .unwrap();
    let ix = sx.solve(&x0, WarmStart::Cold);
    let il = sx.solve(&lean, WarmStart::Cold);
    eprintln!(
        "{label}: exact line search: cold {} iterations, from the lean {} iterations",
        ix.iterations, il.iterations
    );
    let cases = (&x0, &x1, &lean);
    solves(
        &mut g,
        ["solve_cold", "solve_warm_shifted", "solve_lean"],
        &mut solver,
        cases,
    );
    solves(
        &mut g,
        ["solve_cold_exact", "solve_warm_exact", "solve_lean_exact"],
        &mut sx,
        cases,
    );
    let socp = socp::Socp::new(&pb, &x0, false).unwrap();
    g.bench_function(BenchmarkId::new("clarabel_socp", "setup+solve"), |b| {
        b.iter(|| black_box(socp.solve::<NU>()))
    });
    let socp_lean = socp::Socp::new(&pb, &lean, false).unwrap();
    g.bench_function(BenchmarkId::new("clarabel_socp_lean", "setup+solve"), |b| {
        b.iter(|| black_box(socp_lean.solve::<NU>()))
    });
    g.finish();
}

/// Benchmarks `solver`'s cold solve from `x0`, its warm solve from `x1` shifted from the plan
/// it reaches from `x0`, and its cold solve from `lean`, under `names`.
fn solves<const NX: usize, const NU: usize>(
    g: &mut BenchmarkGroup<'_, WallTime>,
    names: [&str; 3],
    solver: &mut Solver<NX, NU>,
    (x0, x1, lean): (&SVector<f64, NX>, &SVector<f64, NX>, &SVector<f64, NX>),
) {
    solver.solve(x0, WarmStart::Cold);
    let plan: Vec<_> = solver.inputs().to_vec();
    g.bench_function(names[0], |b| {
        b.iter(|| black_box(solver.solve(black_box(x0), WarmStart::Cold)))
    });
    g.bench_function(names[1], |b| {
        b.iter(|| {
            solver.set_plan(x0, &plan);
            black_box(solver.solve(black_box(x1), WarmStart::Shifted))
        })
    });
    g.bench_function(names[2], |b| {
        b.iter(|| black_box(solver.solve(black_box(lean), WarmStart::Cold)))
    });
}

/// The cases of each group, as criterion names them (the summary reads these).
const IDS: [&str; 11] = [
    "newton_iteration",
    "riccati_step",
    "dense_kkt_step",
    "solve_cold",
    "solve_warm_shifted",
    "solve_cold_exact",
    "solve_warm_exact",
    "solve_lean",
    "solve_lean_exact",
    "clarabel_socp/setup+solve",
    "clarabel_socp_lean/setup+solve",
];

/// The horizons of the scaling table.
const HORIZONS: [usize; 5] = [10, 20, 40, 80, 160];

fn main() {
    let started = estimates::run_start(SystemTime::now());
    let dir = estimates::criterion_dir();
    let mut c = Criterion::default().configure_from_args();
    let mut groups = Vec::new();
    for n in HORIZONS {
        let g = format!("sip_n{n}");
        bench_case::<2, 1>(&mut c, &g, "sip-2-2-transient.toml", n);
        groups.push((g, n));
    }
    for n in HORIZONS {
        let g = format!("ankle_hip_n{n}");
        bench_case::<4, 2>(&mut c, &g, "ankle-hip-ankle-strategy.toml", n);
        groups.push((g, n));
    }
    bench_case::<4, 2>(
        &mut c,
        "ankle_hip_cop_n40",
        "ankle-hip-cop-transient.toml",
        40,
    );
    groups.push(("ankle_hip_cop_n40".into(), 40));
    c.final_summary();

    println!("\nmedians (µs) and ratios, all measured in this run:");
    println!(
        "{:<20} {:>9} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>10} {:>9} {:>9} {:>9} {:>9}",
        "case",
        "iteration",
        "riccati",
        "dense",
        "cold",
        "warm",
        "cold ex",
        "warm ex",
        "lean",
        "lean ex",
        "clarabel",
        "cl/cold",
        "cl/coldex",
        "cl/warmex",
        "cl/leanex"
    );
    // Each group's medians, read once; a case a filter skipped is left out (its group wholly)
    // or shown as NaN (some of its ids).
    let tables: Vec<(String, usize, GroupMedians)> = groups
        .into_iter()
        .map(|(g, n)| {
            let m = GroupMedians::read(&dir, &g, &IDS, started);
            (g, n, m)
        })
        .filter(|(_, _, m)| m.any())
        .collect();
    for (g, _, medians) in &tables {
        let m = |id: &str| medians.ns(id);
        let (it, ri, de, co, wa, cl) = (
            m("newton_iteration"),
            m("riccati_step"),
            m("dense_kkt_step"),
            m("solve_cold"),
            m("solve_warm_shifted"),
            m("clarabel_socp/setup+solve"),
        );
        let (cx, wx, le, lx) = (
            m("solve_cold_exact"),
            m("solve_warm_exact"),
            m("solve_lean"),
            m("solve_lean_exact"),
        );
        let cll = m("clarabel_socp_lean/setup+solve");
        println!(
            "{g:<20} {:>9.2} {:>8.2} {:>8.1} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>10.1} {:>8.0}x {:>8.0}x {:>8.0}x {:>8.0}x",
            it / 1e3,
            ri / 1e3,
            de / 1e3,
            co / 1e3,
            wa / 1e3,
            cx / 1e3,
            wx / 1e3,
            le / 1e3,
            lx / 1e3,
            cl / 1e3,
            cl / co,
            cl / cx,
            cl / wx,
            cll / lx
        );
    }
    println!(
        "(iteration = one Newton iteration from the LQ seed's plan, its rollout, backward pass and \
         Armijo trials: at N = 80 and 160 that first step backtracks many times, so the column is \
         then mostly trials; warm = set_plan rollout + shifted-warm solve from the next planned \
         state; ex = the exact line search; lean = cold from x0 = (0.02, 0.01, 0, ...) rad, \
         against Clarabel from that state (cl/leanex); dense/riccati below)"
    );

    println!("\nscaling: ns per stage (median / N), all measured in this run:");
    println!(
        "{:<20} {:>5} {:>10} {:>10} {:>10} {:>12} {:>10}",
        "case", "N", "riccati/N", "cold/N", "dense/N", "clarabel/N", "dense/ric"
    );
    for (g, n, medians) in &tables {
        let m = |id: &str| medians.ns(id) / *n as f64;
        let (ri, co, de, cl) = (
            m("riccati_step"),
            m("solve_cold"),
            m("dense_kkt_step"),
            m("clarabel_socp/setup+solve"),
        );
        println!(
            "{g:<20} {n:>5} {ri:>10.1} {co:>10.1} {de:>10.1} {cl:>12.1} {:>9.0}x",
            de / ri
        );
    }
    println!("(a constant riccati/N over N is O(N); the dense KKT step grows like N²-N³)");
}
