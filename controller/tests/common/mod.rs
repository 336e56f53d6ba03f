//! Seeded random problems shared by the solver tests.
#![allow(dead_code, missing_docs)]

use nalgebra::{SMatrix, SVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use stance_controller::{Problem, StageTerm, StageTermKind};

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

pub fn normal(r: &mut ChaCha8Rng) -> f64 {
    // Box-Muller; enough for test data.
    let u1: f64 = r.random_range(1e-12..1.0);
    let u2: f64 = r.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// A random problem: A near the identity (spectral radius about 1, like a sampled body),
/// random B, quartic and quadratic state terms, a quadratic input term on every input, a
/// linear form with cross terms, and (sometimes) a terminal P.
pub fn random_problem<const NX: usize, const NU: usize>(
    r: &mut ChaCha8Rng,
    horizon: usize,
    powers: &[u32],
) -> Problem<NX, NU> {
    let a = SMatrix::<f64, NX, NX>::identity()
        + SMatrix::<f64, NX, NX>::from_fn(|_, _| 0.15 * normal(r));
    let b = SMatrix::<f64, NX, NU>::from_fn(|_, _| 0.3 * normal(r));
    let mut terms = Vec::new();
    for i in 0..NX {
        let p = powers[r.random_range(0..powers.len())];
        terms.push(StageTerm {
            kind: StageTermKind::State(i),
            weight: r.random_range(0.1..2.0),
            power: p,
        });
    }
    for i in 0..NU {
        terms.push(StageTerm {
            kind: StageTermKind::Input(i),
            weight: r.random_range(0.1..2.0),
            power: 2,
        });
        if r.random_bool(0.5) {
            terms.push(StageTerm {
                kind: StageTermKind::Input(i),
                weight: r.random_range(0.01..0.5),
                power: 4,
            });
        }
    }
    let c = SVector::<f64, NX>::from_fn(|_, _| normal(r));
    let e = SVector::<f64, NU>::from_fn(|_, _| normal(r));
    terms.push(StageTerm {
        kind: StageTermKind::Linear(c, e),
        weight: r.random_range(0.1..1.0),
        power: powers[r.random_range(0..powers.len())],
    });
    let c2 = SVector::<f64, NX>::from_fn(|_, _| normal(r));
    terms.push(StageTerm {
        kind: StageTermKind::Linear(c2, SVector::zeros()),
        weight: r.random_range(0.1..1.0),
        power: 4,
    });
    let terminal = if r.random_bool(0.5) {
        let m = SMatrix::<f64, NX, NX>::from_fn(|_, _| normal(r));
        Some(m * m.transpose())
    } else {
        None
    };
    Problem {
        a,
        b,
        terms,
        terminal,
        terminal_terms: Vec::new(),
        horizon,
    }
}

pub fn random_plan<const NX: usize, const NU: usize>(
    r: &mut ChaCha8Rng,
    horizon: usize,
    zero_states: bool,
) -> (Vec<SVector<f64, NX>>, Vec<SVector<f64, NU>>) {
    let x = (0..=horizon)
        .map(|k| {
            SVector::<f64, NX>::from_fn(|i, _| {
                // Exactly zero entries make quartic Hessian blocks exactly singular.
                if zero_states && (k + i) % 2 == 0 {
                    0.0
                } else {
                    0.5 * normal(r)
                }
            })
        })
        .collect();
    let u = (0..horizon)
        .map(|_| SVector::<f64, NU>::from_fn(|_, _| 0.5 * normal(r)))
        .collect();
    (x, u)
}
