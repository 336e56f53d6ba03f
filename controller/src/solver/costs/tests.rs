//! [`Costs`] against [`Problem`]'s term-by-term cost, derivatives and polynomial.

use super::*;
use nalgebra::DMatrix;
use stance_common::lq::cost::{CostSpec, Term, TermKind};

/// A cost with every kind of term: diagonal squares and fourth powers (two on one state),
/// a sixth power, a COP-like linear form with inputs, an input-free linear form, and a
/// terminal `P`.
fn problem() -> Problem<4, 2> {
    let t = |kind, weight, power| Term {
        kind,
        weight,
        power,
    };
    let cost = CostSpec {
        terms: vec![
            t(TermKind::State { index: 0 }, 80.0, 4),
            t(TermKind::State { index: 0 }, 3.0, 2),
            t(TermKind::State { index: 1 }, 350.0, 4),
            t(TermKind::State { index: 2 }, 2.5, 2),
            t(TermKind::State { index: 3 }, 0.7, 6),
            t(TermKind::Input { index: 0 }, 1e-3, 2),
            t(TermKind::Input { index: 1 }, 2e-3, 4),
            t(
                TermKind::Linear {
                    c: vec![0.3, -0.2, 0.1, 0.05],
                    e: vec![1e-3, -2e-3],
                },
                100.0,
                4,
            ),
            t(
                TermKind::Linear {
                    c: vec![1.0, 1.0, 0.0, 0.0],
                    e: vec![0.0, 0.0],
                },
                5.0,
                2,
            ),
        ],
        terminal: Some(DMatrix::from_fn(4, 4, |i, j| {
            if i == j { 2.0 + i as f64 } else { 0.1 }
        })),
        // Terms of x_N alone (a `[terminal] kind = "tail"` cost's higher-order part).
        terminal_terms: vec![
            t(
                TermKind::Linear {
                    c: vec![0.4, -0.1, 0.2, 0.0],
                    e: vec![0.0, 0.0],
                },
                30.0,
                4,
            ),
            t(TermKind::State { index: 2 }, 4.0, 6),
        ],
    };
    let a = DMatrix::<f64>::identity(4, 4);
    let b = DMatrix::<f64>::from_element(4, 2, 0.1);
    Problem::from_spec(&a, &b, &cost, 3).unwrap()
}

#[test]
fn the_problem_refuses_the_powers_the_polynomial_cannot_hold() {
    let a = DMatrix::<f64>::identity(4, 4);
    let b = DMatrix::<f64>::from_element(4, 2, 0.1);
    let with = |power| CostSpec {
        terms: vec![Term {
            kind: TermKind::State { index: 0 },
            weight: 1.0,
            power,
        }],
        terminal: None,
        terminal_terms: Vec::new(),
    };
    for bad in [0, 1, 3, MAX_POWER as u32 + 2] {
        let e = Problem::<4, 2>::from_spec(&a, &b, &with(bad), 3).unwrap_err();
        assert!(
            matches!(e, crate::problem::ProblemError::Term { index: 0, .. }),
            "power {bad}: {e}"
        );
    }
    assert!(Problem::<4, 2>::from_spec(&a, &b, &with(MAX_POWER as u32), 3).is_ok());
}

fn close(a: f64, b: f64, scale: f64) -> bool {
    (a - b).abs() <= 1e-14 * scale.max(1.0)
}

#[test]
fn the_gathered_cost_equals_the_term_by_term_cost() {
    let pb = problem();
    let costs = Costs::new(&pb);
    assert_eq!(
        costs.other.len(),
        3,
        "x⁶ and the two linear forms stay terms"
    );
    for s in 0..20 {
        let f = |i: usize| ((s * 7 + i * 13) % 17) as f64 / 17.0 - 0.45;
        let x = SVector::<f64, 4>::from_fn(|i, _| f(i));
        let u = SVector::<f64, 2>::from_fn(|i, _| 30.0 * f(i + 4));
        let dx = SVector::<f64, 4>::from_fn(|i, _| f(i + 6));
        let du = SVector::<f64, 2>::from_fn(|i, _| 10.0 * f(i + 10));
        let j = pb.stage_cost(&x, &u);
        assert!(close(costs.stage_cost(&x, &u), j, j));
        let jn = pb.terminal_cost(&x);
        assert!(close(costs.terminal_cost(&x), jn, jn));

        let (mut want, mut got) = (StageDerivatives::default(), StageDerivatives::default());
        pb.stage_derivatives(&x, &u, &mut want);
        costs.stage_derivatives(&x, &u, &mut got);
        let sc = want.Q.amax() + want.R.amax() + want.q.amax();
        assert!((got.q - want.q).amax() <= 1e-14 * sc);
        assert!((got.r - want.r).amax() <= 1e-14 * sc);
        assert!((got.Q - want.Q).amax() <= 1e-14 * sc);
        assert!((got.S - want.S).amax() <= 1e-14 * sc);
        assert!((got.R - want.R).amax() <= 1e-14 * sc);
        let (mut qn, mut Qn) = (SVector::zeros(), SMatrix::zeros());
        let (mut gq, mut gQ) = (SVector::zeros(), SMatrix::zeros());
        pb.terminal_derivatives(&x, &mut qn, &mut Qn);
        costs.terminal_derivatives(&x, &mut gq, &mut gQ);
        assert!((gq - qn).amax() <= 1e-14 * qn.amax().max(1.0));
        assert!((gQ - Qn).amax() <= 1e-14 * Qn.amax().max(1.0));

        // The polynomial along (dx, du) against the cost at five steps.
        let mut c = Polynomial::new();
        costs.add_stage_polynomial(&x, &u, &dx, &du, &mut c);
        let c = c.finish();
        let mut cn = Polynomial::new();
        costs.add_terminal_polynomial(&x, &dx, &mut cn);
        let cn = cn.finish();
        for alpha in [-1.0, 0.0, 0.5, 1.0, 3.0] {
            let (p, _) = crate::solver::line_search::eval(&c, alpha);
            let want = pb.stage_cost(&(x + dx * alpha), &(u + du * alpha));
            assert!((p - want).abs() <= 1e-12 * want.max(1.0), "{p} vs {want}");
            let (p, _) = crate::solver::line_search::eval(&cn, alpha);
            let want = pb.terminal_cost(&(x + dx * alpha));
            assert!((p - want).abs() <= 1e-12 * want.max(1.0), "{p} vs {want}");
        }
    }
}

/// The seed's weights are the Hessian of the quadratic matching each term at `(x0, 0)`: its
/// value along any direction `z = (dx, du)` is `Σ_t w |v_t(x0, 0)|^{p−2} v_t(z)²`, formed
/// here term by term from the problem's list (the terminal block the same, with `x' P x`
/// its own match), and at `z = (x0, 0)` it is the cost itself.
#[test]
fn the_matched_quadratic_is_each_terms_quadratic_through_its_value() {
    let pb = problem();
    let costs = Costs::new(&pb);
    let x0 = SVector::<f64, 4>::new(0.3, -0.2, 0.5, 0.1);
    let u0 = SVector::<f64, 2>::zeros();
    let mut d = StageDerivatives::<4, 2>::default();
    let mut qn = SMatrix::<f64, 4, 4>::zeros();
    costs.matched_quadratic(&x0, &mut d, &mut qn);
    assert_eq!(d.q, SVector::<f64, 4>::zeros());
    assert_eq!(d.r, SVector::<f64, 2>::zeros());
    let dirs = [
        (x0, u0),
        (
            SVector::<f64, 4>::new(1.0, 0.0, 0.0, 0.0),
            SVector::<f64, 2>::new(0.0, 0.0),
        ),
        (
            SVector::<f64, 4>::new(0.2, -0.7, 0.4, 1.1),
            SVector::<f64, 2>::new(3.0, -5.0),
        ),
        (
            SVector::<f64, 4>::new(0.0, 0.0, 0.0, 0.0),
            SVector::<f64, 2>::new(1.0, 2.0),
        ),
    ];
    for (dx, du) in dirs {
        let model = 0.5
            * ((dx.transpose() * d.Q * dx)[0]
                + 2.0 * (du.transpose() * d.S * dx)[0]
                + (du.transpose() * d.R * du)[0]);
        let mut want = 0.0;
        let mut want_n = 0.0;
        for t in &pb.terms {
            let (v0, v) = (
                t.value_of(&x0, Some(&u0)).unwrap(),
                t.value_of(&dx, Some(&du)).unwrap(),
            );
            want += t.weight * v0.abs().powi(t.power as i32 - 2) * v * v;
            if let (Some(v0), Some(v)) = (t.value_of(&x0, None), t.value_of(&dx, None)) {
                want_n += t.weight * v0.abs().powi(t.power as i32 - 2) * v * v;
            }
        }
        for t in &pb.terminal_terms {
            let (v0, v) = (
                t.value_of(&x0, None).unwrap(),
                t.value_of(&dx, None).unwrap(),
            );
            want_n += t.weight * v0.abs().powi(t.power as i32 - 2) * v * v;
        }
        want_n += (dx.transpose() * pb.terminal.unwrap() * dx)[0];
        let model_n = 0.5 * (dx.transpose() * qn * dx)[0];
        assert!(
            (model - want).abs() <= 1e-12 * want.abs().max(1.0),
            "{model} vs {want}"
        );
        assert!(
            (model_n - want_n).abs() <= 1e-12 * want_n.abs().max(1.0),
            "terminal {model_n} vs {want_n}"
        );
    }
    // Through the cost's value at x0.
    let at = 0.5 * (x0.transpose() * d.Q * x0)[0];
    let cost = costs.stage_cost(&x0, &u0);
    assert!((at - cost).abs() <= 1e-12 * cost, "{at} vs the cost {cost}");
}
