//! The cost in the form the solver evaluates it.
//!
//! [`Problem`] keeps the cost as a list of terms and evaluates it term by term (the
//! reference: the dense KKT step, the SOCP and the tests use it). The solver evaluates the
//! cost, its derivatives and the line-search polynomial once per stage and iteration, so
//! [`Costs`] gathers the thesis's terms, a weight times the square or the fourth power of one
//! state or input, into per-coordinate weights: each of those evaluations is then
//! straight-line code over the coordinates, with no dispatch per term. Every other term
//! (linear forms such as the COP, powers other than 2 and 4) stays in a list, evaluated as
//! [`Problem`] does. Both forms agree to rounding (tests below, against [`Problem`]'s).

use crate::problem::{
    MAX_POWER, Problem, StageDerivatives, StageTerm, StageTermKind, add_power_polynomial,
    add_terminal_matrix,
};
use nalgebra::{SMatrix, SVector};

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
    /// The terminal fourth powers of linear forms gathered into one symmetric quartic form,
    /// `Σ w (g·x)⁴ = Σ T_ijkl x_i x_j x_k x_l`, `T = Σ w g⊗g⊗g⊗g` (NX⁴ entries, `T[((i NX + j)
    /// NX + k) NX + l]`; empty when there are none): a `tail` terminal has hundreds of them, and
    /// the form costs NX⁴ per evaluation whatever their number.
    terminal_quartic: Vec<f64>,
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
            terminal_quartic: Vec::new(),
            terminal: pb.terminal,
        };
        for t in &pb.terminal_terms {
            match (&t.kind, t.power) {
                (StageTermKind::Linear(g, _), 4) => {
                    if c.terminal_quartic.is_empty() {
                        c.terminal_quartic = vec![0.0; NX * NX * NX * NX];
                    }
                    let mut m = 0;
                    for i in 0..NX {
                        for j in 0..NX {
                            let gij = t.weight * g[i] * g[j];
                            for k in 0..NX {
                                for l in 0..NX {
                                    c.terminal_quartic[m] += gij * g[k] * g[l];
                                    m += 1;
                                }
                            }
                        }
                    }
                }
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
        if !self.terminal_quartic.is_empty() {
            j += (x.transpose() * quartic_contract(&self.terminal_quartic, x, x) * x)[0];
        }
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
        if !self.terminal_quartic.is_empty() {
            // A sixth of the tangent Hessian 12 T(·, ·, x0, x0).
            *QN += quartic_contract(&self.terminal_quartic, x0, x0) * 2.0;
        }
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
        if !self.terminal_quartic.is_empty() {
            // Gradient 4 T(·, x, x, x) = (T(·, ·, x, x) x) 4, Hessian 12 T(·, ·, x, x).
            let m = quartic_contract(&self.terminal_quartic, x, x);
            q.gemv(4.0, &m, x, 1.0);
            *Q += m * 12.0;
        }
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
        if !self.terminal_quartic.is_empty() {
            // T(x + α d)⁴ = Σ_m C(4, m) α^m T(x^{4−m}, d^m).
            let t = &self.terminal_quartic;
            let (mxx, mdd) = (quartic_contract(t, x, x), quartic_contract(t, dx, dx));
            c.c[0] += (x.transpose() * mxx * x)[0];
            c.c[1] += 4.0 * (dx.transpose() * mxx * x)[0];
            c.c[2] += 6.0 * (dx.transpose() * mxx * dx)[0];
            c.c[3] += 4.0 * (dx.transpose() * mdd * x)[0];
            c.c[4] += (dx.transpose() * mdd * dx)[0];
        }
        if let Some(p) = &self.terminal {
            c.c[0] += (x.transpose() * p * x)[0];
            c.c[1] += 2.0 * (dx.transpose() * p * x)[0];
            c.c[2] += (dx.transpose() * p * dx)[0];
        }
    }
}

/// `M = T(·, ·, a, b)` of the quartic form `t` (NX⁴ entries): `M_ij = Σ_kl T_ijkl a_k b_l`.
#[inline]
fn quartic_contract<const NX: usize>(
    t: &[f64],
    a: &SVector<f64, NX>,
    b: &SVector<f64, NX>,
) -> SMatrix<f64, NX, NX> {
    let mut ab = [[0.0; NX]; NX];
    for k in 0..NX {
        for l in 0..NX {
            ab[k][l] = a[k] * b[l];
        }
    }
    let mut m = SMatrix::<f64, NX, NX>::zeros();
    let mut idx = 0;
    for i in 0..NX {
        for j in 0..NX {
            let mut s = 0.0;
            for row in &ab {
                for v in row {
                    s += t[idx] * v;
                    idx += 1;
                }
            }
            m[(i, j)] = s;
        }
    }
    m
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

/// `Σ_i w2_i v_i² + w4_i v_i⁴`.
#[inline(always)]
fn diagonal_cost<const D: usize>(w2: &[f64; D], w4: &[f64; D], v: &SVector<f64, D>) -> f64 {
    let mut j = 0.0;
    for i in 0..D {
        let v2 = v[i] * v[i];
        j += v2 * (w2[i] + w4[i] * v2);
    }
    j
}

/// Sets `g` to the gradient of [`diagonal_cost`] and `h` to its (diagonal) Hessian.
///
/// Both are formed as whole values and stored whole: the stage kernel loads `h` by columns
/// right after, and a column load that spans several scalar stores into the same matrix
/// cannot be forwarded from them (it waits for the stores to retire).
#[inline(always)]
fn diagonal_derivatives<const D: usize>(
    w2: &[f64; D],
    w4: &[f64; D],
    v: &SVector<f64, D>,
    g: &mut SVector<f64, D>,
    h: &mut SMatrix<f64, D, D>,
) {
    *g = diagonal_gradient(w2, w4, v);
    let mut hv = [[0.0; D]; D];
    for i in 0..D {
        hv[i][i] = 2.0 * w2[i] + 12.0 * w4[i] * (v[i] * v[i]);
    }
    *h = SMatrix::from_data(nalgebra::ArrayStorage(hv));
}

/// `min(1, (v / vp)^{p−2})`, the ratio of `v^p`'s curvature at `v` to that at `vp` capped at 1
/// (1 where `vp = 0` or `p = 2`); NaN unless `v` and `vp` are finite.
#[inline(always)]
fn curvature_ratio(v: f64, vp: f64, p: u32) -> f64 {
    if !(v.is_finite() && vp.is_finite()) {
        return f64::NAN;
    }
    if p == 2 || vp == 0.0 {
        return 1.0;
    }
    let s = (v / vp) * (v / vp);
    let r = if p == 4 { s } else { s.powi(p as i32 / 2 - 1) };
    r.min(1.0)
}

/// The least of [`curvature_ratio`] over the coordinates that a fourth power weighs and the
/// stages, without branches (so it vectorises over the coordinates): each ratio is `v²/vp²`,
/// or 1 where `vp = 0` or no fourth power weighs the coordinate, capped at 1; a value that is
/// not finite makes the sum of squares checked at the end NaN or infinite.
#[inline(always)]
fn diagonal_curvature_ratio<const D: usize>(
    w4: &[f64; D],
    v: &[SVector<f64, D>],
    vp: &[SVector<f64, D>],
) -> f64 {
    if w4.iter().all(|w| *w == 0.0) {
        return 1.0;
    }
    let (mut c, mut size) = ([1.0f64; D], [0.0f64; D]);
    for (v, vp) in v.iter().zip(vp) {
        for i in 0..D {
            let (v2, vp2) = (v[i] * v[i], vp[i] * vp[i]);
            size[i] += v2 + vp2;
            let r = if w4[i] != 0.0 && vp2 > 0.0 {
                v2 / vp2
            } else {
                1.0
            };
            c[i] = c[i].min(r);
        }
    }
    if size.iter().all(|s| s.is_finite()) {
        c.iter().fold(1.0, |a, b| a.min(*b))
    } else {
        f64::NAN
    }
}

/// The lesser of `c` and `r`, NaN if either is.
#[inline(always)]
fn lower(c: f64, r: f64) -> f64 {
    if r < c || r.is_nan() { r } else { c }
}

/// The gradient of [`diagonal_cost`] (also [`diagonal_derivatives`]'s).
#[inline(always)]
fn diagonal_gradient<const D: usize>(
    w2: &[f64; D],
    w4: &[f64; D],
    v: &SVector<f64, D>,
) -> SVector<f64, D> {
    let mut gv = [0.0; D];
    for i in 0..D {
        let v2 = v[i] * v[i];
        gv[i] = v[i] * (2.0 * w2[i] + 4.0 * w4[i] * v2);
    }
    SVector::from(gv)
}

/// Adds `w2_i (v_i + α d_i)² + w4_i (v_i + α d_i)⁴` to coordinate `i`'s coefficients `c[·][i]`.
#[inline(always)]
fn diagonal_polynomial<const D: usize>(
    w2: &[f64; D],
    w4: &[f64; D],
    v: &SVector<f64, D>,
    d: &SVector<f64, D>,
    c: &mut [[f64; D]; 5],
) {
    for i in 0..D {
        let (v1, d1) = (v[i], d[i]);
        let (v2, d2, vd) = (v1 * v1, d1 * d1, v1 * d1);
        let (a, b) = (w2[i], w4[i]);
        c[0][i] += v2 * (a + b * v2);
        c[1][i] += vd * (2.0 * a + 4.0 * b * v2);
        c[2][i] += d2 * (a + 6.0 * b * v2);
        c[3][i] += 4.0 * b * vd * d2;
        c[4][i] += b * d2 * d2;
    }
}

#[cfg(test)]
mod tests {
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
}
