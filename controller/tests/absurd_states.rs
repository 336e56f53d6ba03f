#![allow(missing_docs)]
//! What the controller does with a state no body has (an absurd estimate from a buggy program):
//! it never returns a non-finite torque or one beyond the limit, never reports a non-finite
//! objective as converged, and the next sane estimate gets the torque a fresh controller gives
//! it (the poisoned warm start is dropped). Before this, one estimate of 1e20 or f64::MAX left
//! every later solve "converged" with 0 iterations and a NaN objective, and the torque at the
//! limit or NaN for the rest of the run.

mod common;

use common::*;
use nalgebra::SVector;
use stance_common::Scenario;
use stance_common::scenario::ControllerKind;
use stance_controller::policy::{Policy, WARM_JUMP};
use stance_controller::{Problem, Settings, Solver, Status, WarmStart};

fn scenario(f: &str) -> Scenario {
    Scenario::load(format!("{}/../scenarios/{f}", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

const ABSURD: [f64; 6] = [1e20, -1e20, f64::MAX, -f64::MAX, 1e200, -3e154];

#[test]
fn an_absurd_estimate_never_poisons_the_torques_that_follow() {
    let mut tested = 0;
    for f in [
        "sip-2-2-transient.toml",
        "thesis/ch4-sip-11-transient.toml",
        "thesis/ch5-sehoc-restoration.toml",
    ] {
        let s = scenario(f);
        if s.model().nx() != 2 || s.controller.kind != ControllerKind::Mpc {
            continue;
        }
        tested += 1;
        let limit = s.torque_limits()[0];
        let mut policy = Policy::<2, 1>::new(&s, s.dt_s, s.controller.horizon).unwrap();
        let sane = |k: usize| SVector::from([0.05 * (0.3 * k as f64).sin(), 0.02]);
        for k in 0..5 {
            policy.compute(&sane(k));
        }
        for (i, a) in ABSURD.iter().enumerate() {
            for x in [SVector::from([*a, 0.0]), SVector::from([0.01, *a])] {
                let (u, info) = policy.compute(&x);
                assert!(u[0].is_finite() && u[0].abs() <= limit, "{f}: {x:?}: {u:?}");
                assert!(
                    info.status != Status::Converged || info.objective.is_finite(),
                    "{f}: {x:?}: {info:?}"
                );
            }
            // The next sane estimate: the torque a fresh controller gives it, bit for bit.
            let x = sane(10 + i);
            let (u, info) = policy.compute(&x);
            let mut fresh = Policy::<2, 1>::new(&s, s.dt_s, s.controller.horizon).unwrap();
            let (uf, infof) = fresh.compute(&x);
            assert_eq!(u, uf, "{f}: after {a}");
            assert_eq!(info.objective, infof.objective, "{f}");
            assert_eq!(info.status, Status::Converged, "{f}");
            // And the one after it is warm again, converged.
            let (_, info) = policy.compute(&sane(11 + i));
            assert_eq!(info.status, Status::Converged, "{f}");
        }
        assert_eq!(policy.non_finite(), 0, "{f}: every command was finite");
        assert!(policy.dropped_warm_starts() >= ABSURD.len() as u64, "{f}");
    }
    assert!(tested >= 2, "{tested} MPC scenarios tested");
}

#[test]
fn a_calm_sequence_of_estimates_keeps_every_warm_start() {
    let s = scenario("sip-2-2-transient.toml");
    let mut policy = Policy::<2, 1>::new(&s, s.dt_s, s.controller.horizon).unwrap();
    // A restoration from 3°: the estimate follows the plan within far less than WARM_JUMP.
    let mut x = SVector::from([3f64.to_radians(), 0.0]);
    let d = s.discrete_model(s.dt_s);
    for _ in 0..200 {
        let (u, info) = policy.compute(&x);
        assert_eq!(info.status, Status::Converged);
        let next = &d.a * nalgebra::DVector::from_column_slice(x.as_slice())
            + &d.b * nalgebra::DVector::from_column_slice(u.as_slice());
        x = SVector::from([next[0], next[1]]);
    }
    assert_eq!(policy.dropped_warm_starts(), 0);
    // Restoring (the quartic cost is flat near upright, so slowly: 3° → 0.67° in these 4 s).
    assert!(x[0].abs() < 0.5 * 3f64.to_radians(), "θ = {}", x[0]);
    const { assert!(WARM_JUMP > 0.0 && WARM_JUMP < 1.0) };
}

#[test]
fn a_non_finite_warm_start_is_dropped_for_the_cold_start_and_counted() {
    let mut r = rng(71);
    let pb: Problem<2, 1> = random_problem(&mut r, 12, &[2, 4]);
    let x0 = SVector::from([0.3, -0.2]);
    let mut cold = Solver::new(pb.clone(), Settings::default()).unwrap();
    let reference = cold.solve(&x0, WarmStart::Cold);
    let mut solver = Solver::new(pb, Settings::default()).unwrap();
    for bad in [f64::NAN, f64::INFINITY, 1e300] {
        let mut u = vec![SVector::from([0.1]); 12];
        u[5][0] = bad;
        let info = solver.solve(&x0, WarmStart::Given(&u));
        assert_eq!(info.status, reference.status, "{bad}");
        assert_eq!(info.objective, reference.objective, "{bad}");
        assert_eq!(solver.inputs(), cold.inputs(), "{bad}");
    }
    assert_eq!(solver.dropped_warm_starts(), 3);
    // A finite, sane warm start is kept.
    let u = vec![SVector::from([0.1]); 12];
    solver.solve(&x0, WarmStart::Given(&u));
    assert_eq!(solver.dropped_warm_starts(), 3);
}

#[test]
fn a_state_whose_cost_overflows_is_refused_never_converged() {
    let mut r = rng(72);
    let pb: Problem<2, 1> = random_problem(&mut r, 10, &[4]);
    let mut solver = Solver::new(pb, Settings::default()).unwrap();
    for x0 in [SVector::from([f64::MAX, 0.0]), SVector::from([0.0, -1e200])] {
        let info = solver.solve(&x0, WarmStart::Cold);
        assert_eq!(info.status, Status::InvalidInput, "{x0:?}");
        assert!(solver.inputs().iter().all(|u| u[0] == 0.0));
        // The next solve from a sane state is a normal one, even warm from the refused plan.
        let info = solver.solve(&SVector::from([0.1, 0.0]), WarmStart::Shifted);
        assert!(info.objective.is_finite(), "{info:?}");
        assert_ne!(info.status, Status::InvalidInput);
    }
}
