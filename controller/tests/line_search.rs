//! The exact (polynomial) line search against independent references: the rolled-out cost
//! along the direction, a brute-force 1-D minimisation, and Armijo's plans.

mod common;

use common::{normal, random_plan, random_problem, rng};
use nalgebra::SVector;
use stance_controller::problem::Problem;
use stance_controller::solver::line_search::{cost_polynomial, eval, minimise_on};
use stance_controller::solver::riccati::{Workspace, newton_step_unless_converged};
use stance_controller::solver::{Costs, LineSearch, Settings, Solver, Status, WarmStart};

/// A problem, a plan, and the Newton direction there.
#[allow(clippy::type_complexity)]
fn at_a_plan(
    seed: u64,
) -> (
    Problem<4, 2>,
    SVector<f64, 4>,
    Vec<SVector<f64, 4>>,
    Vec<SVector<f64, 2>>,
    Vec<SVector<f64, 4>>,
    Vec<SVector<f64, 2>>,
) {
    let mut r = rng(seed);
    let pb: Problem<4, 2> = random_problem(&mut r, 30, &[2, 4, 6]);
    let (_, u) = random_plan::<4, 2>(&mut r, 30, false);
    let x0 = SVector::<f64, 4>::from_fn(|_, _| normal(&mut r));
    let mut solver = Solver::new(pb.clone(), Settings::default()).unwrap();
    solver.set_plan(&x0, &u);
    solver.newton_step();
    let (dx, du) = solver.direction();
    let (x, u) = (solver.states().to_vec(), solver.inputs().to_vec());
    (pb, x0, x, u, dx.to_vec(), du.to_vec())
}

fn cost_at(
    pb: &Problem<4, 2>,
    x0: &SVector<f64, 4>,
    u: &[SVector<f64, 2>],
    du: &[SVector<f64, 2>],
    a: f64,
) -> f64 {
    let ut: Vec<SVector<f64, 2>> = u.iter().zip(du).map(|(u, d)| u + d * a).collect();
    let mut xt = vec![SVector::<f64, 4>::zeros(); pb.horizon + 1];
    pb.rollout(x0, &ut, &mut xt);
    pb.objective(&xt, &ut)
}

/// The polynomial's value is the rolled-out cost at every step tried (relative 1e-11), and
/// its slope at 0 is the Newton direction's directional derivative.
#[test]
fn the_cost_along_the_newton_direction_is_the_polynomial() {
    for seed in 0..20 {
        let (pb, x0, x, u, dx, du) = at_a_plan(seed);
        let c = cost_polynomial(&Costs::new(&pb), &x, &u, &dx, &du);
        for a in [0.0, 0.3, 1.0, 2.5, 7.0] {
            let (p, _) = eval(&c, a);
            let j = cost_at(&pb, &x0, &u, &du, a);
            assert!(
                (p - j).abs() <= 1e-11 * j.abs().max(1.0),
                "seed {seed} α {a}: {p} vs {j}"
            );
        }
        assert!(c[1] < 0.0, "seed {seed}: not a descent direction");
    }
}

/// The polynomial the Newton step's forward pass forms (per-coordinate partial sums, what the
/// solver's exact line search uses) equals the separate pass's coefficients to 1e-13 relative.
#[test]
fn the_forward_pass_forms_the_same_polynomial() {
    for seed in 0..20 {
        let (pb, _, x, u, _, _) = at_a_plan(200 + seed);
        let n = pb.horizon;
        let mut ws = Workspace::new(&pb);
        let (mut dx, mut du) = (vec![SVector::zeros(); n + 1], vec![SVector::zeros(); n]);
        let mut fused = [0.0; 17];
        newton_step_unless_converged(
            &pb,
            &x,
            &u,
            &mut ws,
            &mut dx,
            &mut du,
            Some(&mut fused),
            f64::NEG_INFINITY,
        )
        .expect("no stop");
        let separate = cost_polynomial(&Costs::new(&pb), &x, &u, &dx, &du);
        let scale = separate.iter().fold(0.0f64, |m, c| m.max(c.abs()));
        for (i, (f, s)) in fused.iter().zip(&separate).enumerate() {
            assert!(
                (f - s).abs() <= 1e-13 * scale,
                "seed {seed} coefficient {i}: {f} vs {s}"
            );
        }
    }
}

/// The backward pass that keeps the gradients and the forward pass after it (`direction`, as
/// the solver's exact search makes them) are the one-call Newton step, bit for bit: the gains,
/// the direction, its polynomial and `λ²`.
#[test]
fn the_split_newton_step_is_the_one_call_step_bit_for_bit() {
    use stance_controller::solver::riccati::{
        direction, newton_gains_keeping_gradient_unless_converged,
    };
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    for seed in 0..20 {
        let (pb, _, x, u, _, _) = at_a_plan(300 + seed);
        let n = pb.horizon;
        let (mut one, mut two) = (Workspace::new(&pb), Workspace::new(&pb));
        let (mut dx1, mut du1) = (vec![SVector::zeros(); n + 1], vec![SVector::zeros(); n]);
        let (mut dx2, mut du2) = (dx1.clone(), du1.clone());
        let (mut c1, mut c2) = ([0.0; 17], [0.0; 17]);
        let stop = f64::NEG_INFINITY;
        let l1 = newton_step_unless_converged(
            &pb,
            &x,
            &u,
            &mut one,
            &mut dx1,
            &mut du1,
            Some(&mut c1),
            stop,
        )
        .expect("no stop");
        newton_gains_keeping_gradient_unless_converged(&pb, &x, &u, &mut two, stop)
            .expect("no stop");
        let l2 = direction(&pb, &x, &u, &mut two, &mut dx2, &mut du2, Some(&mut c2));
        assert_eq!(l1.to_bits(), l2.to_bits(), "seed {seed}: λ²");
        assert_eq!(bits(&c1), bits(&c2), "seed {seed}: polynomial");
        for k in 0..n {
            assert_eq!(one.gains().0[k], two.gains().0[k], "seed {seed}: K_{k}");
            assert_eq!(
                bits(du1[k].as_slice()),
                bits(du2[k].as_slice()),
                "seed {seed}: du_{k}"
            );
        }
        for k in 0..=n {
            assert_eq!(
                bits(dx1[k].as_slice()),
                bits(dx2[k].as_slice()),
                "seed {seed}: dx_{k}"
            );
        }
    }
}

/// The exact step's cost equals a golden-section minimisation of the rolled-out cost on
/// [0, 8] (to an interval of 1e-12) within 1e-10 relative.
#[test]
fn the_exact_step_is_the_brute_force_minimiser_along_the_line() {
    for seed in 0..20 {
        let (pb, x0, x, u, dx, du) = at_a_plan(100 + seed);
        let c = cost_polynomial(&Costs::new(&pb), &x, &u, &dx, &du);
        let a_exact = minimise_on(&c, 8.0);
        let g = (5f64.sqrt() - 1.0) / 2.0;
        let (mut lo, mut hi) = (0.0, 8.0);
        while hi - lo > 1e-12 {
            let (m1, m2) = (hi - g * (hi - lo), lo + g * (hi - lo));
            if cost_at(&pb, &x0, &u, &du, m1) < cost_at(&pb, &x0, &u, &du, m2) {
                hi = m2;
            } else {
                lo = m1;
            }
        }
        let (je, jb) = (
            cost_at(&pb, &x0, &u, &du, a_exact),
            cost_at(&pb, &x0, &u, &du, 0.5 * (lo + hi)),
        );
        assert!(
            je <= jb + 1e-10 * jb.abs().max(1.0),
            "seed {seed}: exact {je} (α {a_exact}) vs brute force {jb} (α {})",
            0.5 * (lo + hi)
        );
    }
}

/// Whole solves from 100 random states: the exact line search converges wherever Armijo
/// does, to a plan no worse (relative 1e-9, the solver's tolerance scale), in fewer Newton
/// iterations in total.
#[test]
fn exact_line_search_is_never_worse_than_armijo_and_needs_fewer_iterations() {
    let mut r = rng(7);
    let pb: Problem<4, 2> = random_problem(&mut r, 40, &[4, 6]);
    // Far from the optimum a sixth power needs many Armijo iterations: room for them.
    let armijo = Settings {
        max_iterations: 500,
        line_search: LineSearch::Armijo,
        ..Settings::default()
    };
    let exact = Settings {
        line_search: LineSearch::Exact,
        ..armijo.clone()
    };
    let mut a = Solver::new(pb.clone(), armijo).unwrap();
    let mut e = Solver::new(pb, exact).unwrap();
    let (mut ia, mut ie) = (0, 0);
    for i in 0..100 {
        let x0 = SVector::<f64, 4>::from_fn(|_, _| 2.0 * normal(&mut r));
        let sa = a.solve(&x0, WarmStart::Zero);
        let se = e.solve(&x0, WarmStart::Zero);
        assert_eq!(sa.status, Status::Converged, "{i}: Armijo {sa:?}");
        assert_eq!(se.status, Status::Converged, "{i}: exact {se:?}");
        assert!(
            se.objective <= sa.objective * (1.0 + 1e-9) + 1e-12,
            "{i}: exact {} > Armijo {}",
            se.objective,
            sa.objective
        );
        ia += sa.iterations;
        ie += se.iterations;
    }
    eprintln!("Newton iterations over 100 solves: Armijo {ia}, exact {ie}");
    assert!(ie < ia, "exact {ie} ≥ Armijo {ia}");
}

/// Issue 15's measure, on a coarse grid (every 10th point per axis of Table 4.2's, 1281 cold
/// solves per map): over the four chapter-4 torque maps, the exact line search converges at
/// every point, as Armijo does, with a median no higher and fewer iterations in all.
/// (The full maps: `stance torque-map SCENARIO --line-search exact`; figures in
/// docs/scenarios.md.)
#[test]
fn over_the_torque_maps_exact_needs_fewer_iterations_and_converges_everywhere() {
    use stance_common::Scenario;
    use stance_common::scenario::LineSearchKind;
    use stance_controller::map::{TorqueMap, thesis_grid_deg};
    let (x1, x2) = thesis_grid_deg(10);
    for mn in ["11", "12", "21", "22"] {
        let path = format!(
            "{}/../scenarios/thesis/ch4-sip-{mn}-transient.toml",
            env!("CARGO_MANIFEST_DIR")
        );
        let mut s = Scenario::load(&path).unwrap();
        let mut map = |kind| {
            s.controller.line_search = kind;
            let m = TorqueMap::build(&s, s.dt_s, s.controller.horizon, &x1, &x2).unwrap();
            let mut it = m.iterations.clone();
            it.sort_unstable();
            (m.not_converged, it[it.len() / 2], it.iter().sum::<u32>())
        };
        let (nc_a, median_a, total_a) = map(LineSearchKind::Armijo);
        let (nc_e, median_e, total_e) = map(LineSearchKind::Exact);
        eprintln!(
            "[{mn}] Armijo: median {median_a}, total {total_a}; exact: median {median_e}, total {total_e}"
        );
        assert_eq!((nc_a, nc_e), (0, 0), "[{mn}] not converged (Armijo, exact)");
        if mn == "11" {
            // All powers 2: the LQ seed is the optimum, no Newton iteration is needed.
            assert_eq!(
                (total_a, total_e),
                (0, 0),
                "[11] iterations (Armijo, exact)"
            );
        } else {
            assert!(
                median_e <= median_a,
                "[{mn}] median {median_e} > {median_a}"
            );
            assert!(total_e < total_a, "[{mn}] total {total_e} ≥ {total_a}");
        }
    }
}

/// An exact step shorter than Armijo's shortest trial is refused, so the solve turns to the
/// ridged step instead of stalling: ankle-hip at N = 160 from (0.2, 0.1, 0.1, −0.1), where the
/// first direction's tail states are about 1e12 and the polynomial's minimiser 8e-18, took that
/// step again and again until the iteration cap (60 iterations with a cap of 200, 3 % above the
/// optimum at the default 50); now it converges in 9, to Armijo's optimum.
#[test]
fn the_exact_line_search_does_not_stall_on_a_step_of_nothing() {
    use stance_common::Scenario;
    use stance_controller::from_scenario;
    let path = format!(
        "{}/../scenarios/ankle-hip-ankle-strategy.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let sc = Scenario::load(&path).unwrap();
    let pb = from_scenario::problem::<4, 2>(&sc, sc.dt_s, 160).unwrap();
    let x0 = SVector::<f64, 4>::new(0.2, 0.1, 0.1, -0.1);
    let solve = |line_search| {
        let settings = Settings {
            line_search,
            ..Settings::default()
        };
        Solver::new(pb.clone(), settings)
            .unwrap()
            .solve(&x0, WarmStart::Cold)
    };
    let (a, e) = (solve(LineSearch::Armijo), solve(LineSearch::Exact));
    assert_eq!(a.status, Status::Converged, "Armijo {a:?}");
    assert_eq!(e.status, Status::Converged, "exact {e:?}");
    assert!(e.iterations <= 20, "exact: {e:?}");
    assert!(
        (e.objective - a.objective).abs() <= 1e-10 * a.objective,
        "exact {} against Armijo {}",
        e.objective,
        a.objective
    );
}

/// Both line searches converge from every start of a grid (72 starts: the two angles from −0.3
/// to 0.3 rad, the velocities 0 and ±0.3 rad/s) at N = 160 on the ankle-hip and coordination
/// scenarios. Before the exact search refused steps shorter than Armijo's shortest trial, 16 and
/// 28 of these exact solves stopped at the iteration cap (50) above the optimum.
#[test]
fn every_line_search_converges_to_the_same_optimum_from_a_grid_of_starts_at_a_long_horizon() {
    use stance_common::Scenario;
    use stance_controller::from_scenario;
    for f in [
        "ankle-hip-ankle-strategy.toml",
        "thesis/ch6-coordination.toml",
    ] {
        let path = format!("{}/../scenarios/{f}", env!("CARGO_MANIFEST_DIR"));
        let sc = Scenario::load(&path).unwrap();
        let pb = from_scenario::problem::<4, 2>(&sc, sc.dt_s, 160).unwrap();
        // The optimum each line search reaches from each start: the same one (the problem is
        // strictly convex), to 1e-9 of the objective.
        let mut optima: Vec<Vec<f64>> = Vec::new();
        for line_search in LineSearch::ALL {
            let settings = Settings {
                line_search,
                ..Settings::default()
            };
            let mut s = Solver::new(pb.clone(), settings).unwrap();
            let mut objectives = Vec::new();
            for a in [-0.3, -0.1, -0.02, 0.02, 0.1, 0.3] {
                for b in [-0.3, -0.05, 0.05, 0.3] {
                    for v in [-0.3, 0.0, 0.3] {
                        let x0 = SVector::<f64, 4>::new(a, b, v, -0.5 * v);
                        let info = s.solve(&x0, WarmStart::Cold);
                        assert_eq!(
                            info.status,
                            Status::Converged,
                            "{f} {line_search:?} from {:?}: {info:?}",
                            x0.as_slice()
                        );
                        objectives.push(info.objective);
                    }
                }
            }
            optima.push(objectives);
        }
        for other in &optima[1..] {
            for (k, (a, o)) in optima[0].iter().zip(other).enumerate() {
                assert!((a - o).abs() <= 1e-9 * a.abs(), "{f} start {k}: {a} vs {o}");
            }
        }
    }
}

/// The exact search's unit step (`line_search::unit_step`, `Settings::unit_step`): taken where
/// the quadratic model predicts the Newton step's cost, refused where the fourth powers move the
/// minimiser from 1; and solves with it reach the optimum solves without it reach.
#[test]
fn the_unit_step_is_taken_where_newton_converges_quadratically_and_changes_no_optimum() {
    use stance_common::Scenario;
    use stance_controller::from_scenario;
    use stance_controller::solver::budget::IterationCap;
    use stance_controller::solver::line_search::unit_step;
    use stance_controller::solver::riccati::newton_step;
    let load = |f: &str| {
        let path = format!("{}/../scenarios/{f}", env!("CARGO_MANIFEST_DIR"));
        Scenario::load(&path).unwrap()
    };
    let sc = load("ankle-hip-ankle-strategy.toml");
    let pb = from_scenario::problem::<4, 2>(&sc, sc.dt_s, 40).unwrap();
    let costs = Costs::new(&pb);
    let lean = SVector::<f64, 4>::new(0.02, 0.01, 0.0, 0.0);
    let exact = Settings {
        line_search: LineSearch::Exact,
        ..Settings::default()
    };
    // At the plan after `k` exact iterations from the lean: the unit step's verdict and the
    // exact minimiser along the direction there.
    let at_from = |x0: &SVector<f64, 4>, k: usize| {
        let mut s = Solver::new(pb.clone(), exact.clone()).unwrap();
        s.solve_with_budget(x0, WarmStart::Cold, &mut IterationCap(k));
        let (x, u) = (s.states().to_vec(), s.inputs().to_vec());
        let mut ws = Workspace::new(&pb);
        let (mut dx, mut du) = (vec![SVector::zeros(); 41], vec![SVector::zeros(); 40]);
        let lambda2 = newton_step(&pb, &x, &u, &mut ws, &mut dx, &mut du);
        let alpha = minimise_on(&cost_polynomial(&costs, &x, &u, &dx, &du), 8.0);
        let j0 = costs.objective(&x, &u);
        let (mut ut, mut xt) = (u.clone(), x.clone());
        let taken = unit_step(
            &pb,
            &costs,
            ws.gains(),
            &exact,
            j0,
            lambda2,
            (&x, &u),
            &mut ut,
            &mut xt,
        );
        // Armijo's verdict on the same trial at 1, for comparison.
        let armijo = costs.objective(&xt, &ut) <= j0 - exact.armijo * lambda2;
        (lambda2, alpha, taken.map(|j| (j, ut)), armijo)
    };
    let at = |k: usize| {
        let (l, a, t, _) = at_from(&lean, k);
        (l, a, t)
    };
    // After the first step from Table 6.2's state the fourth powers want a step of 2.45: the
    // unit step passes Armijo's test there but not the model's, so it is refused.
    let (_, a, t, armijo) = at_from(&SVector::from_column_slice(&sc.initial_state()), 1);
    assert!(a > 2.0 && armijo, "α* {a}, Armijo's test {armijo}");
    assert!(t.is_none(), "unit step taken where α* is {a}");
    // From the LQ seed the minimiser is far from 1 (0.063): refused.
    let (l0, a0, t0) = at(0);
    assert!((a0 - 1.0).abs() > 0.5, "α* {a0} at the seed");
    assert!(t0.is_none(), "unit step taken at the seed (α* {a0})");
    // Two steps on, the decrement has fallen by more than a hundredfold in the last step and
    // the minimiser is 1 to within 5 % (1.020): taken, its plan the trial at 1 and its cost the
    // objective's there.
    let (l1, _, _) = at(1);
    let (l2, a2, t2) = at(2);
    assert!(
        l1 < l0 && l2 <= 1e-2 * l1,
        "decrements {l0:e} {l1:e} {l2:e}"
    );
    assert!((a2 - 1.0).abs() < 0.05, "α* {a2} after two steps");
    let (j2, u2) = t2.expect("unit step refused in the quadratic phase");
    let mut x2 = vec![SVector::zeros(); 41];
    pb.rollout(&lean, &u2, &mut x2);
    assert_eq!(j2.to_bits(), costs.objective(&x2, &u2).to_bits());

    // Whole solves with and without it: the same optimum (1e-10 of the objective) and status,
    // cold and shifted warm, on three models and five starts; no more iterations in all.
    let (mut with, mut without) = (0, 0);
    for f in [
        "ankle-hip-ankle-strategy.toml",
        "thesis/ch6-coordination.toml",
        "ankle-hip-cop-transient.toml",
    ] {
        let sc = load(f);
        let pb = from_scenario::problem::<4, 2>(&sc, sc.dt_s, 40).unwrap();
        let off = Settings {
            unit_step: false,
            ..exact.clone()
        };
        let (mut a, mut b) = (
            Solver::new(pb.clone(), exact.clone()).unwrap(),
            Solver::new(pb.clone(), off).unwrap(),
        );
        for x0 in [
            SVector::<f64, 4>::from_column_slice(&sc.initial_state()),
            lean,
            SVector::<f64, 4>::new(-0.2, 0.1, 0.0, 0.3),
            SVector::<f64, 4>::new(0.1, -0.1, 0.2, 0.0),
            SVector::<f64, 4>::new(0.05, 0.05, -0.1, 0.1),
        ] {
            for warm in [false, true] {
                // The warm case follows the cold one: both solvers hold their cold plans.
                let (sa, sb) = if warm {
                    let x1 = b.states()[1];
                    (
                        a.solve(&x1, WarmStart::Shifted),
                        b.solve(&x1, WarmStart::Shifted),
                    )
                } else {
                    (a.solve(&x0, WarmStart::Cold), b.solve(&x0, WarmStart::Cold))
                };
                assert_eq!(sa.status, Status::Converged, "{f} {x0:?}: {sa:?}");
                assert_eq!(sb.status, Status::Converged, "{f} {x0:?}: {sb:?}");
                assert!(
                    (sa.objective - sb.objective).abs() <= 1e-10 * sb.objective.abs(),
                    "{f} {x0:?} warm {warm}: {} with, {} without",
                    sa.objective,
                    sb.objective
                );
                with += sa.iterations;
                without += sb.iterations;
            }
        }
    }
    eprintln!("Newton iterations: {with} with the unit step, {without} without");
    assert!(
        with <= without,
        "{with} with the unit step, {without} without"
    );
}
