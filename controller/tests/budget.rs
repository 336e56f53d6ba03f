//! The deadline budget with an injected clock: no wall time, exact expectations.
#![allow(missing_docs)]

mod common;

use common::*;
use nalgebra::SVector;
use stance_controller::solver::budget::{Clock, Deadline};
use stance_controller::{Problem, Settings, Solver, Status, WarmStart};
use std::cell::Cell;

/// A clock that advances by `step` ns every time it is read.
struct Ticking {
    now: Cell<u64>,
    step: u64,
}

impl Clock for Ticking {
    fn now_ns(&self) -> u64 {
        let t = self.now.get() + self.step;
        self.now.set(t);
        t
    }
}

fn hard_problem() -> (Problem<4, 2>, SVector<f64, 4>) {
    let mut r = rng(81);
    let pb: Problem<4, 2> = random_problem(&mut r, 40, &[4, 6]);
    (pb, SVector::from([1.5, -1.0, 2.0, 0.5]))
}

#[test]
fn the_budget_stops_at_the_predicted_point() {
    let (pb, x0) = hard_problem();
    // Unlimited, the problem needs more than 4 iterations.
    let mut free = Solver::new(pb.clone(), Settings::default()).unwrap();
    let full = free.solve(&x0, WarmStart::Zero);
    assert_eq!(full.status, Status::Converged);
    assert!(full.iterations > 5, "{} iterations", full.iterations);

    // Each read advances the clock 1000 ns; start() reads once, and each iteration reads
    // twice (the gate, then the end), so iteration i is gated at t = 2000 + 2000 i and is
    // measured at 2000 ns. With an initial estimate of 2000 ns it may start iff
    // 2000 + 2000 i + 2000 ≤ deadline: for a deadline of 11 000 ns, iterations 0..=3.
    let mut budget = Deadline::new(
        Ticking {
            now: Cell::new(0),
            step: 1000,
        },
        2000.0,
    );
    budget.deadline_ns = 11_000;
    let mut s = Solver::new(pb.clone(), Settings::default()).unwrap();
    let info = s.solve_with_budget(&x0, WarmStart::Zero, &mut budget);
    assert_eq!(info.status, Status::BudgetExhausted);
    assert_eq!(info.iterations, 4);
    // The refusal of the fifth shrank the estimate by 10 % (the last measurement by half).
    assert!(
        (budget.predicted_ns() - 1800.0).abs() < 1e-9,
        "{}",
        budget.predicted_ns()
    );

    // The plan is the 4-iteration iterate: same as a solver capped at 4 iterations.
    let mut capped = Solver::new(
        pb.clone(),
        Settings {
            max_iterations: 4,
            ..Settings::default()
        },
    )
    .unwrap();
    let c = capped.solve(&x0, WarmStart::Zero);
    assert_eq!(c.status, Status::IterationLimit);
    assert_eq!(c.objective, info.objective);
    assert_eq!(capped.inputs(), s.inputs());

    // Never worse than the warm start, never better than the optimum.
    let mut x = vec![SVector::zeros(); 41];
    let zero = vec![SVector::<f64, 2>::zeros(); 40];
    pb.rollout(&x0, &zero, &mut x);
    let j_warm = pb.objective(&x, &zero);
    assert!(
        info.objective <= j_warm && info.objective >= full.objective,
        "{} vs warm {j_warm}, optimum {}",
        info.objective,
        full.objective
    );
}

#[test]
fn a_slow_iteration_makes_the_gate_careful_at_once() {
    let (pb, x0) = hard_problem();
    // Initial estimate far too low (10 ns): the first iteration runs, is measured at 2000 ns,
    // and the prediction is then at least that.
    let mut budget = Deadline::new(
        Ticking {
            now: Cell::new(0),
            step: 1000,
        },
        10.0,
    );
    budget.deadline_ns = 5_500;
    let mut s = Solver::new(pb, Settings::default()).unwrap();
    let info = s.solve_with_budget(&x0, WarmStart::Zero, &mut budget);
    // Gate 0 at 2000 (+10 ≤ 5500) runs; gate 1 at 4000 + 2000 > 5500 stops.
    assert_eq!((info.status, info.iterations), (Status::BudgetExhausted, 1));
    // Measured 2000 ns, halved once by the refusal.
    assert!(
        (budget.predicted_ns() - 1000.0).abs() < 1e-9,
        "{}",
        budget.predicted_ns()
    );
}

#[test]
fn an_outlier_does_not_close_the_gate_for_good() {
    let (pb, x0) = hard_problem();
    let mut s = Solver::new(pb, Settings::default()).unwrap();
    // An estimate of 1 ms (one preempted iteration) against 20 µs of room per solve.
    let mut budget = Deadline::new(
        Ticking {
            now: Cell::new(0),
            step: 1000,
        },
        1_000_000.0,
    );
    let mut statuses = Vec::new();
    for _ in 0..60 {
        budget.deadline_ns = budget.clock.now.get() + 20_000;
        statuses.push(
            s.solve_with_budget(&x0, WarmStart::Previous, &mut budget)
                .status,
        );
    }
    assert_eq!(statuses[0], Status::Fallback);
    assert!(
        statuses.iter().skip(40).all(|st| *st != Status::Fallback),
        "{statuses:?}"
    );
}

#[test]
fn a_zero_budget_yields_the_fallback_status_and_the_shifted_plan() {
    let (pb, x0) = hard_problem();
    let mut s = Solver::new(pb, Settings::default()).unwrap();
    s.solve(&x0, WarmStart::Cold);
    let previous: Vec<_> = s.inputs().to_vec();
    let x1 = s.states()[1];
    let mut budget = Deadline::new(
        Ticking {
            now: Cell::new(0),
            step: 1000,
        },
        1000.0,
    );
    budget.deadline_ns = 0;
    let info = s.solve_with_budget(&x1, WarmStart::Shifted, &mut budget);
    assert_eq!(info.status, Status::Fallback);
    assert_eq!(info.iterations, 0);
    // The published input is the shifted previous plan's next input.
    assert_eq!(s.inputs()[0], previous[1]);
    assert_eq!(s.inputs()[38], previous[39]);
}

#[test]
fn the_deadline_of_a_tick_is_the_next_tick_less_the_margin_and_saturates() {
    use stance_controller::solver::budget::tick_deadline_ns;
    // 100 Hz, 1 ms margin: a sample at 5 s must be answered by 5.009 s.
    assert_eq!(
        tick_deadline_ns(5_000_000_000, 10_000_000, 1_000_000),
        5_009_000_000
    );
    // Time stamps a hostile plant may send: never an overflow, never a wrap-around.
    assert_eq!(
        tick_deadline_ns(u64::MAX, 10_000_000, 1_000_000),
        u64::MAX - 1_000_000
    );
    assert_eq!(tick_deadline_ns(0, 1_000, 5_000), 0);
    assert_eq!(tick_deadline_ns(0, 10_000_000, 0), 10_000_000);
}
