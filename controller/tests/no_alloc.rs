//! `Solver::solve` allocates nothing after construction (counting global allocator).
#![allow(missing_docs)]

mod common;

use common::*;
use nalgebra::SVector;
use stance_controller::solver::LineSearch;
use stance_controller::solver::budget::{Deadline, MonotonicClock};
use stance_controller::{Problem, Settings, SolveInfo, Solver, WarmStart};
mod alloc_counter;

use alloc_counter::{Counting, count};

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn the_counter_sees_an_allocation() {
    // The probe itself must be able to fail.
    let (_, n) = count(|| std::hint::black_box(vec![1u8; 64]));
    assert!(n >= 1);
}

/// A cold solve, then 20 shifted warm solves from states drifting towards upright; the last
/// solve's report and the allocations counted over all of them.
fn solves(solver: &mut Solver<4, 2>, x0: SVector<f64, 4>) -> (SolveInfo, usize) {
    count(|| {
        let mut last = solver.solve(&x0, WarmStart::Cold);
        for k in 0..20 {
            let x = x0 * (1.0 - 0.03 * k as f64);
            last = solver.solve(&x, WarmStart::Shifted);
        }
        last
    })
}

#[test]
fn solve_allocates_nothing_after_construction() {
    let mut r = rng(71);
    let pb: Problem<4, 2> = random_problem(&mut r, 40, &[2, 4, 6]);
    let mut solver = Solver::new(pb, Settings::default()).unwrap();
    let x0 = SVector::<f64, 4>::from([0.1, -0.05, 0.2, 0.0]);
    let (info, n) = solves(&mut solver, x0);
    assert!(info.iterations > 0 || info.decrement.is_finite());
    assert_eq!(n, 0, "solve allocated {n} times");
    let mut budget = Deadline::new(MonotonicClock, 1.0);
    budget.deadline_ns = u64::MAX / 2;
    let (_, n) = count(|| solver.solve_with_budget(&x0, WarmStart::Previous, &mut budget));
    assert_eq!(n, 0, "solve_with_budget allocated {n} times");
    let pb2: Problem<2, 1> = random_problem(&mut r, 20, &[4]);
    let mut s2 = Solver::new(pb2, Settings::default()).unwrap();
    let (_, n) = count(|| s2.solve(&SVector::from([0.05, 0.01]), WarmStart::Cold));
    assert_eq!(n, 0, "SIP-sized solve allocated {n} times");
}

#[test]
fn the_exact_line_search_allocates_nothing_either() {
    let mut r = rng(72);
    let pb: Problem<4, 2> = random_problem(&mut r, 40, &[2, 4, 6]);
    let settings = Settings {
        line_search: LineSearch::Exact,
        ..Settings::default()
    };
    let mut solver = Solver::new(pb, settings).unwrap();
    let x0 = SVector::<f64, 4>::from([0.1, -0.05, 0.2, 0.0]);
    let (info, n) = solves(&mut solver, x0);
    assert!(info.iterations > 0 || info.decrement.is_finite());
    assert_eq!(n, 0, "solve with the exact line search allocated {n} times");
}

/// A `[terminal] kind = "tail"` problem (`scenarios/quiet-standing-cop.toml`: the COP⁴ stage
/// term, its terminal quartic form and terms of x_N) solves without allocating either, with
/// both line searches.
#[test]
fn a_tail_terminal_allocates_nothing() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/quiet-standing-cop.toml"
    );
    let s = stance_common::Scenario::load(path).unwrap();
    let pb: Problem<4, 2> =
        stance_controller::from_scenario::problem(&s, s.dt_s, s.controller.horizon).unwrap();
    assert!(!pb.terminal_terms.is_empty());
    for line_search in [LineSearch::Armijo, LineSearch::Exact] {
        let settings = Settings {
            line_search,
            ..Settings::default()
        };
        let mut solver = Solver::new(pb.clone(), settings).unwrap();
        let (info, n) = solves(
            &mut solver,
            SVector::<f64, 4>::from([0.01, 0.005, 0.0, 0.0]),
        );
        assert!(info.iterations > 0, "{info:?}");
        assert_eq!(
            n, 0,
            "{line_search:?}: the tail-terminal solve allocated {n} times"
        );
    }
}
