//! The backward Riccati stage on fixed sizes, written out on nalgebra's column-major arrays
//! with the primitives of `arrays` (unrolled, no bounds checks); `avx2` is the same stage for
//! the ankle-hip sizes in registers.
//!
//! The recursion is sequential (stage `k` needs stage `k+1`'s `P`), so a stage's time is its
//! critical path as much as its flop count: `P → PB → B'PB → factor → P`. The kernel keeps
//! that path short: the square-root-free Cholesky `Quu = L D L'` (unit `L`: no square root,
//! one reciprocal per input), the products in column form (vectorised over the rows), and
//! `P = Qxx − Y'D⁻¹Y` formed once per entry pair, so `P` is exactly symmetric.
//!
//! One stage (`riccati` module docs): with `L D L' = Quu`, `Y = L⁻¹ Qux`, `y = L⁻¹ qu`,
//! `Z = D⁻¹ Y`, `z = D⁻¹ y`, the gains are `K = −L'⁻¹ Z`, `k = −L'⁻¹ z`, and the value
//! function `P = Qxx − Y'Z`, `p = qx − Y'z` (which is `Qxx + Qux'K`, `qx + Qux'k`).

use nalgebra::{SMatrix, SVector};

/// The gradient and Hessian of a stage cost at `(x, u)`:
/// `ℓ ≈ ℓ0 + q'dx + r'du + ½ [dx; du]' [[Q, S'], [S, R]] [dx; du]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StageDerivatives<const NX: usize, const NU: usize> {
    /// `∂ℓ/∂x`.
    pub q: SVector<f64, NX>,
    /// `∂ℓ/∂u`.
    pub r: SVector<f64, NU>,
    /// `∂²ℓ/∂x²`.
    pub Q: SMatrix<f64, NX, NX>,
    /// `∂²ℓ/∂u∂x`.
    pub S: SMatrix<f64, NU, NX>,
    /// `∂²ℓ/∂u²`.
    pub R: SMatrix<f64, NU, NU>,
}

impl<const NX: usize, const NU: usize> Default for StageDerivatives<NX, NU> {
    fn default() -> Self {
        StageDerivatives {
            q: SVector::zeros(),
            r: SVector::zeros(),
            Q: SMatrix::zeros(),
            S: SMatrix::zeros(),
            R: SMatrix::zeros(),
        }
    }
}

mod arrays;
pub use arrays::affine;
use arrays::{Cm, backward, forward, ldl, mul, sum, transpose};

#[cfg(target_arch = "x86_64")]
pub(crate) mod avx2;

/// What one backward stage produces.
pub struct Stage<const NX: usize, const NU: usize> {
    /// Feedback gain `K`.
    pub K: SMatrix<f64, NU, NX>,
    /// Feedforward `k`.
    pub k: SVector<f64, NU>,
    /// The value function's Hessian at this stage.
    pub P: SMatrix<f64, NX, NX>,
    /// Its gradient.
    pub p: SVector<f64, NX>,
    /// This stage's share of the squared Newton decrement, `qu' Quu⁻¹ qu = y'D⁻¹y ≥ 0` (the
    /// quadratic model's minimum is `−½ Σ_k` of these).
    pub decrement: f64,
    /// `Quu = L D L'` in one matrix: `L`'s strictly lower part below the diagonal, `D⁻¹` on
    /// it (the upper part zero); what [`super::riccati::decrement_bound`] solves with.
    pub factor: SMatrix<f64, NU, NU>,
    /// Whether `factor` is of the stage's own `Quu` (not ridged: see [`stage`]).
    pub plain: bool,
}

/// One backward Riccati stage from the next stage's `(P, p)` (`P` symmetric) and this
/// stage's derivatives (the Newton step's ridges are in them). When `Quu` is not positive definite (only possible without an `r u²`
/// term) it is ridged by `1e-12 |tr Quu|`; when that fails too the stage has no control
/// (`K = 0`, `k = 0`, `P = Qxx`, `p = qx`) and the flag is `false`.
#[inline(always)]
pub fn stage<const NX: usize, const NU: usize>(
    a: &SMatrix<f64, NX, NX>,
    b: &SMatrix<f64, NX, NU>,
    P: &SMatrix<f64, NX, NX>,
    p: &SVector<f64, NX>,
    d: &StageDerivatives<NX, NU>,
) -> (Stage<NX, NU>, bool) {
    let mut q = expand(&a.data.0, &b.data.0, &P.data.0, &p.data.0, d);
    let mut out = Stage {
        K: SMatrix::zeros(),
        k: SVector::zeros(),
        P: SMatrix::zeros(),
        p: SVector::zeros(),
        decrement: 0.0,
        factor: SMatrix::zeros(),
        plain: true,
    };
    let Some((l, dinv)) = factor(&mut q.quu, &mut out.plain) else {
        out.P = SMatrix::from_data(nalgebra::ArrayStorage(q.qxx));
        out.p = SVector::from(q.qx);
        return (out, false);
    };
    let g = gains(&q, &l, &dinv);
    value(&q, &g, &mut out);
    for c in 0..NX {
        for i in 0..NU {
            out.K[(i, c)] = -g.xt[i][c];
        }
    }
    for i in 0..NU {
        out.k[i] = -g.kf[i];
    }
    out.decrement = sum::<NU>(|i| g.yv[i] * g.zv[i]);
    for c in 0..NU {
        out.factor[(c, c)] = dinv[c];
        for r in c + 1..NU {
            out.factor[(r, c)] = l[c][r];
        }
    }
    (out, true)
}

/// The stage's quadratic model, column form (`Qux'` is `quxt`).
struct Expanded<const NX: usize, const NU: usize> {
    quu: Cm<NU, NU>,
    quxt: Cm<NX, NU>,
    qxx: Cm<NX, NX>,
    qu: [f64; NU],
    qx: [f64; NX],
}

/// `Quu = R + B'PB`, `Qux' = S' + A'PB`, `Qxx = Q + A'PA`, `qu = r + B'p`, `qx = q + A'p`.
#[inline(always)]
fn expand<const NX: usize, const NU: usize>(
    a: &Cm<NX, NX>,
    b: &Cm<NX, NU>,
    pm: &Cm<NX, NX>,
    pv: &Cm<NX, 1>,
    d: &StageDerivatives<NX, NU>,
) -> Expanded<NX, NU> {
    let (q, r) = (&d.q, &d.r);
    let (Qk, Sk, Rk) = (&d.Q.data.0, &d.S.data.0, &d.R.data.0);
    // Column form throughout: every product and update below makes each result column a
    // combination of columns (`a'`, `b'` stored), the form that vectorises over the rows; the
    // input side is kept transposed (`Qux'`, `Y'`, `Z'`, `K'`: NX-long columns).
    let (at, bt) = (transpose(a), transpose(b));
    let pb = mul(pm, b); // P B: on the critical path, first
    let atp = mul(&at, pm); // A'P
    let mut quu = mul(&bt, &pb); // B'P B
    let mut quxt = mul(&atp, b); // A'P B = Qux'
    let mut qxx = mul(&atp, a); // A'P A
    // Exactly symmetric (the lower triangles' rounding mirrored onto the upper).
    for c in 0..NU {
        for r in c + 1..NU {
            quu[r][c] = quu[c][r];
        }
    }
    for c in 0..NX {
        for r in c + 1..NX {
            qxx[r][c] = qxx[c][r];
        }
    }
    let mut qu = mul(&bt, pv)[0]; // B'p
    let mut qx = mul(&at, pv)[0]; // A'p
    for i in 0..NU {
        qu[i] += r[i];
        for j in 0..NU {
            quu[j][i] += Rk[j][i];
        }
        for j in 0..NX {
            quxt[i][j] += Sk[j][i];
        }
    }
    for i in 0..NX {
        qx[i] += q[i];
        for j in 0..NX {
            qxx[j][i] += Qk[j][i];
        }
    }
    Expanded {
        quu,
        quxt,
        qxx,
        qu,
        qx,
    }
}

/// `Quu = L D L'` (`D⁻¹` returned); ridged by `1e-12 |tr Quu|` once when it is not positive
/// definite (`plain` cleared); `None` when that fails too.
#[inline(always)]
fn factor<const NU: usize>(
    quu: &mut Cm<NU, NU>,
    plain: &mut bool,
) -> Option<(Cm<NU, NU>, [f64; NU])> {
    if let Some(f) = ldl(quu) {
        return Some(f);
    }
    *plain = false;
    let tr: f64 = (0..NU).map(|i| quu[i][i]).sum();
    let bump = 1e-12 * tr.abs().max(1e-300);
    for i in 0..NU {
        quu[i][i] += bump;
    }
    ldl(quu)
}

/// The solves of one stage: `Y'`, `Z'`, `y`, `z`, and the gains' negatives `X' = −K'`,
/// `kf = −k`.
struct Gains<const NX: usize, const NU: usize> {
    yt: Cm<NX, NU>,
    zt: Cm<NX, NU>,
    yv: [f64; NU],
    zv: [f64; NU],
    xt: Cm<NX, NU>,
    kf: [f64; NU],
}

#[inline(always)]
fn gains<const NX: usize, const NU: usize>(
    q: &Expanded<NX, NU>,
    l: &Cm<NU, NU>,
    dinv: &[f64; NU],
) -> Gains<NX, NU> {
    // Y' = Qux' L'⁻¹ (column i less the earlier columns), Z' = Y' D⁻¹; y = L⁻¹ qu, z = D⁻¹ y.
    let mut yt = q.quxt;
    for i in 0..NU {
        for j in 0..i {
            let lij = l[j][i];
            for rr in 0..NX {
                yt[i][rr] -= lij * yt[j][rr];
            }
        }
    }
    let yv = forward(l, &[q.qu])[0];
    let (mut zt, mut zv) = (yt, yv);
    for i in 0..NU {
        zv[i] *= dinv[i];
        for rr in 0..NX {
            zt[i][rr] *= dinv[i];
        }
    }
    // −K' = Z' L⁻¹ (column i less the later columns); −k = L'⁻¹ z.
    let mut xt = zt;
    for i in (0..NU).rev() {
        for j in i + 1..NU {
            let lji = l[i][j];
            for rr in 0..NX {
                xt[i][rr] -= lji * xt[j][rr];
            }
        }
    }
    let kf = backward(l, &[zv])[0];
    Gains {
        yt,
        zt,
        yv,
        zv,
        xt,
        kf,
    }
}

/// The value function: `P = Qxx − Y'Z` (column c: Qxx's less Y' times Z's column c), then
/// mirrored; `p = qx − Y'z`.
#[inline(always)]
fn value<const NX: usize, const NU: usize>(
    q: &Expanded<NX, NU>,
    g: &Gains<NX, NU>,
    out: &mut Stage<NX, NU>,
) {
    let mut pn = q.qxx;
    for c in 0..NX {
        for i in 0..NU {
            let zic = g.zt[i][c];
            for rr in 0..NX {
                pn[c][rr] -= g.yt[i][rr] * zic;
            }
        }
    }
    for c in 0..NX {
        for rr in c + 1..NX {
            pn[rr][c] = pn[c][rr];
        }
    }
    let mut pp = q.qx;
    for i in 0..NU {
        for rr in 0..NX {
            pp[rr] -= g.yt[i][rr] * g.zv[i];
        }
    }
    out.P = SMatrix::from_data(nalgebra::ArrayStorage(pn));
    out.p = SVector::from(pp);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The stage as the equations write it, with nalgebra's general products and inverse.
    fn reference<const NX: usize, const NU: usize>(
        a: &SMatrix<f64, NX, NX>,
        b: &SMatrix<f64, NX, NU>,
        P: &SMatrix<f64, NX, NX>,
        p: &SVector<f64, NX>,
        d: &StageDerivatives<NX, NU>,
    ) -> Stage<NX, NU> {
        let (q, r, Q, S, R) = (d.q, d.r, d.Q, d.S, d.R);
        let quu = R + b.transpose() * P * b;
        let qux = S + b.transpose() * P * a;
        let qxx = Q + a.transpose() * P * a;
        let inv = quu.try_inverse().unwrap();
        let K = -inv * qux;
        let k = -inv * (r + b.transpose() * p);
        Stage {
            K,
            k,
            P: qxx + qux.transpose() * K,
            p: q + a.transpose() * p + qux.transpose() * k,
            decrement: -(r + b.transpose() * p).dot(&k),
            factor: SMatrix::zeros(),
            plain: true,
        }
    }

    fn check<const NX: usize, const NU: usize>(seed: u64) {
        // Deterministic pseudo-random entries in [-1, 1).
        let mut s = seed;
        let mut next = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        let a = SMatrix::<f64, NX, NX>::from_fn(|_, _| next()) + SMatrix::identity();
        let b = SMatrix::<f64, NX, NU>::from_fn(|_, _| next());
        let m = SMatrix::<f64, NX, NX>::from_fn(|_, _| next());
        let P = m * m.transpose() + SMatrix::identity();
        let p = SVector::<f64, NX>::from_fn(|_, _| next());
        let q = SVector::<f64, NX>::from_fn(|_, _| next());
        let r = SVector::<f64, NU>::from_fn(|_, _| next());
        let mq = SMatrix::<f64, NX, NX>::from_fn(|_, _| next());
        let Q = mq * mq.transpose();
        let S = SMatrix::<f64, NU, NX>::from_fn(|_, _| 0.1 * next());
        let R = SMatrix::<f64, NU, NU>::identity() * 2.0;
        let d = StageDerivatives { q, r, Q, S, R };
        let (got, ok) = stage(&a, &b, &P, &p, &d);
        assert!(ok);
        let want = reference(&a, &b, &P, &p, &d);
        let scale = want.P.amax().max(1.0);
        assert!(
            (got.K - want.K).amax() < 1e-12 * want.K.amax().max(1.0),
            "K"
        );
        assert!(
            (got.k - want.k).amax() < 1e-12 * want.k.amax().max(1.0),
            "k"
        );
        assert!((got.P - want.P).amax() < 1e-12 * scale, "P");
        assert!(
            (got.p - want.p).amax() < 1e-12 * want.p.amax().max(1.0),
            "p"
        );
        assert!(
            (got.decrement - want.decrement).abs() < 1e-12 * want.decrement.abs().max(1.0),
            "decrement"
        );
        assert_eq!(got.P, got.P.transpose(), "P is exactly symmetric");
        // The factor: L D L' = Quu.
        let quu = d.R + b.transpose() * P * b;
        let (mut l, mut dm) = (
            SMatrix::<f64, NU, NU>::identity(),
            SMatrix::<f64, NU, NU>::zeros(),
        );
        for c in 0..NU {
            dm[(c, c)] = 1.0 / got.factor[(c, c)];
            for r in c + 1..NU {
                l[(r, c)] = got.factor[(r, c)];
                assert_eq!(got.factor[(c, r)], 0.0, "upper part zero");
            }
        }
        assert!(got.plain);
        assert!(
            (l * dm * l.transpose() - quu).amax() < 1e-12 * quu.amax(),
            "L D L' = Quu"
        );
    }

    #[test]
    fn the_fixed_size_stage_equals_the_equations_to_1e_12() {
        for seed in 0..20 {
            check::<2, 1>(seed);
            check::<4, 2>(seed);
        }
    }

    /// `A`, `B`, the terminal `(P, p)` and the stages' derivatives.
    #[cfg(target_arch = "x86_64")]
    type RandomPass = (
        SMatrix<f64, 4, 4>,
        SMatrix<f64, 4, 2>,
        SMatrix<f64, 4, 4>,
        SVector<f64, 4>,
        Vec<StageDerivatives<4, 2>>,
    );

    /// A random problem of 4 states and 2 inputs over `n` stages: a mildly unstable `A`, every
    /// block of the derivatives filled (`Q`, `R` positive definite, `S` small), a positive
    /// definite terminal `P`.
    #[cfg(target_arch = "x86_64")]
    fn random_pass(seed: u64, n: usize) -> RandomPass {
        let mut s = seed.wrapping_add(0x9e3779b97f4a7c15);
        let mut next = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        let a = SMatrix::<f64, 4, 4>::from_fn(|_, _| 0.2 * next()) + SMatrix::identity();
        let b = SMatrix::<f64, 4, 2>::from_fn(|_, _| next());
        let m = SMatrix::<f64, 4, 4>::from_fn(|_, _| next());
        let P = m * m.transpose() + SMatrix::identity();
        let p = SVector::<f64, 4>::from_fn(|_, _| next());
        let d = (0..n)
            .map(|_| {
                let mq = SMatrix::<f64, 4, 4>::from_fn(|_, _| next());
                let mr = SMatrix::<f64, 2, 2>::from_fn(|_, _| next());
                StageDerivatives {
                    q: SVector::from_fn(|_, _| next()),
                    r: SVector::from_fn(|_, _| next()),
                    Q: mq * mq.transpose(),
                    S: SMatrix::from_fn(|_, _| 0.1 * next()),
                    R: mr * mr.transpose() + SMatrix::identity() * 0.1,
                }
            })
            .collect();
        (a, b, P, p, d)
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx2_pass_is_the_generic_pass_bit_for_bit() {
        if !avx2::cpu_has_avx2() {
            return;
        }
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for seed in 0..50 {
            let n = 40;
            let (a, b, P0, p0, d) = random_pass(seed, n);
            // The generic stage, stage by stage.
            let (mut P, mut p, mut lambda2) = (P0, p0, 0.0);
            let mut gains = vec![(SMatrix::<f64, 2, 4>::zeros(), SVector::<f64, 2>::zeros()); n];
            let mut factors = vec![SMatrix::<f64, 2, 2>::zeros(); n];
            for k in (0..n).rev() {
                let (st, ok) = stage(&a, &b, &P, &p, &d[k]);
                assert!(
                    ok && st.plain,
                    "seed {seed}: stage {k} not positive definite"
                );
                gains[k] = (st.K, st.k);
                factors[k] = st.factor;
                (P, p) = (st.P, st.p);
                lambda2 += st.decrement;
            }
            let (mut Pv, mut pv) = (P0, p0);
            let (mut K, mut kf) = (vec![SMatrix::zeros(); n], vec![SVector::zeros(); n]);
            let mut factor = vec![SMatrix::zeros(); n];
            let mut asked = Vec::new();
            // SAFETY: the CPU has AVX2 (checked above); NX = 4, NU = 2; n gains.
            let got = unsafe {
                avx2::backward_4x2(
                    &a,
                    &b,
                    &mut Pv,
                    &mut pv,
                    n,
                    |k, out| {
                        asked.push(k);
                        *out = d[k];
                    },
                    &mut K,
                    &mut kf,
                    &mut factor,
                )
            };
            assert_eq!(
                asked,
                (0..n).rev().collect::<Vec<_>>(),
                "stages in backward order"
            );
            let got = got.expect("every stage positive definite");
            assert_eq!(got.to_bits(), lambda2.to_bits(), "seed {seed}: decrement");
            assert_eq!(bits(Pv.as_slice()), bits(P.as_slice()), "seed {seed}: P_0");
            assert_eq!(bits(pv.as_slice()), bits(p.as_slice()), "seed {seed}: p_0");
            for k in 0..n {
                assert_eq!(
                    bits(K[k].as_slice()),
                    bits(gains[k].0.as_slice()),
                    "seed {seed}: K_{k}"
                );
                assert_eq!(
                    bits(kf[k].as_slice()),
                    bits(gains[k].1.as_slice()),
                    "seed {seed}: k_{k}"
                );
                assert_eq!(
                    bits(factor[k].as_slice()),
                    bits(factors[k].as_slice()),
                    "seed {seed}: L D L' of stage {k}"
                );
            }
            // Not one stage's gain copied over the pass: they vary over the stages.
            assert!(K[0] != K[n - 1]);
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_avx2_pass_gives_way_where_the_input_block_is_not_positive_definite() {
        if !avx2::cpu_has_avx2() {
            return;
        }
        let (a, b, P0, p0, mut d) = random_pass(7, 5);
        let (mut P, mut p) = (P0, p0);
        // Stage 2 (the third asked for) with an indefinite R that B'P B cannot make positive.
        d[2].R = SMatrix::<f64, 2, 2>::identity() * -1e9;
        let (mut K, mut kf) = (vec![SMatrix::zeros(); 5], vec![SVector::zeros(); 5]);
        let mut factor = vec![SMatrix::zeros(); 5];
        // SAFETY: the CPU has AVX2 (checked above); NX = 4, NU = 2; 5 gains.
        let got = unsafe {
            avx2::backward_4x2(
                &a,
                &b,
                &mut P,
                &mut p,
                5,
                |k, out| *out = d[k],
                &mut K,
                &mut kf,
                &mut factor,
            )
        };
        assert_eq!(got, None);
        assert_eq!((P, p), (P0, p0), "(P, p) untouched");
    }

    #[test]
    fn a_singular_input_block_leaves_the_stage_without_control() {
        let a = SMatrix::<f64, 2, 2>::identity() * 2.0;
        let b = SMatrix::<f64, 2, 1>::zeros();
        let P = SMatrix::<f64, 2, 2>::identity();
        let q = SVector::<f64, 2>::new(1.0, 2.0);
        let r = SVector::<f64, 1>::zeros();
        // An indefinite input block (R = -1, B = 0): the trace-relative ridge cannot fix it.
        let (S, R) = (
            SMatrix::<f64, 1, 2>::zeros(),
            SMatrix::<f64, 1, 1>::new(-1.0),
        );
        let Q = SMatrix::<f64, 2, 2>::identity();
        let d = StageDerivatives { q, r, Q, S, R };
        let (st, ok) = stage(&a, &b, &P, &q, &d);
        assert!(!ok && !st.plain);
        assert_eq!(st.K, SMatrix::<f64, 1, 2>::zeros());
        // P = Q + A'PA = 5 I, p = q + A'p = 3 q.
        assert_eq!(st.P, SMatrix::<f64, 2, 2>::identity() * 5.0);
        assert_eq!(st.p, q * 3.0);
        // A positive input block (R = 0.5) factorises.
        let positive = StageDerivatives {
            R: SMatrix::<f64, 1, 1>::new(0.5),
            ..d
        };
        assert!(stage(&a, &b, &P, &q, &positive).1);
    }
}
