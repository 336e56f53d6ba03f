//! Whole solves of the ankle-hip problem (N = 40, Table 6.2's weights), the fastest of 200
//! batches each, µs per solve: cold from Table 6.2's state, cold from a small lean
//! (0.02, 0.01 rad), and a shifted warm solve from the cold plan to its next state; with each
//! line search (Armijo and exact). The fastest batch is robust against a shared host's
//! interference, where criterion's mean moves by 20-40 % between identical runs; for an A/B,
//! build this file at both commits and run the two binaries in turn, several rounds
//! (`cargo run --release -p stance-bench --example solve_min`, from the repository's root).
use nalgebra::SVector;
use stance_controller::from_scenario;
use stance_controller::solver::{LineSearch, Settings, Solver, WarmStart};
use std::hint::black_box;
use std::time::Instant;

fn t(reps: usize, mut f: impl FnMut()) -> f64 {
    let per = (reps / 200).max(1);
    let mut best = f64::INFINITY;
    for _ in 0..200 {
        let s = Instant::now();
        for _ in 0..per {
            f();
        }
        best = best.min(s.elapsed().as_secs_f64() / per as f64 * 1e6);
    }
    best
}

fn main() {
    let sc = stance_common::scenario::Scenario::load(std::path::Path::new(
        "scenarios/ankle-hip-ankle-strategy.toml",
    ))
    .unwrap();
    let n = 40;
    let pb = from_scenario::problem::<4, 2>(&sc, sc.dt_s, n).unwrap();
    let x0 = SVector::<f64, 4>::from_column_slice(&sc.initial_state());
    let lean = SVector::<f64, 4>::from_column_slice(&[0.02, 0.01, 0.0, 0.0]);
    let mut line = String::new();
    for ls in LineSearch::ALL {
        let settings = Settings {
            max_iterations: 100,
            line_search: ls,
            ..Settings::default()
        };
        let mut s = Solver::new(pb.clone(), settings).unwrap();
        let cold = t(20000, || {
            black_box(s.solve(&x0, WarmStart::Cold));
        });
        let lean_t = t(20000, || {
            black_box(s.solve(&lean, WarmStart::Cold));
        });
        s.solve(&x0, WarmStart::Cold);
        let x1 = s.states()[1];
        // A shifted warm solve from the cold plan each time: the cold solve's plan is copied
        // back (set_plan from its inputs) and the last gains are those of its final pass.
        let u_cold = s.inputs().to_vec();
        let mut w = Solver::new(pb.clone(), s.settings().clone()).unwrap();
        w.solve(&x0, WarmStart::Cold);
        let warm = t(20000, || {
            w.set_plan(&x0, &u_cold);
            black_box(w.solve(&x1, WarmStart::Shifted));
        });
        line += &format!("{ls:?}: cold {cold:.2} lean {lean_t:.2} warm {warm:.2}  ");
    }
    println!("{line}");
}
