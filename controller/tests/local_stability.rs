//! The MPC's closed loop linearised about leans near upright (`stance_controller::local`) on
//! the shipped scenarios, and the `[terminal] kind = "tail"` cost: issue 48's fall of chapter
//! 7's COP⁴ cost at a 0.2-s horizon, told before any run, its cause, and the terminal cost
//! that holds it.

use nalgebra::SVector;
use stance_common::Scenario;
use stance_common::lq::lqr;
use stance_controller::from_scenario;
use stance_controller::local::{FALL_LEAN_RAD, LEANS_RAD, Sweep, scenario_sweep};

fn text(name: &str) -> String {
    let path = format!("{}/../scenarios/{name}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn parse(text: &str) -> Scenario {
    let s = Scenario::from_toml_str(text, "variant.toml").unwrap();
    s.validate("variant.toml").unwrap();
    s
}

/// Issue 48's variant: `quiet-standing-mpc.toml` with a stage term `1 (COP / 1 cm)^4` added
/// (its `dare` terminal of the quadratic LQ weights kept), at `horizon` stages.
fn issue_variant(horizon: usize) -> Scenario {
    let t = text("quiet-standing-mpc.toml").replace(
        "\n[terminal]\n",
        "\n[[cost]]\nkind = \"cop\"\nweight = 1.0\npower = 4\nscale = 0.01\n\n[terminal]\n",
    );
    let mut s = parse(&t);
    s.controller.horizon = horizon;
    s
}

/// The same with the stage cost's own tail as its terminal cost.
fn with_tail(mut s: Scenario) -> Scenario {
    s.terminal = Some(stance_common::scenario::TerminalConfig::Tail);
    s
}

fn sweep_of(s: &Scenario) -> Sweep {
    match s.model().nx() {
        4 => scenario_sweep::<4, 2>(s).unwrap().unwrap(),
        2 => scenario_sweep::<2, 1>(s).unwrap().unwrap(),
        n => panic!("{n} states"),
    }
}

fn radii(sw: &Sweep) -> Vec<f64> {
    sw.points.iter().map(|p| p.spectral_radius).collect()
}

/// The cause, shown on the local gain: with a COP⁴ term and a 0.2-s horizon ending in the
/// quadratic `dare` terminal, the MPC's closed loop `A + B K_0` is stable at upright (where the
/// quartic term is flat) and unstable at every lean from 1/16° to 4°, its spectral radius
/// 1.012-1.016 per 10-ms sample from 1/4° on: a deviation doubles every 0.43-0.58 s, which is
/// what the simulated fall shows (the lean doubling about every 0.5 s from 3 s on). The term to
/// blame is the COP's fourth power (squared in its place, the loop is stable there). With the
/// stage cost's tail as terminal cost, the same stage cost and horizon is stable at every lean.
/// Before the `tail` terminal existed this test could not pass.
#[test]
fn a_cop4_cost_at_a_short_horizon_is_unstable_with_the_dare_terminal_and_stable_with_its_tail() {
    let dare = sweep_of(&issue_variant(20));
    let r = radii(&dare);
    assert!(r[0] < 1.0, "at upright {r:?}");
    assert_eq!(dare.first_unstable, Some(1), "{r:?}");
    for (p, lean) in r.iter().zip(LEANS_RAD).skip(3) {
        assert!((1.012..1.016).contains(p), "lean {lean}: {p} ({r:?})");
    }
    let falls = dare.falls().expect("falls");
    assert!((falls.lean_rad - FALL_LEAN_RAD).abs() < 1e-15);
    // Term 7 of the scenario (index 6) is the COP term.
    assert_eq!(dare.culprits, vec![6], "{dare:?}");

    let tail = sweep_of(&with_tail(issue_variant(20)));
    let worst = radii(&tail).into_iter().fold(0.0, f64::max);
    assert!(worst < 0.99, "{:?}", radii(&tail));
    assert_eq!(tail.first_unstable, None);
}

/// The issue's other rows, judged by the same check: a 1-s horizon stands with the `dare`
/// terminal (its spectral radius below 1 at every lean), and so does the COP term at weight
/// 1e-4; a 0.5-s horizon does not (unstable from 1/4°). The tail holds every horizon.
#[test]
fn the_check_agrees_with_the_issues_simulations_over_horizon_and_weight() {
    assert_eq!(sweep_of(&issue_variant(100)).first_unstable, None);
    let light = {
        let mut s = issue_variant(20);
        if let Some(stance_common::scenario::CostTermConfig::Cop { weight, .. }) = s.cost.last_mut()
        {
            *weight = 1e-4;
        } else {
            panic!("the COP term is last");
        }
        s
    };
    assert_eq!(sweep_of(&light).first_unstable, None);
    assert_eq!(sweep_of(&issue_variant(50)).first_unstable, Some(3));
    for h in [5, 10, 20, 30, 50, 100] {
        let sw = sweep_of(&with_tail(issue_variant(h)));
        assert_eq!(sw.first_unstable, None, "horizon {h}: {:?}", radii(&sw));
    }
}

/// The shipped COP scenario is stable at every lean; every other shipped and thesis scenario
/// is stable from 1° on (no fall warning). The thesis's quartic angle costs without terminal
/// cost are unstable at upright itself (the quartic is flat there) and stable beyond: they
/// drift about upright, as chapter 4 describes, and are not warned about.
#[test]
fn no_shipped_scenario_is_warned_about_and_the_thesis_dead_zones_are_told_apart() {
    let cop = sweep_of(&parse(&text("quiet-standing-cop.toml")));
    assert_eq!(cop.first_unstable, None, "{:?}", radii(&cop));
    let dir = format!("{}/../scenarios", env!("CARGO_MANIFEST_DIR"));
    let mut dead_zones = 0;
    let mut checked = 0;
    for sub in ["", "/thesis"] {
        for e in std::fs::read_dir(format!("{dir}{sub}")).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_none_or(|x| x != "toml") {
                continue;
            }
            let s = Scenario::load(&p).unwrap();
            if s.controller.kind != stance_common::scenario::ControllerKind::Mpc {
                continue;
            }
            let sw = sweep_of(&s);
            checked += 1;
            assert_eq!(sw.falls_from, None, "{}: {:?}", p.display(), radii(&sw));
            if sw.first_unstable == Some(0) {
                dead_zones += 1;
            }
        }
    }
    assert!(checked >= 35, "{checked} MPC scenarios");
    // ch4-sip-12/22 (x1^4), ch5-sdhoc/sehoc, ch6 and their shipped copies.
    assert!(dead_zones >= 20, "{dead_zones} unstable at upright");
}

/// The tail terminal is what it says: `V_f(x) = Σ_{k≥0} ℓ(x_k, −K x_k)` along the LQ law of the
/// quadratic counterpart, so `V_f(x) − V_f((A − BK) x) = ℓ(x, −K x)` at every state, checked at
/// leans from 0.01° to 10° (where the quartic terms dominate) to 1e-10 of `V_f(x)`. `V_f` is
/// the problem's own terminal cost (the stage's state terms at `x_N`, the terminal terms and
/// `x' P x`), `ℓ` its stage cost; `K` the law's (`lqr::lqr_cross`).
#[test]
fn the_tail_terminal_falls_by_the_stage_cost_along_its_law() {
    let s = parse(&text("quiet-standing-cop.toml"));
    let d = s.discrete_model(s.dt_s);
    let pb = from_scenario::problem::<4, 2>(&s, s.dt_s, 20).unwrap();
    assert!(
        (200..2000).contains(&pb.terminal_terms.len()),
        "{} terminal terms",
        pb.terminal_terms.len()
    );
    let (q, r, n) = s.quadratic_counterpart();
    let (k, p) = lqr::lqr_cross(&d.a, &d.b, &q, &r, &n).unwrap();
    let k = nalgebra::SMatrix::<f64, 2, 4>::from_iterator(k.iter().copied());
    for lean_deg in [0.01f64, 0.1, 1.0, 3.0, 10.0] {
        for dir in [[1.0, 0.0], [0.0, 1.0], [0.7, 0.7], [0.7, -0.7]] {
            let x = SVector::<f64, 4>::new(dir[0], dir[1], 0.3 * dir[1], -0.2 * dir[0])
                * lean_deg.to_radians();
            let u = -(k * x);
            let next = pb.a * x + pb.b * u;
            let fall = pb.terminal_cost(&x) - pb.terminal_cost(&next);
            let stage = pb.stage_cost(&x, &u);
            let vf = pb.terminal_cost(&x);
            assert!(
                (fall - stage).abs() <= 1e-10 * vf,
                "lean {lean_deg}°: V_f falls by {fall}, the stage costs {stage} (V_f {vf})"
            );
        }
    }
    // Without the cross term the law would be another: the check can tell.
    let p0 = lqr::dare(&d.a, &d.b, &q, &r).unwrap();
    assert!((&p0 - &p).amax() > 1e-6 * p.amax());
}

/// With quadratic terms only, the tail is the DARE's cost-to-go: the terminal cost the
/// objective applies (the stage's state terms at `x_N` plus the tail's `P`) equals `x' P x`
/// for `P` the DARE of the same weights, to 1e-9 of it (the Lyapunov sum along the LQR law is
/// the DARE's solution).
#[test]
fn with_quadratic_terms_alone_the_tail_is_the_dares_cost_to_go() {
    let mut s = parse(&text("quiet-standing-mpc.toml"));
    for t in &mut s.cost {
        if let stance_common::scenario::CostTermConfig::State { power, .. } = t {
            *power = 2;
        }
    }
    let s = with_tail(s);
    let d = s.discrete_model(s.dt_s);
    let pb = from_scenario::problem::<4, 2>(&s, s.dt_s, 20).unwrap();
    assert!(pb.terminal_terms.is_empty());
    let (q, r, n) = s.quadratic_counterpart();
    assert_eq!(n.amax(), 0.0);
    let p = lqr::dare(&d.a, &d.b, &q, &r).unwrap();
    for x in [
        SVector::<f64, 4>::new(0.01, 0.0, 0.0, 0.0),
        SVector::<f64, 4>::new(-0.02, 0.03, 0.1, -0.05),
    ] {
        let xd = nalgebra::DVector::from_column_slice(x.as_slice());
        let want = (xd.transpose() * &p * &xd)[0];
        let got = pb.terminal_cost(&x);
        assert!((got - want).abs() <= 1e-9 * want, "{got} vs {want}");
    }
}
