//! What the decrement bound saves: on the ankle-hip problem (N = 40, Table 6.2's weights) from
//! the small lean (0.02, 0.01 rad), exact line search, the backward pass at the converged plan
//! (what a solve made to confirm convergence) against the decrement bound there from the last
//! iteration's factors (`riccati::decrement_bound`, what a solve makes instead), µs, the fastest
//! of 300 batches of 100 each, three rounds
//! (`cargo run --release -p stance-bench --example bound_cost`, from the repository's root).
use nalgebra::SVector;
use stance_controller::from_scenario;
use stance_controller::solver::riccati;
use stance_controller::solver::{LineSearch, Settings, Solver, WarmStart};
use std::hint::black_box;
use std::time::Instant;

fn fastest(mut f: impl FnMut()) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..300 {
        let s = Instant::now();
        for _ in 0..100 {
            f();
        }
        best = best.min(s.elapsed().as_secs_f64() / 100.0 * 1e6);
    }
    best
}

fn main() {
    let sc = stance_common::scenario::Scenario::load(std::path::Path::new(
        "scenarios/ankle-hip-ankle-strategy.toml",
    ))
    .unwrap();
    let pb = from_scenario::problem::<4, 2>(&sc, sc.dt_s, 40).unwrap();
    let lean = SVector::<f64, 4>::new(0.02, 0.01, 0.0, 0.0);
    let settings = Settings {
        line_search: LineSearch::Exact,
        ..Settings::default()
    };
    let mut done = Solver::new(pb.clone(), settings.clone()).unwrap();
    let k = done.solve(&lean, WarmStart::Cold).iterations;
    let (x, u) = (done.states().to_vec(), done.inputs().to_vec());
    // The plan the last iteration started from (its pass's factors bound the decrement at x).
    let mut before = Solver::new(
        pb.clone(),
        Settings {
            max_iterations: k - 1,
            ..settings
        },
    )
    .unwrap();
    before.solve(&lean, WarmStart::Cold);
    let (xp, up) = (before.states().to_vec(), before.inputs().to_vec());
    let mut ws = riccati::Workspace::new(&pb);
    for round in 0..3 {
        let pass = fastest(|| {
            black_box(riccati::newton_gains_unless_converged(&pb, &x, &u, &mut ws, 0.0).ok());
        });
        riccati::newton_gains_unless_converged(&pb, &xp, &up, &mut ws, f64::NEG_INFINITY).unwrap();
        let bound = fastest(|| {
            black_box(riccati::decrement_bound(&pb, (&x, &u), (&xp, &up), &ws));
        });
        println!("round {round}: backward pass {pass:.3} µs, decrement bound {bound:.3} µs");
    }
}
