#![allow(missing_docs, non_snake_case)]
//! The Riccati Newton step against the dense KKT reference, and the solver's guarantees.

mod common;

use common::*;
use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use stance_common::lq::lqr;
use stance_controller::solver::LineSearch;
use stance_controller::solver::riccati::{
    Workspace, newton_gains_unless_converged, newton_step, newton_step_unless_converged,
};
use stance_controller::{
    Problem, Settings, Solver, StageDerivatives, StageTerm, StageTermKind, Status, WarmStart, dense,
};

fn step_matches_dense<const NX: usize, const NU: usize>(seed: u64) {
    let mut r = rng(seed);
    for &n in &[1usize, 2, 5, 17, 40, 60] {
        for zero_states in [false, true] {
            let pb: Problem<NX, NU> = random_problem(&mut r, n, &[2, 4, 6]);
            let (x, u) = random_plan::<NX, NU>(&mut r, n, zero_states);
            let mut ws = Workspace::new(&pb);
            let mut dx = vec![SVector::zeros(); n + 1];
            let mut du = vec![SVector::zeros(); n];
            newton_step(&pb, &x, &u, &mut ws, &mut dx, &mut du);
            let (rx, ru) = dense::newton_step(&pb, &x, &u);
            let scale = ru.iter().map(|v| v.amax()).fold(1e-300, f64::max);
            let err_u = du
                .iter()
                .zip(&ru)
                .map(|(a, b)| (a - b).amax())
                .fold(0.0, f64::max);
            let err_x = dx
                .iter()
                .zip(&rx)
                .map(|(a, b)| (a - b).amax())
                .fold(0.0, f64::max);
            let xscale = rx.iter().map(|v| v.amax()).fold(1e-300, f64::max);
            assert!(
                err_u <= 1e-10 * scale,
                "nx {NX} nu {NU} N {n} zero {zero_states}: |du - du_dense| = {err_u:e} (scale {scale:e})"
            );
            assert!(
                err_x <= 1e-10 * xscale,
                "nx {NX} nu {NU} N {n} zero {zero_states}: |dx - dx_dense| = {err_x:e} (scale {xscale:e})"
            );
        }
    }
}

#[test]
fn newton_step_matches_dense_kkt_solve() {
    step_matches_dense::<2, 1>(1);
    step_matches_dense::<3, 1>(2);
    step_matches_dense::<4, 2>(3);
    step_matches_dense::<5, 2>(4);
    step_matches_dense::<6, 3>(5);
    step_matches_dense::<8, 1>(6);
    step_matches_dense::<8, 3>(7);
    step_matches_dense::<2, 2>(8);
    step_matches_dense::<7, 3>(9);
}

/// The squared decrement the backward pass sums (`Σ qu' Quu⁻¹ qu`, what the solver's
/// convergence test reads before it makes the forward pass) equals the forward pass's `−∇J'Δ`,
/// on random problems and plans, to 1e-10 relative; a stop above it skips the forward pass.
#[test]
fn the_backward_pass_decrement_is_the_forward_pass_slope() {
    let mut r = rng(12);
    for n in [1usize, 7, 40] {
        let pb: Problem<4, 2> = random_problem(&mut r, n, &[2, 4, 6]);
        let (x, u) = random_plan::<4, 2>(&mut r, n, false);
        let mut ws = Workspace::new(&pb);
        let mut dx = vec![SVector::zeros(); n + 1];
        let mut du = vec![SVector::zeros(); n];
        let mut step = |stop: f64, dx: &mut [SVector<f64, 4>], du: &mut [SVector<f64, 2>]| {
            newton_step_unless_converged(&pb, &x, &u, &mut ws, dx, du, None, stop)
        };
        let fwd =
            step(f64::NEG_INFINITY, &mut dx, &mut du).expect("no stop: the forward pass is made");
        // A sentinel the forward pass would overwrite.
        dx.iter_mut().for_each(|v| v.fill(7.0));
        du.iter_mut().for_each(|v| v.fill(7.0));
        let back = step(f64::INFINITY, &mut dx, &mut du)
            .expect_err("stop at infinity: converged after the backward pass");
        assert!(fwd > 0.0 && back > 0.0);
        assert!(
            (fwd - back).abs() <= 1e-10 * fwd,
            "N {n}: forward {fwd:e} vs backward {back:e}"
        );
        assert!(
            dx.iter().all(|v| v.iter().all(|e| *e == 7.0))
                && du.iter().all(|v| v.iter().all(|e| *e == 7.0)),
            "N {n}: the skipped forward pass wrote into the direction"
        );
    }
}

/// The backward pass alone (what backtracking makes) leaves the same gains as the whole step,
/// bit for bit, and returns the step's backward `λ²`.
#[test]
fn the_gains_only_pass_is_the_steps_backward_pass() {
    let mut r = rng(13);
    for n in [1usize, 7, 40] {
        let pb: Problem<4, 2> = random_problem(&mut r, n, &[2, 4, 6]);
        let (x, u) = random_plan::<4, 2>(&mut r, n, false);
        let mut dx = vec![SVector::zeros(); n + 1];
        let mut du = vec![SVector::zeros(); n];
        let mut whole = Workspace::new(&pb);
        let back = newton_step_unless_converged(
            &pb,
            &x,
            &u,
            &mut whole,
            &mut dx,
            &mut du,
            None,
            f64::INFINITY,
        )
        .expect_err("stop at infinity: the backward pass's λ²");
        let mut alone = Workspace::new(&pb);
        let l = newton_gains_unless_converged(&pb, &x, &u, &mut alone, f64::NEG_INFINITY)
            .expect("no stop");
        assert_eq!(l, back, "N {n}");
        assert_eq!(alone.gains().0, whole.gains().0, "N {n}: K");
        assert_eq!(alone.gains().1, whole.gains().1, "N {n}: k");
        assert_eq!(
            newton_gains_unless_converged(&pb, &x, &u, &mut alone, f64::INFINITY),
            Err(back),
            "N {n}: a stop above it"
        );
    }
}

#[test]
fn newton_step_handles_exactly_singular_state_hessians() {
    // All state terms quartic and every state exactly zero: every Q_k block is exactly zero,
    // which the thesis's H⁻¹ form (Alg. 4.1) cannot invert (erratum 5).
    let mut r = rng(11);
    let n = 30;
    let mut pb: Problem<4, 2> = random_problem(&mut r, n, &[4]);
    pb.terms
        .retain(|t| !matches!(t.kind, StageTermKind::Linear(..)));
    let x = vec![SVector::<f64, 4>::zeros(); n + 1];
    let u: Vec<SVector<f64, 2>> = (0..n)
        .map(|_| SVector::from_fn(|_, _| normal(&mut r)))
        .collect();
    let mut ws = Workspace::new(&pb);
    let mut dx = vec![SVector::zeros(); n + 1];
    let mut du = vec![SVector::zeros(); n];
    let lambda2 = newton_step(&pb, &x, &u, &mut ws, &mut dx, &mut du);
    let (rx, ru) = dense::newton_step(&pb, &x, &u);
    assert!(lambda2.is_finite() && lambda2 > 0.0);
    for k in 0..n {
        assert!((du[k] - ru[k]).amax() < 1e-10 * (1.0 + ru[k].amax()));
        assert!((dx[k] - rx[k]).amax() < 1e-10 * (1.0 + rx[k].amax()));
    }
}

#[test]
fn with_all_powers_two_one_newton_step_reaches_finite_horizon_lqr() {
    let mut r = rng(21);
    for n in [1usize, 10, 50] {
        let a = SMatrix::<f64, 4, 4>::identity()
            + SMatrix::<f64, 4, 4>::from_fn(|_, _| 0.1 * normal(&mut r));
        let b = SMatrix::<f64, 4, 2>::from_fn(|_, _| 0.2 * normal(&mut r));
        let qd = [1.0, 2.0, 0.5, 0.1];
        let rd = [0.3, 0.7];
        let mut terms: Vec<StageTerm<4, 2>> = qd
            .iter()
            .enumerate()
            .map(|(i, &w)| StageTerm {
                kind: StageTermKind::State(i),
                weight: w,
                power: 2,
            })
            .collect();
        terms.extend(rd.iter().enumerate().map(|(i, &w)| StageTerm {
            kind: StageTermKind::Input(i),
            weight: w,
            power: 2,
        }));
        let pt = SMatrix::<f64, 4, 4>::from_diagonal(&SVector::from([3.0, 1.0, 1.0, 2.0]));
        let pb = Problem {
            a,
            b,
            terms,
            terminal: Some(pt),
            terminal_terms: Vec::new(),
            horizon: n,
        };
        let mut solver = Solver::new(pb, Settings::default()).unwrap();
        let x0 = SVector::<f64, 4>::from([0.1, -0.2, 0.05, 0.3]);
        let info = solver.solve(&x0, WarmStart::Zero);
        assert_eq!(info.status, Status::Converged);
        assert_eq!(
            info.iterations, 1,
            "one Newton step solves a quadratic problem"
        );

        let ad = DMatrix::from_column_slice(4, 4, a.as_slice());
        let bd = DMatrix::from_column_slice(4, 2, b.as_slice());
        let q = DMatrix::from_diagonal(&DVector::from_row_slice(&qd));
        let rr = DMatrix::from_diagonal(&DVector::from_row_slice(&rd));
        // The terminal cost is the state terms at x_N plus x_N' P x_N.
        let pn = &q + DMatrix::from_column_slice(4, 4, pt.as_slice());
        let (gains, _) = lqr::finite_horizon_lqr(&ad, &bd, &q, &rr, &pn, n);
        let mut x = DVector::from_column_slice(x0.as_slice());
        for k in 0..n {
            let u_lqr = -&gains[k] * &x;
            let u = solver.inputs()[k];
            assert!(
                (u[0] - u_lqr[0]).abs() < 1e-10 && (u[1] - u_lqr[1]).abs() < 1e-10,
                "N {n} stage {k}: {u} vs {u_lqr}"
            );
            x = &ad * &x + &bd * &u_lqr;
        }
    }
}

fn fd_gradient_check<const NX: usize, const NU: usize>(seed: u64) {
    let mut r = rng(seed);
    let pb: Problem<NX, NU> = random_problem(&mut r, 3, &[2, 4, 6, 8]);
    let x = SVector::<f64, NX>::from_fn(|_, _| 0.7 * normal(&mut r));
    let u = SVector::<f64, NU>::from_fn(|_, _| 0.7 * normal(&mut r));
    let mut d = StageDerivatives::default();
    pb.stage_derivatives(&x, &u, &mut d);
    let StageDerivatives {
        q, r: rr, Q, S, R, ..
    } = d;
    // The derivatives at a displaced point: (q, r).
    let at = |x: &SVector<f64, NX>, u: &SVector<f64, NU>| {
        let mut d = StageDerivatives::default();
        pb.stage_derivatives(x, u, &mut d);
        (d.q, d.r)
    };
    let h = 1e-6;
    let tol = |v: f64| 1e-6 * (1.0 + v.abs());
    for i in 0..NX {
        let mut xp = x;
        let mut xm = x;
        xp[i] += h;
        xm[i] -= h;
        let g = (pb.stage_cost(&xp, &u) - pb.stage_cost(&xm, &u)) / (2.0 * h);
        assert!((g - q[i]).abs() < tol(g), "dℓ/dx{i}: fd {g} vs {}", q[i]);
        // Hessian columns from FD of the analytic gradient.
        let ((qp, rp), (qm, rm)) = (at(&xp, &u), at(&xm, &u));
        let col_q: SVector<f64, NX> = (qp - qm) / (2.0 * h);
        let col_s: SVector<f64, NU> = (rp - rm) / (2.0 * h);
        for j in 0..NX {
            assert!(
                (col_q[j] - Q[(j, i)]).abs() < tol(Q[(j, i)]),
                "Q[{j},{i}]: fd {} vs {}",
                col_q[j],
                Q[(j, i)]
            );
        }
        for j in 0..NU {
            assert!(
                (col_s[j] - S[(j, i)]).abs() < tol(S[(j, i)]),
                "S[{j},{i}]: fd {} vs {}",
                col_s[j],
                S[(j, i)]
            );
        }
    }
    for i in 0..NU {
        let mut up = u;
        let mut um = u;
        up[i] += h;
        um[i] -= h;
        let g = (pb.stage_cost(&x, &up) - pb.stage_cost(&x, &um)) / (2.0 * h);
        assert!((g - rr[i]).abs() < tol(g), "dℓ/du{i}: fd {g} vs {}", rr[i]);
        let ((qp, rp), (qm, rm)) = (at(&x, &up), at(&x, &um));
        let col_r: SVector<f64, NU> = (rp - rm) / (2.0 * h);
        let col_s: SVector<f64, NX> = (qp - qm) / (2.0 * h);
        for j in 0..NU {
            assert!((col_r[j] - R[(j, i)]).abs() < tol(R[(j, i)]), "R[{j},{i}]");
        }
        for j in 0..NX {
            assert!(
                (col_s[j] - S[(i, j)]).abs() < tol(S[(i, j)]),
                "S[{i},{j}] from du"
            );
        }
    }
    // Terminal.
    let mut qn = SVector::zeros();
    let mut Qn = SMatrix::zeros();
    pb.terminal_derivatives(&x, &mut qn, &mut Qn);
    for i in 0..NX {
        let mut xp = x;
        let mut xm = x;
        xp[i] += h;
        xm[i] -= h;
        let g = (pb.terminal_cost(&xp) - pb.terminal_cost(&xm)) / (2.0 * h);
        assert!((g - qn[i]).abs() < tol(g), "dℓN/dx{i}: fd {g} vs {}", qn[i]);
    }
}

#[test]
fn analytic_gradients_and_hessians_match_finite_differences() {
    fd_gradient_check::<2, 1>(31);
    fd_gradient_check::<4, 2>(32);
    fd_gradient_check::<6, 3>(33);
}

#[test]
fn cost_never_increases_across_iterations_and_iterates_stay_feasible() {
    let mut r = rng(41);
    // Both line searches; every trial of either is the step's closed-loop rollout, so each
    // iterate must be the rollout of its inputs bit for bit.
    for (seed, line_search) in (0..10).map(|s| {
        let ls = [LineSearch::Armijo, LineSearch::Exact][s % 2];
        (s, ls)
    }) {
        let pb: Problem<4, 2> = random_problem(&mut r, 40, &[2, 4, 6]);
        let settings = Settings {
            max_iterations: 1,
            line_search,
            ..Settings::default()
        };
        let mut solver = Solver::new(pb.clone(), settings).unwrap();
        let x0 = SVector::<f64, 4>::from_fn(|_, _| normal(&mut r));
        let mut last = f64::INFINITY;
        let mut warm = WarmStart::Cold;
        let mut converged = false;
        for it in 0..60 {
            let info = solver.solve(&x0, warm);
            warm = WarmStart::Previous;
            assert!(
                info.objective <= last,
                "seed {seed} ({line_search:?}) iteration {it}: {} > {last}",
                info.objective
            );
            last = info.objective;
            // Dynamically feasible: the rollout of its inputs, bit for bit, and `A x + B u` to
            // rounding (nalgebra's products, another order of the sums).
            let (x, u) = (solver.states(), solver.inputs());
            let mut rolled = vec![SVector::<f64, 4>::zeros(); 41];
            pb.rollout(&x0, u, &mut rolled);
            assert_eq!(
                x,
                &rolled[..],
                "seed {seed} ({line_search:?}): not the rollout"
            );
            for k in 0..40 {
                let want = pb.a * x[k] + pb.b * u[k];
                assert!(
                    (x[k + 1] - want).amax() <= 1e-13 * want.amax().max(1.0),
                    "seed {seed} ({line_search:?}): stage {k} is not A x + B u"
                );
            }
            if info.status == Status::Converged {
                converged = true;
                break;
            }
        }
        assert!(
            converged,
            "seed {seed} ({line_search:?}): not converged in 60 iterations"
        );
    }
}

#[test]
fn converged_plan_has_zero_reduced_gradient() {
    // Independent optimality check: at the optimum the gradient of J(u) (by finite
    // differences of the rollout cost) vanishes.
    let mut r = rng(51);
    let pb: Problem<4, 2> = random_problem(&mut r, 15, &[2, 4]);
    let mut solver = Solver::new(pb.clone(), Settings::default()).unwrap();
    let x0 = SVector::<f64, 4>::from([0.3, -0.2, 0.1, 0.4]);
    let info = solver.solve(&x0, WarmStart::Cold);
    assert_eq!(info.status, Status::Converged);
    let u: Vec<_> = solver.inputs().to_vec();
    let mut x = vec![SVector::zeros(); 16];
    let cost = |u: &[SVector<f64, 2>], x: &mut [SVector<f64, 4>]| {
        pb.rollout(&x0, u, x);
        pb.objective(x, u)
    };
    let j0 = cost(&u, &mut x);
    let h = 1e-6;
    for k in 0..15 {
        for i in 0..2 {
            let mut up = u.clone();
            let mut um = u.clone();
            up[k][i] += h;
            um[k][i] -= h;
            let g = (cost(&up, &mut x) - cost(&um, &mut x)) / (2.0 * h);
            assert!(g.abs() < 1e-6 * (1.0 + j0), "dJ/du[{k}][{i}] = {g:e}");
        }
    }
}

#[test]
fn a_non_finite_initial_state_is_refused_with_a_status() {
    let mut r = rng(61);
    let pb: Problem<2, 1> = random_problem(&mut r, 10, &[4]);
    let mut solver = Solver::new(pb, Settings::default()).unwrap();
    let info = solver.solve(&SVector::from([f64::NAN, 0.0]), WarmStart::Cold);
    assert_eq!(info.status, Status::InvalidInput);
    assert!(solver.inputs().iter().all(|u| u[0] == 0.0));
}

/// The unstable ankle-hip body (Table 6.2's weights and state) over N = 160 stages of 0.1 s, 4×
/// the thesis's horizon: its open-loop growth over the horizon is about 1e28, and along the LQ
/// seed the quartic terms' Hessians vanish in the tail (the plain Newton step there has
/// |dx_N| ≈ 1e10). From the cold start (the seed) and from zero inputs (a rollout with states
/// near 1e28), both line searches converge to one optimum (relative 1e-10; Clarabel's value,
/// 9.0113864699249, is checked by `stance-bench`'s clarabel_agreement test), and the plan is a
/// rollout of its inputs bit for bit. Before the closed-loop trials and the proximal safeguard
/// these stalled at the seed (J = 3302), or ended "converged" at 1.8e17 from zero inputs.
#[test]
fn a_long_horizon_on_the_unstable_body_converges_from_any_start() {
    let n = 160;
    let (pb, x0) = ankle_hip_from_table_6_2(n);
    let mut objectives = Vec::new();
    for line_search in [LineSearch::Armijo, LineSearch::Exact] {
        for (name, warm) in [("cold", WarmStart::Cold), ("zero", WarmStart::Zero)] {
            let settings = Settings {
                max_iterations: 300,
                line_search,
                ..Settings::default()
            };
            let mut solver = Solver::new(pb.clone(), settings).unwrap();
            let info = solver.solve(&x0, warm);
            assert_eq!(
                info.status,
                Status::Converged,
                "{line_search:?} {name}: {info:?}"
            );
            let (x, u) = (solver.states(), solver.inputs());
            let mut rolled = vec![SVector::<f64, 4>::zeros(); n + 1];
            pb.rollout(&x0, u, &mut rolled);
            assert_eq!(x, &rolled[..], "{line_search:?} {name}: not the rollout");
            objectives.push((format!("{line_search:?} {name}"), info.objective));
        }
    }
    let best = objectives.iter().map(|o| o.1).fold(f64::INFINITY, f64::min);
    for (name, j) in &objectives {
        assert!(
            (j - best).abs() <= 1e-10 * best,
            "{name}: J = {j} against {best} ({objectives:?})"
        );
    }
    assert!((best - 9.011386469925).abs() < 1e-8, "{best}");
}

/// A solve that makes no iteration returns its start: from a cold start on the ankle-hip body
/// that is the LQ seed (it costs less than zero inputs from Table 6.2's state), and the seed is a
/// rollout of its inputs bit for bit, as every plan (`Problem::rollout_closed_loop`).
#[test]
fn the_cold_start_is_a_rollout_of_its_inputs() {
    use stance_controller::solver::budget::IterationCap;
    let (pb, x0) = ankle_hip_from_table_6_2(40);
    let mut solver = Solver::new(pb.clone(), Settings::default()).unwrap();
    let info = solver.solve_with_budget(&x0, WarmStart::Cold, &mut IterationCap(0));
    assert_eq!(info.status, Status::Fallback);
    assert!(
        solver.inputs().iter().any(|u| u.amax() > 0.0),
        "the seed, not zeros"
    );
    let mut rolled = vec![SVector::<f64, 4>::zeros(); 41];
    pb.rollout(&x0, solver.inputs(), &mut rolled);
    assert_eq!(solver.states(), &rolled[..]);
}

/// The shipped ankle-hip scenario's problem over `n` stages, and Table 6.2's initial state.
fn ankle_hip_from_table_6_2(n: usize) -> (Problem<4, 2>, SVector<f64, 4>) {
    let path = format!(
        "{}/../scenarios/ankle-hip-ankle-strategy.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let sc = stance_common::Scenario::load(&path).unwrap();
    let pb = stance_controller::from_scenario::problem::<4, 2>(&sc, sc.dt_s, n).unwrap();
    (pb, SVector::from_column_slice(&sc.initial_state()))
}
