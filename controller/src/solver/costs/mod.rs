//! The cost in the form the solver evaluates it.
//!
//! [`Problem`] keeps the cost as a list of terms and evaluates it term by term (the
//! reference: the dense KKT step, the SOCP and the tests use it). The solver evaluates the
//! cost, its derivatives and the line-search polynomial once per stage and iteration, so
//! [`Costs`] gathers the thesis's terms, a weight times the square or the fourth power of one
//! state or input, into per-coordinate weights: each of those evaluations is then
//! straight-line code over the coordinates, with no dispatch per term. Every other term
//! (linear forms such as the COP, powers other than 2 and 4) stays in a list, evaluated as
//! [`Problem`] does; a terminal's fourth powers of linear forms are one quartic form
//! (`quartic.rs`). Both forms agree to rounding (`tests.rs`, against [`Problem`]'s).

use crate::problem::{
    MAX_POWER, Problem, StageDerivatives, StageTerm, StageTermKind, add_power_polynomial,
    add_terminal_matrix,
};
use nalgebra::{SMatrix, SVector};

mod diagonal;
mod quartic;

use diagonal::{
    curvature_ratio, diagonal_cost, diagonal_curvature_ratio, diagonal_derivatives,
    diagonal_gradient, diagonal_polynomial, lower,
};
use quartic::QuarticForm;

/// A problem's cost, gathered for evaluation (built once, by [`Costs::new`]).
#[derive(Clone, Debug)]
pub struct Costs<const NX: usize, const NU: usize> {
    /// Sum of the weights of the `x_i²` terms, per state.
    x2: [f64; NX],
    /// Sum of the weights of the `x_i⁴` terms, per state.
    x4: [f64; NX],
    /// The same for the inputs.
    u2: [f64; NU],
    u4: [f64; NU],
    /// Every other term, as the problem states it.
    other: Vec<StageTerm<NX, NU>>,
    /// The terms of `x_N` alone ([`Problem::terminal_terms`]) but the fourth powers of
    /// linear forms, which are in `terminal_quartic`.
    terminal_terms: Vec<StageTerm<NX, NU>>,
    /// The terminal fourth powers of linear forms, gathered into one quartic form.
    terminal_quartic: QuarticForm<NX>,
    /// The terminal `P`.
    terminal: Option<SMatrix<f64, NX, NX>>,
}

impl<const NX: usize, const NU: usize> Costs<NX, NU> {
    /// Gathers `pb`'s terms (allocates the list of the other terms).
    pub fn new(pb: &Problem<NX, NU>) -> Self {
        let mut c = Costs {
            x2: [0.0; NX],
            x4: [0.0; NX],
            u2: [0.0; NU],
            u4: [0.0; NU],
            other: Vec::new(),
            terminal_terms: Vec::new(),
            terminal_quartic: QuarticForm::default(),
            terminal: pb.terminal,
        };
        for t in &pb.terminal_terms {
            match (&t.kind, t.power) {
                (StageTermKind::Linear(g, _), 4) => c.terminal_quartic.add(t.weight, g),
                _ => c.terminal_terms.push(t.clone()),
            }
        }
        for t in &pb.terms {
            match (&t.kind, t.power) {
                (StageTermKind::State(i), 2) => c.x2[*i] += t.weight,
                (StageTermKind::State(i), 4) => c.x4[*i] += t.weight,
                (StageTermKind::Input(i), 2) => c.u2[*i] += t.weight,
                (StageTermKind::Input(i), 4) => c.u4[*i] += t.weight,
                _ => c.other.push(t.clone()),
            }
        }
        c
    }

    /// Stage cost `ℓ(x, u)`.
    #[inline(always)]
    pub fn stage_cost(&self, x: &SVector<f64, NX>, u: &SVector<f64, NU>) -> f64 {
        let mut j = diagonal_cost(&self.x2, &self.x4, x) + diagonal_cost(&self.u2, &self.u4, u);
        for t in &self.other {
            j += t.cost_at(x, Some(u));
        }
        j
    }

    /// Terminal cost `ℓ_N(x)` (the state terms, input-free linear forms and `x' P x`).
    pub fn terminal_cost(&self, x: &SVector<f64, NX>) -> f64 {
        let mut j = diagonal_cost(&self.x2, &self.x4, x);
        for t in self.other.iter().chain(&self.terminal_terms) {
            j += t.cost_at(x, None);
        }
        j += self.terminal_quartic.value(x);
        j + self.terminal.map_or(0.0, |p| (x.transpose() * p * x)[0])
    }

    /// Total cost of a trajectory (`x` has N+1 entries, `u` N).
    pub fn objective(&self, x: &[SVector<f64, NX>], u: &[SVector<f64, NU>]) -> f64 {
        let n = u.len();
        let mut j = 0.0;
        for k in 0..n {
            j += self.stage_cost(&x[k], &u[k]);
        }
        j + self.terminal_cost(&x[n])
    }

    /// Gradient and Hessian of the stage cost, as [`Problem::stage_derivatives`].
    #[inline(always)]
    pub fn stage_derivatives(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        d: &mut StageDerivatives<NX, NU>,
    ) {
        d.S.fill(0.0);
        diagonal_derivatives(&self.x2, &self.x4, x, &mut d.q, &mut d.Q);
        diagonal_derivatives(&self.u2, &self.u4, u, &mut d.r, &mut d.R);
        for t in &self.other {
            t.add_derivatives(x, u, d);
        }
    }

    /// The Hessian blocks, at `(x0, 0)`, of the quadratic that matches every term's value
    /// there: `w v^p` replaced by `w |v0|^{p−2} v²`, whose Hessian is `2/(p(p−1))` of the
    /// term's own (tangent) Hessian at `v0` (a sixth of it for the thesis's fourth powers; the
    /// squares are their own match), the terminal block likewise into `QN`. The weights of the
    /// LQ seed ([`super::riccati::lq_seed`]): the tangent curvature at `x0` is the largest along
    /// a plan whose states decay from `x0`, where a power's curvature falls as `v^{p−2}`, and
    /// over-weights the states; the matched quadratic costs what the term costs at `x0`. The
    /// gradients are left zero.
    pub fn matched_quadratic(
        &self,
        x0: &SVector<f64, NX>,
        d: &mut StageDerivatives<NX, NU>,
        QN: &mut SMatrix<f64, NX, NX>,
    ) {
        let u0 = SVector::<f64, NU>::zeros();
        // Scratch for the gradients the term derivatives add (not used).
        let mut q = SVector::<f64, NX>::zeros();
        // The gathered squares and fourth powers: 2 w2 + 2 w4 v0² on the states (the stage's
        // and the terminal block), 2 w2 on the inputs (at u = 0 a fourth power has no match).
        d.Q.fill(0.0);
        d.S.fill(0.0);
        d.R.fill(0.0);
        QN.fill(0.0);
        for i in 0..NX {
            d.Q[(i, i)] = 2.0 * self.x2[i] + 2.0 * self.x4[i] * x0[i] * x0[i];
            QN[(i, i)] = d.Q[(i, i)];
        }
        for i in 0..NU {
            d.R[(i, i)] = 2.0 * self.u2[i];
        }
        for t in &self.other {
            let f = 2.0 / (t.power * (t.power - 1)) as f64;
            let mut one = StageDerivatives::default();
            t.add_derivatives(x0, &u0, &mut one);
            d.Q += one.Q * f;
            d.S += one.S * f;
            d.R += one.R * f;
            let mut qn = SMatrix::zeros();
            t.add_terminal_derivatives(x0, &mut q, &mut qn);
            *QN += qn * f;
        }
        for t in &self.terminal_terms {
            let f = 2.0 / (t.power * (t.power - 1)) as f64;
            let mut qn = SMatrix::zeros();
            t.add_terminal_derivatives(x0, &mut q, &mut qn);
            *QN += qn * f;
        }
        self.terminal_quartic.add_matched_hessian(x0, QN);
        add_terminal_matrix(self.terminal.as_ref(), x0, &mut q, QN);
        (d.q, d.r) = (SVector::zeros(), SVector::zeros());
    }

    /// Gradient and Hessian of the terminal cost, as [`Problem::terminal_derivatives`], the
    /// Hessian exactly symmetric (its upper triangle taken from its lower: a linear form's
    /// outer product, or a terminal `P` computed numerically, can round the two apart), as the
    /// backward passes take it (`kernels::stage`; the AVX2 pass forms `A'P` as `(P A)'`).
    pub fn terminal_derivatives(
        &self,
        x: &SVector<f64, NX>,
        q: &mut SVector<f64, NX>,
        Q: &mut SMatrix<f64, NX, NX>,
    ) {
        diagonal_derivatives(&self.x2, &self.x4, x, q, Q);
        for t in self.other.iter().chain(&self.terminal_terms) {
            t.add_terminal_derivatives(x, q, Q);
        }
        self.terminal_quartic.add_derivatives(x, q, Q);
        add_terminal_matrix(self.terminal.as_ref(), x, q, Q);
        for c in 0..NX {
            for r in c + 1..NX {
                Q[(c, r)] = Q[(r, c)];
            }
        }
    }

    /// The gradient `(∂ℓ/∂x, ∂ℓ/∂u)` of the stage cost ([`Costs::stage_derivatives`]'s `q`,
    /// `r`, the same numbers, without the Hessian).
    #[inline(always)]
    pub fn stage_gradient(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
    ) -> (SVector<f64, NX>, SVector<f64, NU>) {
        let (mut q, mut r) = (
            diagonal_gradient(&self.x2, &self.x4, x),
            diagonal_gradient(&self.u2, &self.u4, u),
        );
        for t in &self.other {
            t.add_gradient(x, u, &mut q, &mut r);
        }
        (q, r)
    }

    /// The largest `c ≤ 1` for which every term of the cost gives `∇²(term)(x, u) ⪰
    /// c ∇²(term)(xp, up)` at every stage of the plans `(x, u)`, `(xp, up)` (the terminal cost
    /// at `x_N`, `xp_N` too): a term `w v^p` has the Hessian `p (p−1) w v^{p−2} a a'` (`a` the
    /// term's direction in `(x, u)`, `v = a'(x, u)`), which is `(v / v_p)^{p−2}` times its
    /// Hessian at `(xp, up)`, so `c` is the least of `min(1, (v / v_p)^{p−2})` over the terms
    /// and stages (1 for a square, and for a term whose value at `(xp, up)` is 0: its Hessian
    /// there is 0). NaN if a value is not finite. Every term is convex (even powers,
    /// weights ≥ 0), so the cost's Hessian obeys the same bound; what
    /// [`super::riccati::decrement_bound`] uses.
    pub fn curvature_ratio(
        &self,
        (x, u): (&[SVector<f64, NX>], &[SVector<f64, NU>]),
        (xp, up): (&[SVector<f64, NX>], &[SVector<f64, NU>]),
    ) -> f64 {
        let mut c = diagonal_curvature_ratio(&self.x4, x, xp);
        c = lower(c, diagonal_curvature_ratio(&self.u4, u, up));
        let n = u.len();
        for t in &self.other {
            for k in 0..=n {
                let (ui, upi) = (u.get(k), up.get(k));
                if let (Some(v), Some(vp)) = (t.value_of(&x[k], ui), t.value_of(&xp[k], upi)) {
                    c = lower(c, curvature_ratio(v, vp, t.power));
                }
            }
        }
        c
    }

    /// Adds the stage cost along `(x + α dx, u + α du)` to the polynomial in `α`.
    #[inline(always)]
    pub fn add_stage_polynomial(
        &self,
        x: &SVector<f64, NX>,
        u: &SVector<f64, NU>,
        dx: &SVector<f64, NX>,
        du: &SVector<f64, NU>,
        c: &mut Polynomial<NX, NU>,
    ) {
        diagonal_polynomial(&self.x2, &self.x4, x, dx, &mut c.x);
        diagonal_polynomial(&self.u2, &self.u4, u, du, &mut c.u);
        for t in &self.other {
            if let (Some(v), Some(d)) = (t.value_of(x, Some(u)), t.value_of(dx, Some(du))) {
                add_power_polynomial(&mut c.c, t.weight, v, d, t.power);
            }
        }
    }

    /// Adds the terminal cost along `x + α dx` to the polynomial.
    pub fn add_terminal_polynomial(
        &self,
        x: &SVector<f64, NX>,
        dx: &SVector<f64, NX>,
        c: &mut Polynomial<NX, NU>,
    ) {
        diagonal_polynomial(&self.x2, &self.x4, x, dx, &mut c.x);
        for t in self.other.iter().chain(&self.terminal_terms) {
            if let (Some(v), Some(d)) = (t.value_of(x, None), t.value_of(dx, None)) {
                add_power_polynomial(&mut c.c, t.weight, v, d, t.power);
            }
        }
        self.terminal_quartic.add_polynomial(x, dx, &mut c.c);
        if let Some(p) = &self.terminal {
            c.c[0] += (x.transpose() * p * x)[0];
            c.c[1] += 2.0 * (dx.transpose() * p * x)[0];
            c.c[2] += (dx.transpose() * p * dx)[0];
        }
    }
}

/// The cost along a direction as a polynomial in the step, being summed over the stages: the
/// diagonal terms' coefficients per coordinate (so the additions over the stages are
/// `5 (NX + NU)` independent chains, not five), the other terms' directly.
#[derive(Clone, Debug)]
pub struct Polynomial<const NX: usize, const NU: usize> {
    x: [[f64; NX]; 5],
    u: [[f64; NU]; 5],
    c: [f64; MAX_POWER + 1],
}

impl<const NX: usize, const NU: usize> Default for Polynomial<NX, NU> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const NX: usize, const NU: usize> Polynomial<NX, NU> {
    /// Zero.
    pub fn new() -> Self {
        Polynomial {
            x: [[0.0; NX]; 5],
            u: [[0.0; NU]; 5],
            c: [0.0; MAX_POWER + 1],
        }
    }

    /// The coefficients, lowest first.
    pub fn finish(&self) -> [f64; MAX_POWER + 1] {
        let mut c = self.c;
        for (i, ci) in c.iter_mut().take(5).enumerate() {
            *ci += self.x[i].iter().sum::<f64>() + self.u[i].iter().sum::<f64>();
        }
        c
    }
}

#[cfg(test)]
mod tests;
