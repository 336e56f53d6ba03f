//! The finite-horizon problem in fixed-size form, and its cost derivatives.
//!
//! `min Σ_{k<N} ℓ(x_k, u_k) + ℓ_N(x_N)  s.t.  x_{k+1} = A x_k + B u_k,  x_0 = x̂`,
//! `ℓ` a sum of terms `w · v^p` (even `p`) over a state, an input or a linear form
//! `v = c·x + e·u`; `ℓ_N` the state terms, the input-free linear forms and `x_N' P x_N`
//! (see `stance_common::lq::cost`). Each term is convex with PSD Hessian
//! `w p (p-1) v^{p-2} a a'`, `a = ∂v/∂(x, u)`.

use nalgebra::{DMatrix, SMatrix, SVector};
use stance_common::lq::cost::{CostSpec, Term, TermKind};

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

/// Adds the gradient `2 P x` and Hessian `2 P` of the terminal `x' P x` (if any) to `(q, Q)`.
#[allow(non_snake_case)]
pub(crate) fn add_terminal_matrix<const NX: usize>(
    P: Option<&SMatrix<f64, NX, NX>>,
    x: &SVector<f64, NX>,
    q: &mut SVector<f64, NX>,
    Q: &mut SMatrix<f64, NX, NX>,
) {
    if let Some(P) = P {
        q.gemv(2.0, P, x, 1.0);
        *Q += P * 2.0;
    }
}

/// Highest power a cost term may have ([`stance_common::lq::cost::MAX_POWER`]), as an index bound.
pub const MAX_POWER: usize = stance_common::lq::cost::MAX_POWER as usize;

/// Adds `w (v + α d)^p = w Σ_i C(p, i) v^{p-i} d^i α^i` to the polynomial `c` in `α`
/// (coefficients lowest first, at least `p + 1` of them; `p ≤ MAX_POWER`); powers 2 and 4
/// written out.
#[inline]
pub fn add_power_polynomial(c: &mut [f64], w: f64, v: f64, d: f64, p: u32) {
    if p == 2 {
        c[0] += w * v * v;
        c[1] += 2.0 * w * v * d;
        c[2] += w * d * d;
        return;
    }
    if p == 4 {
        let (v2, d2) = (v * v, d * d);
        c[0] += w * v2 * v2;
        c[1] += 4.0 * w * v2 * v * d;
        c[2] += 6.0 * w * v2 * d2;
        c[3] += 4.0 * w * v * d2 * d;
        c[4] += w * d2 * d2;
        return;
    }
    let p = p as usize;
    let (mut vp, mut dp) = ([1.0f64; MAX_POWER + 1], [1.0f64; MAX_POWER + 1]);
    for j in 1..=p {
        vp[j] = vp[j - 1] * v;
        dp[j] = dp[j - 1] * d;
    }
    let mut binom = w;
    for i in 0..=p {
        c[i] += binom * vp[p - i] * dp[i];
        binom = binom * (p - i) as f64 / (i + 1) as f64;
    }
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
    /// Even power from 2 to [`MAX_POWER`] (`Problem::from_spec` refuses others).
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

    /// `w v^p` at `(x, u)`; at `x_N` (`u = None`) zero for a term that needs an input.
    #[inline]
    pub(crate) fn cost_at(&self, x: &SVector<f64, NX>, u: Option<&SVector<f64, NU>>) -> f64 {
        self.value_of(x, u)
            .map_or(0.0, |v| self.weight * power_parts(v, self.power).0)
    }

    /// Adds this term's gradient and Hessian at `(x, u)` to `d`.
    #[inline]
    pub(crate) fn add_derivatives(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        d: &mut StageDerivatives<NX, NU>,
    ) {
        let w = self.weight;
        match &self.kind {
            StageTermKind::State(i) => {
                let (_, d1, d2) = power_parts(x[*i], self.power);
                d.q[*i] += w * d1;
                d.Q[(*i, *i)] += w * d2;
            }
            StageTermKind::Input(i) => {
                let (_, d1, d2) = power_parts(u[*i], self.power);
                d.r[*i] += w * d1;
                d.R[(*i, *i)] += w * d2;
            }
            StageTermKind::Linear(c, e) => {
                let (_, d1, d2) = power_parts(c.dot(x) + e.dot(u), self.power);
                let (g, h) = (w * d1, w * d2);
                d.q.axpy(g, c, 1.0);
                d.r.axpy(g, e, 1.0);
                d.Q.ger(h, c, c, 1.0);
                d.S.ger(h, e, c, 1.0);
                d.R.ger(h, e, e, 1.0);
            }
        }
    }

    /// Adds this term's gradient at `(x, u)` to `(q, r)` ([`Self::add_derivatives`]'s, the
    /// same numbers, without the Hessian).
    #[inline]
    pub(crate) fn add_gradient(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        q: &mut SVector<f64, NX>,
        r: &mut SVector<f64, NU>,
    ) {
        let w = self.weight;
        match &self.kind {
            StageTermKind::State(i) => q[*i] += w * power_parts(x[*i], self.power).1,
            StageTermKind::Input(i) => r[*i] += w * power_parts(u[*i], self.power).1,
            StageTermKind::Linear(c, e) => {
                let g = w * power_parts(c.dot(x) + e.dot(u), self.power).1;
                q.axpy(g, c, 1.0);
                r.axpy(g, e, 1.0);
            }
        }
    }

    /// Adds this term's gradient and Hessian at `x_N` to `(q, Q)` (nothing for a term that
    /// needs an input).
    pub(crate) fn add_terminal_derivatives(
        &self,
        x: &SVector<f64, NX>,
        q: &mut SVector<f64, NX>,
        Q: &mut SMatrix<f64, NX, NX>,
    ) {
        let Some(v) = self.value_of(x, None) else {
            return;
        };
        let (_, d1, d2) = power_parts(v, self.power);
        let (g, h) = (self.weight * d1, self.weight * d2);
        match &self.kind {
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
}

/// The stage cost's derivatives are the kernels' input type (defined with them, so the
/// kernels stand on nothing of the problem's).
pub use crate::solver::kernels::StageDerivatives;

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
    /// Terms of `x_N` alone (states, linear forms with `e = 0`), added to the terminal cost.
    pub terminal_terms: Vec<StageTerm<NX, NU>>,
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
        let mut terminal_terms = Vec::with_capacity(cost.terminal_terms.len());
        for (i, t) in cost.terminal_terms.iter().enumerate() {
            let index = cost.terms.len() + i;
            let term = Self::term_of(index, t)?;
            if term.value_of(&SVector::zeros(), None).is_none() {
                return Err(ProblemError::Term {
                    index,
                    why: "a terminal term must not involve an input".into(),
                });
            }
            terminal_terms.push(term);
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
            terminal_terms,
            horizon,
        })
    }

    fn term_of(index: usize, t: &Term) -> Result<StageTerm<NX, NU>, ProblemError> {
        if t.power < 2 || !t.power.is_multiple_of(2) || t.power as usize > MAX_POWER {
            return Err(ProblemError::Term {
                index,
                why: format!("power {} is not even from 2 to {MAX_POWER}", t.power),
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
        let spec = |t: &StageTerm<NX, NU>| Term {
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
        };
        CostSpec {
            terms: self.terms.iter().map(spec).collect(),
            terminal: self
                .terminal
                .map(|p| DMatrix::from_iterator(NX, NX, p.iter().copied())),
            terminal_terms: self.terminal_terms.iter().map(spec).collect(),
        }
    }

    /// Stage cost `ℓ(x, u)`.
    pub fn stage_cost(&self, x: &SVector<f64, NX>, u: &SVector<f64, NU>) -> f64 {
        self.terms.iter().map(|t| t.cost_at(x, Some(u))).sum()
    }

    /// Terminal cost `ℓ_N(x)`.
    pub fn terminal_cost(&self, x: &SVector<f64, NX>) -> f64 {
        let stage: f64 = self
            .terms
            .iter()
            .chain(&self.terminal_terms)
            .map(|t| t.cost_at(x, None))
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

    /// Gradient and Hessian of the stage cost at `(x, u)`, into `d`.
    pub fn stage_derivatives(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        d: &mut StageDerivatives<NX, NU>,
    ) {
        *d = StageDerivatives::default();
        for t in &self.terms {
            t.add_derivatives(x, u, d);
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
        for t in self.terms.iter().chain(&self.terminal_terms) {
            t.add_terminal_derivatives(x, q, Q);
        }
        add_terminal_matrix(self.terminal.as_ref(), x, q, Q);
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
            x[k + 1] = self.next_state(&x[k], &u[k]);
        }
    }

    /// Rolls the dynamics out from `x0` under the feedback law `u_k = law(k, x_k)`, writing
    /// the inputs into `u` (N entries) and the states into `x` (N+1): the same arithmetic as
    /// [`Problem::rollout`] ([`Problem::next_state`]), so the plan is the rollout of its inputs
    /// bit for bit. The solver's closed-loop plans (line-search trials, warm starts, the LQ
    /// seed) are all made here.
    #[inline(always)]
    pub fn rollout_closed_loop(
        &self,
        x0: &SVector<f64, NX>,
        mut law: impl FnMut(usize, &SVector<f64, NX>) -> SVector<f64, NU>,
        u: &mut [SVector<f64, NU>],
        x: &mut [SVector<f64, NX>],
    ) {
        let n = self.horizon;
        let (u, x) = (&mut u[..n], &mut x[..=n]);
        let mut xk = *x0;
        for k in 0..n {
            let uk = law(k, &xk);
            x[k] = xk;
            u[k] = uk;
            xk = self.next_state(&xk, &uk);
        }
        x[n] = xk;
    }

    /// One step of the dynamics, `A x + B u`: the arithmetic of every rollout (the solver's
    /// closed-loop trials too), so a plan rolled out either way is the same bit for bit. On the
    /// solver's fixed-size kernel (`B u`, then each row of `A x` added in two interleaved
    /// halves: the rollout's dependent chain is `A x`'s).
    #[inline(always)]
    pub fn next_state(&self, x: &SVector<f64, NX>, u: &SVector<f64, NU>) -> SVector<f64, NX> {
        use crate::solver::kernels::affine;
        affine(&self.a, x, &affine(&self.b, u, &SVector::zeros()))
    }
}
