//! Cost terms of the finite-horizon problem, with every reference scale already folded in.
//!
//! A stage cost is a sum of terms `w · v^p` (even `p ≥ 2`), where `v` is one state, one input,
//! or a linear form `c·x + e·u` (the linearised COP is one). A scenario writes each term as
//! `weight × (v / scale)^p`; the resolved weight is `weight / scale^p`, so the numbers here
//! are in SI units of `v` (erratum 3: quartic terms are not scale-free, the scale is stated).
//!
//! Objective (the convention `stance solve` prints and tests check):
//! `J = Σ_{k<N} [Σ state terms(x_k) + Σ input terms(u_k) + Σ linear terms(x_k, u_k)]
//!    + Σ state terms(x_N) + Σ linear terms with e = 0 (x_N) + x_N' P x_N`.
//!
//! A linear form that involves an input is not defined at the terminal state and is left out
//! there. A cost may add terms of the terminal state alone (`terminal_terms`, states and linear
//! forms with `e = 0`), each `w v^p` as the stage terms are: `J` then adds `Σ terminal
//! terms(x_N)`.

/// Highest power a cost term may have (even powers from 2 to this): the scenario validates it
/// and the solver's problem refuses any above it.
pub const MAX_POWER: u32 = 16;

use nalgebra::DMatrix;
use serde::Serialize;

/// What a term penalises.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum TermKind {
    /// State `x[index]`.
    State {
        /// State index.
        index: usize,
    },
    /// Input `u[index]`.
    Input {
        /// Input index.
        index: usize,
    },
    /// The linear form `c·x + e·u`.
    Linear {
        /// Coefficients on the state (length nx).
        c: Vec<f64>,
        /// Coefficients on the input (length nu).
        e: Vec<f64>,
    },
}

/// One term `weight · v^power`, SI units, scale folded in.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Term {
    /// What is penalised.
    #[serde(flatten)]
    pub kind: TermKind,
    /// Weight per SI unit of `v` to the power.
    pub weight: f64,
    /// Even power ≥ 2.
    pub power: u32,
}

/// A resolved cost: stage terms, an optional terminal quadratic `x_N' P x_N` and terms of the
/// terminal state alone.
#[derive(Clone, Debug, PartialEq)]
pub struct CostSpec {
    /// Stage terms (also applied at `x_N` unless they involve an input; see the module docs).
    pub terms: Vec<Term>,
    /// Terminal weight `P` (symmetric, nx × nx), if any.
    pub terminal: Option<DMatrix<f64>>,
    /// Terms applied at `x_N` only, each a state or a linear form of the state alone (`e = 0`):
    /// the higher-order part of a `[terminal] kind = "tail"` cost. Empty otherwise.
    pub terminal_terms: Vec<Term>,
}
