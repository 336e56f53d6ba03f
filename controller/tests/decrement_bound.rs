//! The decrement bound (`riccati::decrement_bound`), the solver's stop without a final pass,
//! against the full backward pass at the same plans: it is the decrement at the pass's own
//! plan, never below the decrement elsewhere, and the solves that stop by it return the plans
//! of the solves that make the pass, bit for bit.

mod common;

use common::{normal, random_plan, random_problem, rng};
use nalgebra::SVector;
use stance_common::Scenario;
use stance_controller::from_scenario;
use stance_controller::problem::Problem;
use stance_controller::solver::riccati::{
    Workspace, decrement_bound, lq_seed, newton_gains_unless_converged,
};
use stance_controller::solver::{LineSearch, Settings, Solver, Status, WarmStart};

/// `λ²` at `(x, u)` by a full backward pass (its own workspace).
fn decrement<const NX: usize, const NU: usize>(
    pb: &Problem<NX, NU>,
    x: &[SVector<f64, NX>],
    u: &[SVector<f64, NU>],
) -> f64 {
    let mut ws = Workspace::new(pb);
    newton_gains_unless_converged(pb, x, u, &mut ws, f64::NEG_INFINITY).unwrap()
}

/// On random problems with every kind of term (squares, fourth and sixth powers on states and
/// inputs, linear forms with and without inputs, a terminal `P` or none): at the pass's own
/// plan the bound is the pass's decrement (relative 1e-10: the same recursion in another
/// order), and at plans moved from it by 1e-6 to 1 (relative) it is never below the decrement a
/// pass there finds (relative 1e-12), and within 1 % of it at the smallest move.
#[test]
fn the_bound_is_the_decrement_at_the_passs_plan_and_never_below_it_elsewhere() {
    let mut bounded = 0;
    for seed in 0..30 {
        let mut r = rng(seed);
        let n = 30;
        let pb: Problem<4, 2> = random_problem(&mut r, n, &[2, 4, 6]);
        let (_, up) = random_plan::<4, 2>(&mut r, n, false);
        let x0 = SVector::<f64, 4>::from_fn(|_, _| normal(&mut r));
        let mut xp = vec![SVector::zeros(); n + 1];
        pb.rollout(&x0, &up, &mut xp);
        let mut ws = Workspace::new(&pb);
        let lp = newton_gains_unless_converged(&pb, &xp, &up, &mut ws, f64::NEG_INFINITY).unwrap();
        let at_own =
            decrement_bound(&pb, (&xp, &up), (&xp, &up), &ws).expect("c = 1 at its own plan");
        assert!(
            (at_own - lp).abs() <= 1e-10 * lp,
            "seed {seed}: bound {at_own} at the pass's plan, pass {lp}"
        );
        for scale in [1e-6, 1e-3, 1e-1, 1.0] {
            let u: Vec<SVector<f64, 2>> = up
                .iter()
                .map(|u| {
                    u + SVector::<f64, 2>::from_fn(|_, _| scale * normal(&mut r))
                        * u.amax().max(0.1)
                })
                .collect();
            let mut x = vec![SVector::zeros(); n + 1];
            pb.rollout(&x0, &u, &mut x);
            let l = decrement(&pb, &x, &u);
            match decrement_bound(&pb, (&x, &u), (&xp, &up), &ws) {
                Some(b) => {
                    bounded += 1;
                    assert!(
                        b >= l * (1.0 - 1e-12),
                        "seed {seed}, scale {scale}: bound {b} < decrement {l}"
                    );
                    if scale == 1e-6 {
                        assert!(
                            b <= l * (1.0 + 1e-2),
                            "seed {seed}: bound {b}, decrement {l}"
                        );
                    }
                }
                // A curvature ratio of 0: a term's value crossed zero exactly (not at small moves).
                None => assert!(scale >= 1e-1, "seed {seed}, scale {scale}: no bound"),
            }
        }
    }
    assert!(bounded >= 100, "only {bounded} of 120 moved plans bounded");
}

/// No bound from factors that are not the plain Hessian's: a ridged pass, or the LQ seed's gains.
#[test]
fn no_bound_from_a_ridged_pass_or_the_seed() {
    let mut r = rng(3);
    let n = 20;
    let pb: Problem<4, 2> = random_problem(&mut r, n, &[2, 4]);
    let (_, u) = random_plan::<4, 2>(&mut r, n, false);
    let x0 = SVector::<f64, 4>::from_fn(|_, _| normal(&mut r));
    let mut x = vec![SVector::zeros(); n + 1];
    pb.rollout(&x0, &u, &mut x);
    let mut ws = Workspace::new(&pb);
    newton_gains_unless_converged(&pb, &x, &u, &mut ws, f64::NEG_INFINITY).unwrap();
    assert!(decrement_bound(&pb, (&x, &u), (&x, &u), &ws).is_some());
    ws.set_state_ridge(Some([1e-3; 4]));
    newton_gains_unless_converged(&pb, &x, &u, &mut ws, f64::NEG_INFINITY).unwrap();
    assert_eq!(
        decrement_bound(&pb, (&x, &u), (&x, &u), &ws),
        None,
        "ridged"
    );
    ws.set_state_ridge(None);
    newton_gains_unless_converged(&pb, &x, &u, &mut ws, f64::NEG_INFINITY).unwrap();
    assert!(decrement_bound(&pb, (&x, &u), (&x, &u), &ws).is_some());
    let (mut us, mut xs) = (u.clone(), x.clone());
    lq_seed(&pb, &x0, &mut ws, &mut us, &mut xs);
    assert_eq!(
        decrement_bound(&pb, (&x, &u), (&x, &u), &ws),
        None,
        "after the seed"
    );
}

/// Cold solves from a grid of starts and a shifted warm solve after each, with both line
/// searches, on the ankle-hip model (N = 40), its COP model and the single pendulum, and on
/// random problems: with the bound's stop, the same status, iterations, objective and plan bit
/// for bit as with a final pass always, and a decrement no lower than that pass's (but for
/// rounding, a millionth of the tolerance); and on the three models most converged solves stop
/// by the bound.
#[test]
fn solves_that_stop_by_the_bound_return_the_plans_of_solves_that_make_the_pass() {
    fn compare<const NX: usize, const NU: usize>(
        name: &str,
        pb: &Problem<NX, NU>,
        starts: &[SVector<f64, NX>],
    ) -> (usize, usize) {
        let (mut by_bound, mut converged) = (0, 0);
        for ls in [LineSearch::Armijo, LineSearch::Exact] {
            let on = Settings {
                line_search: ls,
                max_iterations: 200,
                ..Settings::default()
            };
            let off = Settings {
                stop_by_bound: false,
                ..on.clone()
            };
            let (mut a, mut b) = (
                Solver::new(pb.clone(), on).unwrap(),
                Solver::new(pb.clone(), off).unwrap(),
            );
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            for (i, x0) in starts.iter().enumerate() {
                for warm in [WarmStart::Cold, WarmStart::Shifted] {
                    // The shifted solve starts from the cold plan's next state.
                    let x0 = match warm {
                        WarmStart::Cold => *x0,
                        _ => b.states()[1],
                    };
                    let (sa, sb) = (a.solve(&x0, warm), b.solve(&x0, warm));
                    let what = format!("{name} {ls:?} start {i} {warm:?}");
                    assert_eq!(
                        (sa.status, sa.iterations, sa.objective.to_bits()),
                        (sb.status, sb.iterations, sb.objective.to_bits()),
                        "{what}: {sa:?} vs {sb:?}"
                    );
                    let flat = |s: &Solver<NX, NU>| {
                        let mut v: Vec<f64> =
                            s.states().iter().flat_map(|x| x.iter().copied()).collect();
                        v.extend(s.inputs().iter().flat_map(|u| u.iter().copied()));
                        v
                    };
                    assert_eq!(bits(&flat(&a)), bits(&flat(&b)), "{what}: plans");
                    // Where both are at rounding level (the gradient itself rounding noise),
                    // the two computations may differ beyond 1e-12 relative: by a millionth of
                    // the tolerance at most, which both meet.
                    let stop = 1e-12 * sb.objective.abs().max(1e-18);
                    assert!(
                        sa.decrement >= sb.decrement * (1.0 - 1e-12) - 1e-6 * stop,
                        "{what}: decrement {} below the pass's {}",
                        sa.decrement,
                        sb.decrement
                    );
                    if sb.status == Status::Converged && sb.iterations > 0 {
                        converged += 1;
                        by_bound += usize::from(sa.decrement != sb.decrement);
                    }
                }
            }
        }
        eprintln!("{name}: {by_bound} of {converged} converged solves stopped by the bound");
        (by_bound, converged)
    }
    let most = |(by_bound, converged): (usize, usize), name: &str| {
        assert!(
            2 * by_bound > converged,
            "{name}: only {by_bound} of {converged} converged solves stopped by the bound"
        );
    };
    let scenario = |f: &str| {
        Scenario::load(format!("{}/../scenarios/{f}", env!("CARGO_MANIFEST_DIR"))).unwrap()
    };
    let grid4: Vec<SVector<f64, 4>> = [0.005, 0.02, 0.1, 0.3]
        .iter()
        .flat_map(|&s| {
            [
                [1.0, 0.5, 0.0, 0.0],
                [-1.0, 1.0, 0.5, 0.0],
                [0.3, -1.0, 0.0, 1.0],
            ]
            .map(|v| SVector::<f64, 4>::from_row_slice(&v) * s)
        })
        .collect();
    for f in [
        "ankle-hip-ankle-strategy.toml",
        "ankle-hip-cop-transient.toml",
    ] {
        let sc = scenario(f);
        let pb = from_scenario::problem::<4, 2>(&sc, sc.dt_s, 40).unwrap();
        most(compare(f, &pb, &grid4), f);
    }
    let sc = scenario("sip-2-2-transient.toml");
    let pb = from_scenario::problem::<2, 1>(&sc, sc.dt_s, sc.controller.horizon).unwrap();
    let grid2: Vec<SVector<f64, 2>> = [0.01, 0.05, 0.1, 0.2]
        .iter()
        .flat_map(|&s| {
            [[1.0, 0.0], [-0.5, 1.0], [1.0, -1.0]]
                .map(|v| SVector::<f64, 2>::from_row_slice(&v) * s)
        })
        .collect();
    most(compare("sip-2-2-transient.toml", &pb, &grid2), "sip-2-2");
    for seed in 0..4 {
        let mut r = rng(100 + seed);
        let pb: Problem<4, 2> = random_problem(&mut r, 30, &[2, 4, 6]);
        let starts: Vec<SVector<f64, 4>> = (0..6)
            .map(|_| SVector::from_fn(|_, _| normal(&mut r)))
            .collect();
        // Sixth powers and random linear forms: the bound's stop is rarer; the plans the same.
        compare(&format!("random problem {seed}"), &pb, &starts);
    }
}

/// The bound is no iteration: a solve capped at exactly the iterations it needs (by
/// `max_iterations` or by a budget) is reported converged when the bound proves it, where the
/// final pass would have needed one iteration more than allowed; the plan is the same.
#[test]
fn a_plan_the_bound_proves_converged_is_reported_so_at_the_iteration_cap() {
    use stance_controller::solver::budget::IterationCap;
    let sc = Scenario::load(format!(
        "{}/../scenarios/ankle-hip-ankle-strategy.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let pb = from_scenario::problem::<4, 2>(&sc, sc.dt_s, 40).unwrap();
    let x0 = SVector::<f64, 4>::new(0.02, 0.01, 0.0, 0.0);
    for ls in [LineSearch::Armijo, LineSearch::Exact] {
        let free = Settings {
            line_search: ls,
            ..Settings::default()
        };
        let k = Solver::new(pb.clone(), free.clone())
            .unwrap()
            .solve(&x0, WarmStart::Cold)
            .iterations;
        let capped = |stop_by_bound, by_budget: bool| {
            let settings = Settings {
                stop_by_bound,
                max_iterations: if by_budget { 50 } else { k },
                ..free.clone()
            };
            let mut s = Solver::new(pb.clone(), settings).unwrap();
            let info = if by_budget {
                s.solve_with_budget(&x0, WarmStart::Cold, &mut IterationCap(k))
            } else {
                s.solve(&x0, WarmStart::Cold)
            };
            (info.status, info.iterations, s.inputs().to_vec())
        };
        for by_budget in [false, true] {
            let (with, without) = (capped(true, by_budget), capped(false, by_budget));
            assert_eq!(
                (with.0, with.1),
                (Status::Converged, k),
                "{ls:?} {by_budget}"
            );
            let cut = if by_budget {
                Status::BudgetExhausted
            } else {
                Status::IterationLimit
            };
            assert_eq!((without.0, without.1), (cut, k), "{ls:?} {by_budget}");
            assert_eq!(with.2, without.2, "{ls:?} {by_budget}: plans");
        }
    }
}
