//! The finite-horizon problem in fixed-size form, and its cost derivatives.
//!
//! `min Σ_{k<N} ℓ(x_k, u_k) + ℓ_N(x_N)  s.t.  x_{k+1} = A x_k + B u_k,  x_0 = x̂`,
//! `ℓ` a sum of terms `w · v^p` (even `p`) over a state, an input or a linear form
//! `v = c·x + e·u`; `ℓ_N` the state terms, the input-free linear forms and `x_N' P x_N`
//! (see `stance_common::cost`). Each term is convex with PSD Hessian
//! `w p (p-1) v^{p-2} a a'`, `a = ∂v/∂(x, u)`.

use nalgebra::{DMatrix, SMatrix, SVector};
use stance_common::cost::{CostSpec, Term, TermKind};

/// `(v^p, p v^{p-1}, p (p-1) v^{p-2})` for even `p ≥ 2`, by multiplication (no `powi` loop
/// for the common powers; this is the solver's innermost kernel).
#[inline(always)]
pub fn power_parts(v: f64, p: u32) -> (f64, f64, f64) {
    let v2 = v * v;
    let pm2 = match p {
        2 => 1.0,
        4 => v2,
        6 => v2 * v2,
        8 => {
            let v4 = v2 * v2;
            v4 * v2
        }
        _ => v.powi(p as i32 - 2),
    };
    let pf = p as f64;
    (pm2 * v2, pf * pm2 * v, pf * (pf - 1.0) * pm2)
}

/// What a stage term penalises, fixed-size.
#[derive(Clone, Debug, PartialEq)]
pub enum StageTermKind<const NX: usize, const NU: usize> {
    /// `x[i]`.
    State(usize),
    /// `u[i]`.
    Input(usize),
    /// `c·x + e·u`.
    Linear(SVector<f64, NX>, SVector<f64, NU>),
}

/// One term `weight · v^power`.
#[derive(Clone, Debug, PartialEq)]
pub struct StageTerm<const NX: usize, const NU: usize> {
    /// What is penalised.
    pub kind: StageTermKind<NX, NU>,
    /// Weight (SI, scale folded in), ≥ 0.
    pub weight: f64,
    /// Even power ≥ 2.
    pub power: u32,
}

impl<const NX: usize, const NU: usize> StageTerm<NX, NU> {
    #[inline]
    pub(crate) fn value_of(
        &self,
        x: &SVector<f64, NX>,
        u: Option<&SVector<f64, NU>>,
    ) -> Option<f64> {
        match &self.kind {
            StageTermKind::State(i) => Some(x[*i]),
            StageTermKind::Input(i) => u.map(|u| u[*i]),
            StageTermKind::Linear(c, e) => match u {
                Some(u) => Some(c.dot(x) + e.dot(u)),
                None if e.iter().all(|&v| v == 0.0) => Some(c.dot(x)),
                None => None,
            },
        }
    }
}

/// Why a problem could not be built.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ProblemError {
    /// Sizes do not match the solver's `NX`, `NU`.
    #[error("{what} has size {got}, expected {expected}")]
    Size {
        /// Which part.
        what: &'static str,
        /// Size found.
        got: String,
        /// Size expected.
        expected: String,
    },
    /// A term's power is odd or below 2, or its weight negative or not finite.
    #[error("cost term {index}: {why}")]
    Term {
        /// Index of the term.
        index: usize,
        /// What is wrong.
        why: String,
    },
    /// Horizon of zero stages.
    #[error("horizon must be at least 1")]
    Horizon,
}

/// A finite-horizon problem with `NX` states and `NU` inputs.
#[derive(Clone, Debug, PartialEq)]
pub struct Problem<const NX: usize, const NU: usize> {
    /// Discrete dynamics `A`.
    pub a: SMatrix<f64, NX, NX>,
    /// Discrete input matrix `B`.
    pub b: SMatrix<f64, NX, NU>,
    /// Stage terms.
    pub terms: Vec<StageTerm<NX, NU>>,
    /// Terminal `P` (symmetric), if any.
    pub terminal: Option<SMatrix<f64, NX, NX>>,
    /// Horizon N.
    pub horizon: usize,
}

impl<const NX: usize, const NU: usize> Problem<NX, NU> {
    /// Builds the fixed-size problem from dynamic matrices and a resolved cost.
    pub fn from_spec(
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
        cost: &CostSpec,
        horizon: usize,
    ) -> Result<Self, ProblemError> {
        let size = |what, m: &DMatrix<f64>, r: usize, c: usize| {
            if m.shape() != (r, c) {
                Err(ProblemError::Size {
                    what,
                    got: format!("{}x{}", m.nrows(), m.ncols()),
                    expected: format!("{r}x{c}"),
                })
            } else {
                Ok(())
            }
        };
        size("A", a, NX, NX)?;
        size("B", b, NX, NU)?;
        if horizon == 0 {
            return Err(ProblemError::Horizon);
        }
        let mut terms = Vec::with_capacity(cost.terms.len());
        for (index, t) in cost.terms.iter().enumerate() {
            terms.push(Self::term_of(index, t)?);
        }
        let terminal = match &cost.terminal {
            None => None,
            Some(p) => {
                size("terminal P", p, NX, NX)?;
                Some(SMatrix::<f64, NX, NX>::from_iterator(p.iter().copied()))
            }
        };
        Ok(Problem {
            a: SMatrix::from_iterator(a.iter().copied()),
            b: SMatrix::from_iterator(b.iter().copied()),
            terms,
            terminal,
            horizon,
        })
    }

    fn term_of(index: usize, t: &Term) -> Result<StageTerm<NX, NU>, ProblemError> {
        if t.power < 2 || !t.power.is_multiple_of(2) {
            return Err(ProblemError::Term {
                index,
                why: format!("power {} is not even and ≥ 2", t.power),
            });
        }
        if !(t.weight.is_finite() && t.weight >= 0.0) {
            return Err(ProblemError::Term {
                index,
                why: format!("weight {} is not finite and ≥ 0", t.weight),
            });
        }
        let kind = match &t.kind {
            TermKind::State { index: i } if *i < NX => StageTermKind::State(*i),
            TermKind::Input { index: i } if *i < NU => StageTermKind::Input(*i),
            TermKind::Linear { c, e } if c.len() == NX && e.len() == NU => {
                StageTermKind::Linear(SVector::from_column_slice(c), SVector::from_column_slice(e))
            }
            other => {
                return Err(ProblemError::Term {
                    index,
                    why: format!("{other:?} does not fit {NX} states and {NU} inputs"),
                });
            }
        };
        Ok(StageTerm {
            kind,
            weight: t.weight,
            power: t.power,
        })
    }

    /// Back to the dynamic, serialisable form (for `stance solve --json`).
    pub fn to_spec(&self) -> CostSpec {
        CostSpec {
            terms: self
                .terms
                .iter()
                .map(|t| Term {
                    kind: match &t.kind {
                        StageTermKind::State(i) => TermKind::State { index: *i },
                        StageTermKind::Input(i) => TermKind::Input { index: *i },
                        StageTermKind::Linear(c, e) => TermKind::Linear {
                            c: c.as_slice().to_vec(),
                            e: e.as_slice().to_vec(),
                        },
                    },
                    weight: t.weight,
                    power: t.power,
                })
                .collect(),
            terminal: self
                .terminal
                .map(|p| DMatrix::from_iterator(NX, NX, p.iter().copied())),
        }
    }

    /// Stage cost `ℓ(x, u)`.
    pub fn stage_cost(&self, x: &SVector<f64, NX>, u: &SVector<f64, NU>) -> f64 {
        self.terms
            .iter()
            .map(|t| {
                t.weight
                    * t.value_of(x, Some(u))
                        .map_or(0.0, |v| power_parts(v, t.power).0)
            })
            .sum()
    }

    /// Terminal cost `ℓ_N(x)`.
    pub fn terminal_cost(&self, x: &SVector<f64, NX>) -> f64 {
        let stage: f64 = self
            .terms
            .iter()
            .map(|t| {
                t.weight
                    * t.value_of(x, None)
                        .map_or(0.0, |v| power_parts(v, t.power).0)
            })
            .sum();
        stage + self.terminal.map_or(0.0, |p| (x.transpose() * p * x)[0])
    }

    /// Total cost of a trajectory (`x` has N+1 entries, `u` N).
    pub fn objective(&self, x: &[SVector<f64, NX>], u: &[SVector<f64, NU>]) -> f64 {
        let n = self.horizon;
        let mut j = 0.0;
        for k in 0..n {
            j += self.stage_cost(&x[k], &u[k]);
        }
        j + self.terminal_cost(&x[n])
    }

    /// Gradient and Hessian of the stage cost at `(x, u)`: `(q, r, Q, S, R)` with
    /// `ℓ ≈ ℓ0 + q'dx + r'du + ½ [dx; du]' [[Q, S'], [S, R]] [dx; du]`.
    #[allow(clippy::type_complexity)]
    pub fn stage_derivatives(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        q: &mut SVector<f64, NX>,
        r: &mut SVector<f64, NU>,
        Q: &mut SMatrix<f64, NX, NX>,
        S: &mut SMatrix<f64, NU, NX>,
        R: &mut SMatrix<f64, NU, NU>,
    ) {
        q.fill(0.0);
        r.fill(0.0);
        Q.fill(0.0);
        S.fill(0.0);
        R.fill(0.0);
        for t in &self.terms {
            let w = t.weight;
            match &t.kind {
                StageTermKind::State(i) => {
                    let (_, d1, d2) = power_parts(x[*i], t.power);
                    q[*i] += w * d1;
                    Q[(*i, *i)] += w * d2;
                }
                StageTermKind::Input(i) => {
                    let (_, d1, d2) = power_parts(u[*i], t.power);
                    r[*i] += w * d1;
                    R[(*i, *i)] += w * d2;
                }
                StageTermKind::Linear(c, e) => {
                    let (_, d1, d2) = power_parts(c.dot(x) + e.dot(u), t.power);
                    let (g, h) = (w * d1, w * d2);
                    q.axpy(g, c, 1.0);
                    r.axpy(g, e, 1.0);
                    Q.ger(h, c, c, 1.0);
                    S.ger(h, e, c, 1.0);
                    R.ger(h, e, e, 1.0);
                }
            }
        }
    }

    /// Gradient and Hessian of the terminal cost at `x`: the terms [`StageTerm::value_of`]
    /// defines at `x_N` (states, input-free linear forms) plus `x_N' P x_N`.
    pub fn terminal_derivatives(
        &self,
        x: &SVector<f64, NX>,
        q: &mut SVector<f64, NX>,
        Q: &mut SMatrix<f64, NX, NX>,
    ) {
        q.fill(0.0);
        Q.fill(0.0);
        for t in &self.terms {
            let Some(v) = t.value_of(x, None) else {
                continue;
            };
            let (_, d1, d2) = power_parts(v, t.power);
            let (g, h) = (t.weight * d1, t.weight * d2);
            match &t.kind {
                StageTermKind::State(i) => {
                    q[*i] += g;
                    Q[(*i, *i)] += h;
                }
                StageTermKind::Linear(c, _) => {
                    q.axpy(g, c, 1.0);
                    Q.ger(h, c, c, 1.0);
                }
                StageTermKind::Input(_) => unreachable!("value_of gives no input term at x_N"),
            }
        }
        if let Some(P) = &self.terminal {
            q.gemv(2.0, P, x, 1.0);
            *Q += P * 2.0;
        }
    }

    /// Rolls the dynamics out from `x0` under `u` into `x` (N+1 entries).
    #[track_caller]
    pub fn rollout(
        &self,
        x0: &SVector<f64, NX>,
        u: &[SVector<f64, NU>],
        x: &mut [SVector<f64, NX>],
    ) {
        assert_eq!(
            u.len(),
            self.horizon,
            "u has {} stages, horizon is {}",
            u.len(),
            self.horizon
        );
        assert_eq!(
            x.len(),
            self.horizon + 1,
            "x has {} entries, expected {}",
            x.len(),
            self.horizon + 1
        );
        x[0] = *x0;
        for k in 0..self.horizon {
            x[k + 1] = self.a * x[k] + self.b * u[k];
        }
    }
}
