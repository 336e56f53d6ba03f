//! `Solver::solve` allocates nothing after construction (counting global allocator).
#![allow(missing_docs)]

mod common;

use common::*;
use nalgebra::SVector;
use stance_controller::solver::budget::{Deadline, MonotonicClock};
use stance_controller::{Problem, Settings, Solver, WarmStart};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);
thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.with(|c| c.get()) {
            ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.with(|c| c.get()) {
            ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn count<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let before = ALLOCATIONS.load(Ordering::SeqCst);
    COUNTING.with(|c| c.set(true));
    let r = f();
    COUNTING.with(|c| c.set(false));
    (r, ALLOCATIONS.load(Ordering::SeqCst) - before)
}

#[test]
fn the_counter_sees_an_allocation() {
    // The probe itself must be able to fail.
    let (_, n) = count(|| std::hint::black_box(vec![1u8; 64]));
    assert!(n >= 1);
}

#[test]
fn solve_allocates_nothing_after_construction() {
    let mut r = rng(71);
    let pb: Problem<4, 2> = random_problem(&mut r, 40, &[2, 4, 6]);
    let mut solver = Solver::new(pb, Settings::default()).unwrap();
    let x0 = SVector::<f64, 4>::from([0.1, -0.05, 0.2, 0.0]);
    let (info, n) = count(|| {
        let mut last = solver.solve(&x0, WarmStart::Cold);
        for k in 0..20 {
            let x = x0 * (1.0 - 0.03 * k as f64);
            last = solver.solve(&x, WarmStart::Shifted);
        }
        last
    });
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
