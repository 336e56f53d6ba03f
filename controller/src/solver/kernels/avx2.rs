//! The backward Riccati pass for the ankle-hip sizes (4 states, 2 inputs) in AVX2 registers.
//!
//! One `__m256d` per column of a 4 × 4 matrix, the 2 × 2 input block in one register
//! (column-major lanes `[(0,0), (1,0), (0,1), (1,1)]`), its `L D L'` in scalars, and the value
//! function `(P, p)` kept in registers from one stage to the next: the pass's dependent chain
//! `P → PB → Quu → L D L' → Z → P` never goes through memory, which the generic stage, a
//! function of matrices in memory, cannot avoid.
//!
//! Each stage does the operations of the generic [`super::stage`] in the same order (every sum
//! from its first term in the order of `k`, no fused multiply-add), so the pass gives the same
//! gains, the same `(P, p)` and the same decrement, bit for bit (tests below): `A'P` is formed
//! as the transpose of `P A` (`P` is exactly symmetric, so each entry is the same products
//! summed in the same order), and the two symmetrisations the generic stage makes of `Qxx` and
//! `Quu` are left out (only their lower triangles are read before `P` is mirrored).

use super::StageDerivatives;
use core::arch::x86_64::*;
use nalgebra::{SMatrix, SVector};

/// Whether this CPU has AVX2, for the tests that compare these passes with the generic ones
/// (they say so and have nothing to compare where it has not).
#[cfg(test)]
pub(crate) fn cpu_has_avx2() -> bool {
    let has = std::arch::is_x86_feature_detected!("avx2");
    if !has {
        eprintln!("this CPU has no AVX2: nothing to compare");
    }
    has
}

/// `(A, B)` at their sizes for 4 states and 2 inputs.
///
/// # Panics
/// Unless `NX = 4` and `NU = 2`.
#[inline(always)]
fn dynamics_4x2<'a, const NX: usize, const NU: usize>(
    a: &'a SMatrix<f64, NX, NX>,
    b: &'a SMatrix<f64, NX, NU>,
) -> (&'a SMatrix<f64, 4, 4>, &'a SMatrix<f64, 4, 2>) {
    assert!(NX == 4 && NU == 2);
    // SAFETY: with NX = 4 and NU = 2 these are the types they are cast to.
    unsafe {
        (
            &*(a as *const SMatrix<f64, NX, NX>).cast(),
            &*(b as *const SMatrix<f64, NX, NU>).cast(),
        )
    }
}

/// A column of 4 (`m.data.0[c]`).
#[inline]
#[target_feature(enable = "avx2")]
fn load(c: &[f64; 4]) -> __m256d {
    // SAFETY: `c` is 4 readable f64s; `loadu` has no alignment requirement.
    unsafe { _mm256_loadu_pd(c.as_ptr()) }
}

/// Stores `v` into a column of 4.
#[inline]
#[target_feature(enable = "avx2")]
fn store(c: &mut [f64; 4], v: __m256d) {
    // SAFETY: `c` is 4 writable f64s; `storeu` has no alignment requirement.
    unsafe { _mm256_storeu_pd(c.as_mut_ptr(), v) }
}

/// `((c0 w0 + c1 w1) + c2 w2) + c3 w3`: the generic `mul`'s column, in its order.
#[inline]
#[target_feature(enable = "avx2")]
fn comb(c: &[__m256d; 4], w: &[f64; 4]) -> __m256d {
    let mut acc = _mm256_mul_pd(c[0], _mm256_set1_pd(w[0]));
    acc = _mm256_add_pd(acc, _mm256_mul_pd(c[1], _mm256_set1_pd(w[1])));
    acc = _mm256_add_pd(acc, _mm256_mul_pd(c[2], _mm256_set1_pd(w[2])));
    _mm256_add_pd(acc, _mm256_mul_pd(c[3], _mm256_set1_pd(w[3])))
}

/// The same with the weights as broadcast registers.
#[inline]
#[target_feature(enable = "avx2")]
fn comb_v(c: &[__m256d; 4], w: &[__m256d; 4]) -> __m256d {
    let mut acc = _mm256_mul_pd(c[0], w[0]);
    acc = _mm256_add_pd(acc, _mm256_mul_pd(c[1], w[1]));
    acc = _mm256_add_pd(acc, _mm256_mul_pd(c[2], w[2]));
    _mm256_add_pd(acc, _mm256_mul_pd(c[3], w[3]))
}

/// Each lane of `v` broadcast.
#[inline]
#[target_feature(enable = "avx2")]
fn lanes(v: __m256d) -> [__m256d; 4] {
    [
        _mm256_permute4x64_pd::<0x00>(v),
        _mm256_permute4x64_pd::<0x55>(v),
        _mm256_permute4x64_pd::<0xAA>(v),
        _mm256_permute4x64_pd::<0xFF>(v),
    ]
}

/// The rows of the 4 × 4 matrix of columns `c` (its transpose's columns).
#[inline]
#[target_feature(enable = "avx2")]
fn transpose(c: &[__m256d; 4]) -> [__m256d; 4] {
    let t0 = _mm256_unpacklo_pd(c[0], c[1]); // c0[0] c1[0] c0[2] c1[2]
    let t1 = _mm256_unpackhi_pd(c[0], c[1]); // c0[1] c1[1] c0[3] c1[3]
    let t2 = _mm256_unpacklo_pd(c[2], c[3]);
    let t3 = _mm256_unpackhi_pd(c[2], c[3]);
    [
        _mm256_permute2f128_pd::<0x20>(t0, t2),
        _mm256_permute2f128_pd::<0x20>(t1, t3),
        _mm256_permute2f128_pd::<0x31>(t0, t2),
        _mm256_permute2f128_pd::<0x31>(t1, t3),
    ]
}

/// The backward pass for 4 states and 2 inputs from the terminal `(P, p)` (`P` symmetric),
/// which it leaves as stage 0's: for `k = n−1 … 0`, `derivatives(k, d)` fills stage `k`'s
/// derivatives, then the stage as [`super::stage`] into `gain[k]`, `feedforward[k]` and
/// `factor[k]` (its `Quu`'s `L D L'` as [`super::Stage::factor`]); returns
/// `Σ_k` of the stages' decrements, summed in the order of the stages.
/// `None` as soon as a stage's `Quu` is not positive definite (only possible without an `r u²`
/// term), `(P, p)` then untouched: the caller makes the generic pass (`riccati::step`'s loop),
/// which handles it.
///
/// # Safety
/// The CPU has AVX2. `NX = 4`, `NU = 2` (asserted) and `gain`, `feedforward`, `factor` have `n`
/// entries (asserted).
#[target_feature(enable = "avx2")]
pub(crate) unsafe fn backward_4x2<const NX: usize, const NU: usize>(
    a: &SMatrix<f64, NX, NX>,
    b: &SMatrix<f64, NX, NU>,
    P: &mut SMatrix<f64, NX, NX>,
    p: &mut SVector<f64, NX>,
    n: usize,
    mut derivatives: impl FnMut(usize, &mut StageDerivatives<NX, NU>),
    gain: &mut [SMatrix<f64, NU, NX>],
    feedforward: &mut [SVector<f64, NU>],
    factor: &mut [SMatrix<f64, NU, NU>],
) -> Option<f64> {
    assert!(NX == 4 && NU == 2 && gain.len() == n && feedforward.len() == n && factor.len() == n);
    let (a, b) = dynamics_4x2(a, b);
    // SAFETY: as above.
    let (P, p): (&mut SMatrix<f64, 4, 4>, &mut SVector<f64, 4>) = unsafe {
        (
            &mut *(P as *mut SMatrix<f64, NX, NX>).cast(),
            &mut *(p as *mut SVector<f64, NX>).cast(),
        )
    };
    let (am, bm) = (&a.data.0, &b.data.0);
    let at = transpose(&[load(&am[0]), load(&am[1]), load(&am[2]), load(&am[3])]);
    // [B_k0, B_k1, B_k0, B_k1] (B'P B's lanes) and [B_k0, B_k1] (B'p's), per k.
    let bb = [0, 1, 2, 3].map(|k| _mm256_set_pd(bm[1][k], bm[0][k], bm[1][k], bm[0][k]));
    let bt = [0, 1, 2, 3].map(|k| _mm_set_pd(bm[1][k], bm[0][k]));
    let pm = &P.data.0;
    let mut pcol = [load(&pm[0]), load(&pm[1]), load(&pm[2]), load(&pm[3])];
    let mut pv = load(&p.data.0[0]);
    let mut d = StageDerivatives::<NX, NU>::default();
    let mut lambda2 = 0.0;
    for k in (0..n).rev() {
        derivatives(k, &mut d);
        // SAFETY: as above.
        let d: &StageDerivatives<4, 2> =
            unsafe { &*(&d as *const StageDerivatives<NX, NU>).cast() };
        let Expanded {
            quu,
            qu,
            qx,
            quxt0,
            quxt1,
            qxx,
        } = expand(&pcol, pv, am, bm, &at, &bb, &bt, d);

        // Quu = L D L' (unit L: l10; D_1 = det / q00), as the generic `ldl`.
        let (lo, hi) = (_mm256_castpd256_pd128(quu), _mm256_extractf128_pd::<1>(quu));
        let (q00, q10, q11) = (
            _mm_cvtsd_f64(lo),
            _mm_cvtsd_f64(_mm_unpackhi_pd(lo, lo)),
            _mm_cvtsd_f64(_mm_unpackhi_pd(hi, hi)),
        );
        let det = q00 * q11 - q10 * q10;
        if q00 <= 0.0 || !q00.is_finite() || det <= 0.0 || !det.is_finite() {
            return None;
        }
        let dinv0 = 1.0 / q00;
        let l10 = q10 * dinv0;
        let dinv1 = q00 * (1.0 / det);
        let vl10 = _mm256_set1_pd(l10);
        // Y' = Qux' L'⁻¹, y = L⁻¹ qu; Z' = Y' D⁻¹, z = D⁻¹ y.
        let yt0 = quxt0;
        let yt1 = _mm256_sub_pd(quxt1, _mm256_mul_pd(vl10, yt0));
        let (qu0, qu1) = (_mm_cvtsd_f64(qu), _mm_cvtsd_f64(_mm_unpackhi_pd(qu, qu)));
        let (yv0, yv1) = (qu0, qu1 - l10 * qu0);
        let (v0, v1) = (_mm256_set1_pd(dinv0), _mm256_set1_pd(dinv1));
        let zt0 = _mm256_mul_pd(yt0, v0);
        let zt1 = _mm256_mul_pd(yt1, v1);
        let (zv0, zv1) = (yv0 * dinv0, yv1 * dinv1);
        // −K' = Z' L⁻¹, −k = L'⁻¹ z.
        let xt0 = _mm256_sub_pd(zt0, _mm256_mul_pd(vl10, zt1));
        let xt1 = zt1;
        let (kf0, kf1) = (zv0 - l10 * zv1, zv1);
        // P = Qxx − Y'Z (column c: less Y' times Z's column c), mirrored; p = qx − Y'z. Z's
        // entries are Y's times D⁻¹ (the same products as `zt`'s lanes), so Y's lanes are
        // broadcast before D⁻¹ is known.
        let (y0, y1) = (lanes(yt0), lanes(yt1));
        let pn = [0, 1, 2, 3].map(|c| {
            _mm256_sub_pd(
                _mm256_sub_pd(qxx[c], _mm256_mul_pd(yt0, _mm256_mul_pd(y0[c], v0))),
                _mm256_mul_pd(yt1, _mm256_mul_pd(y1[c], v1)),
            )
        });
        // Upper triangle := lower: column c's rows above c from the transpose's column c.
        let t = transpose(&pn);
        pcol = [
            pn[0],
            _mm256_blend_pd::<0b0001>(pn[1], t[1]),
            _mm256_blend_pd::<0b0011>(pn[2], t[2]),
            _mm256_blend_pd::<0b0111>(pn[3], t[3]),
        ];
        pv = _mm256_sub_pd(
            _mm256_sub_pd(qx, _mm256_mul_pd(yt0, _mm256_set1_pd(zv0))),
            _mm256_mul_pd(yt1, _mm256_set1_pd(zv1)),
        );
        // SAFETY: gain, feedforward, factor have n entries, k < n (asserted above).
        unsafe {
            store_stage(
                &mut gain[k],
                &mut feedforward[k],
                &mut factor[k],
                [xt0, xt1],
                [kf0, kf1],
                [dinv0, l10, dinv1],
            )
        };
        lambda2 += yv0 * zv0 + yv1 * zv1;
    }
    for c in 0..4 {
        store(&mut P.data.0[c], pcol[c]);
    }
    store(&mut p.data.0[0], pv);
    Some(lambda2)
}

/// One stage's quadratic model from the next stage's `(P, p)` (`pcol`, `pv`), as the generic
/// kernel's `expand`: `Quu` (2 × 2 in one register), `qu`, `qx`, `Qux'`'s two columns, `Qxx`.
struct Expanded {
    quu: __m256d,
    qu: __m128d,
    qx: __m256d,
    quxt0: __m256d,
    quxt1: __m256d,
    qxx: [__m256d; 4],
}

#[inline]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
fn expand(
    pcol: &[__m256d; 4],
    pv: __m256d,
    am: &[[f64; 4]; 4],
    bm: &[[f64; 4]; 2],
    at: &[__m256d; 4],
    bb: &[__m256d; 4],
    bt: &[__m128d; 4],
    d: &StageDerivatives<4, 2>,
) -> Expanded {
    // P B; P A, whose transpose is A'P (P symmetric: the generic `mul(A', P)` entry by entry).
    let pb = [comb(pcol, &bm[0]), comb(pcol, &bm[1])];
    let pa = [
        comb(pcol, &am[0]),
        comb(pcol, &am[1]),
        comb(pcol, &am[2]),
        comb(pcol, &am[3]),
    ];
    let atp = transpose(&pa);
    // B'P B: Σ_k [B_k0, B_k1, B_k0, B_k1] ⊙ [PB_k0, PB_k0, PB_k1, PB_k1], in the order of k.
    let lo = _mm256_unpacklo_pd(pb[0], pb[1]); // pb0[0] pb1[0] pb0[2] pb1[2]
    let hi = _mm256_unpackhi_pd(pb[0], pb[1]); // pb0[1] pb1[1] pb0[3] pb1[3]
    let pbk = [
        _mm256_permute4x64_pd::<0x50>(lo),
        _mm256_permute4x64_pd::<0x50>(hi),
        _mm256_permute4x64_pd::<0xFA>(lo),
        _mm256_permute4x64_pd::<0xFA>(hi),
    ];
    let mut quu = _mm256_mul_pd(bb[0], pbk[0]);
    for j in 1..4 {
        quu = _mm256_add_pd(quu, _mm256_mul_pd(bb[j], pbk[j]));
    }
    // SAFETY: R's storage is 2 × 2 contiguous f64s.
    quu = _mm256_add_pd(quu, unsafe { _mm256_loadu_pd(d.R.data.0.as_ptr().cast()) });
    // B'p + r (two lanes), A'p + q.
    let pl = lanes(pv);
    let mut qu = _mm_mul_pd(bt[0], _mm256_castpd256_pd128(pl[0]));
    for j in 1..4 {
        qu = _mm_add_pd(qu, _mm_mul_pd(bt[j], _mm256_castpd256_pd128(pl[j])));
    }
    // SAFETY: r is 2 contiguous f64s.
    qu = _mm_add_pd(qu, unsafe { _mm_loadu_pd(d.r.data.0[0].as_ptr()) });
    let qx = _mm256_add_pd(comb_v(at, &pl), load(&d.q.data.0[0]));
    // Qux' = A'P B + S' (S stored as [S00 S10 S01 S11 | S02 S12 S03 S13]).
    // SAFETY: S's storage is 2 × 4 contiguous f64s.
    let (s_lo, s_hi) = unsafe {
        let s = d.S.data.0.as_ptr().cast::<f64>();
        (_mm256_loadu_pd(s), _mm256_loadu_pd(s.add(4)))
    };
    let srow0 = _mm256_permute4x64_pd::<0xD8>(_mm256_unpacklo_pd(s_lo, s_hi));
    let srow1 = _mm256_permute4x64_pd::<0xD8>(_mm256_unpackhi_pd(s_lo, s_hi));
    let quxt0 = _mm256_add_pd(comb(&atp, &bm[0]), srow0);
    let quxt1 = _mm256_add_pd(comb(&atp, &bm[1]), srow1);
    // Qxx = A'P A + Q (its lower triangle is what is read).
    let qm = &d.Q.data.0;
    let qxx = [0, 1, 2, 3].map(|c| _mm256_add_pd(comb(&atp, &am[c]), load(&qm[c])));

    Expanded {
        quu,
        qu,
        qx,
        quxt0,
        quxt1,
        qxx,
    }
}

/// Writes a stage's `K` (`−[xt0 xt1]'`), `k` (`−kf`) and factor (`[D⁻¹_0, l10 | 0, D⁻¹_1]`,
/// column-major; `f` is `[D⁻¹_0, l10, D⁻¹_1]`).
///
/// # Safety
/// The CPU has AVX2; `NX = 4`, `NU = 2`.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn store_stage<const NX: usize, const NU: usize>(
    gain: &mut SMatrix<f64, NU, NX>,
    feedforward: &mut SVector<f64, NU>,
    factor: &mut SMatrix<f64, NU, NU>,
    xt: [__m256d; 2],
    kf: [f64; 2],
    f: [f64; 3],
) {
    let (xt0, xt1) = (xt[0], xt[1]);
    let neg = _mm256_set1_pd(-0.0);
    // K (2 × 4, column-major: [K00 K10 K01 K11 | K02 K12 K03 K13]) = −[xt0 xt1]'.
    let lo = _mm256_unpacklo_pd(xt0, xt1); // x0[0] x1[0] x0[2] x1[2]
    let hi = _mm256_unpackhi_pd(xt0, xt1); // x0[1] x1[1] x0[3] x1[3]
    let k01 = _mm256_xor_pd(_mm256_permute2f128_pd::<0x20>(lo, hi), neg);
    let k23 = _mm256_xor_pd(_mm256_permute2f128_pd::<0x31>(lo, hi), neg);
    // SAFETY: K's storage is 2 × 4 contiguous f64s (NX = 4, NU = 2); k is 2 f64s.
    unsafe {
        let kp = gain.data.0.as_mut_ptr().cast::<f64>();
        _mm256_storeu_pd(kp, k01);
        _mm256_storeu_pd(kp.add(4), k23);
        let fp = feedforward.data.0.as_mut_ptr().cast::<f64>();
        *fp = -kf[0];
        *fp.add(1) = -kf[1];
        // [D⁻¹_0, l10 | 0, D⁻¹_1], column-major.
        let lp = factor.data.0.as_mut_ptr().cast::<f64>();
        _mm256_storeu_pd(lp, _mm256_set_pd(f[2], 0.0, f[1], f[0]));
    }
}

/// The closed-loop trial of the line searches (`line_search::closed_loop_trial`) for 4 states
/// and 2 inputs, its dependent chain `x̃_k → ũ_k → x̃_{k+1}` in registers: `ũ_k = (u_k + step
/// k_k) + K_k (x̃_k − x_k)`, `x̃_{k+1} = A x̃_k + B ũ_k` from `x̃_0 = x_0`, each in the order of
/// the generic kernels (`affine`: each row's sum in its two partial sums, `B u` first, then
/// `A x` added), so the plan is the generic trial's and the rollout of its inputs
/// ([`crate::problem::Problem::next_state`]) bit for bit. `stage(x̃_k, ũ_k)` is called for
/// each stage in order (the cost, summed beside the chain).
///
/// # Safety
/// The CPU has AVX2. `NX = 4`, `NU = 2` (asserted); the slices are a horizon's (asserted).
#[target_feature(enable = "avx2")]
pub(crate) unsafe fn trial_4x2<const NX: usize, const NU: usize>(
    a: &SMatrix<f64, NX, NX>,
    b: &SMatrix<f64, NX, NU>,
    (gain, feedforward): (&[SMatrix<f64, NU, NX>], &[SVector<f64, NU>]),
    (x, u): (&[SVector<f64, NX>], &[SVector<f64, NU>]),
    step: f64,
    u_trial: &mut [SVector<f64, NU>],
    x_trial: &mut [SVector<f64, NX>],
    mut stage: impl FnMut(&SVector<f64, NX>, &SVector<f64, NU>),
) {
    let n = u.len();
    assert!(NX == 4 && NU == 2);
    assert!(gain.len() >= n && feedforward.len() >= n && x.len() > n);
    assert!(u_trial.len() >= n && x_trial.len() > n);
    let (a, b) = dynamics_4x2(a, b);
    let (am, bm) = (&a.data.0, &b.data.0);
    let acol = [load(&am[0]), load(&am[1]), load(&am[2]), load(&am[3])];
    let bcol = [load(&bm[0]), load(&bm[1])];
    let vstep = _mm_set1_pd(step);
    let zero = _mm256_setzero_pd();
    // SAFETY (every pointer below): x, x_trial are NX = 4 contiguous f64s per entry, u,
    // u_trial, feedforward 2, gain 2 × 4 (column-major); every index is below n (or n for
    // the states), within the asserted lengths.
    let ld = |v: &SVector<f64, NX>| unsafe { _mm256_loadu_pd(v.data.0[0].as_ptr()) };
    let mut xt = ld(&x[0]);
    for k in 0..n {
        let xk = ld(&x[k]);
        let v = lanes(_mm256_sub_pd(xt, xk));
        // K's columns as 2-lane registers.
        let (k01, k23) = unsafe {
            let kp = gain[k].data.0.as_ptr().cast::<f64>();
            (_mm256_loadu_pd(kp), _mm256_loadu_pd(kp.add(4)))
        };
        let kc = [
            _mm256_castpd256_pd128(k01),
            _mm256_extractf128_pd::<1>(k01),
            _mm256_castpd256_pd128(k23),
            _mm256_extractf128_pd::<1>(k23),
        ];
        let v2 = v.map(|l| _mm256_castpd256_pd128(l));
        let even = _mm_add_pd(_mm_mul_pd(kc[0], v2[0]), _mm_mul_pd(kc[2], v2[2]));
        let odd = _mm_add_pd(_mm_mul_pd(kc[1], v2[1]), _mm_mul_pd(kc[3], v2[3]));
        let (uk, fk) = unsafe {
            (
                _mm_loadu_pd(u[k].data.0[0].as_ptr()),
                _mm_loadu_pd(feedforward[k].data.0[0].as_ptr()),
            )
        };
        let c = _mm_add_pd(uk, _mm_mul_pd(fk, vstep));
        let ut = _mm_add_pd(c, _mm_add_pd(even, odd));
        // B ũ (0 + its two terms, as `affine` with a zero offset), then + A x̃.
        let ub = _mm256_broadcastsd_pd(ut);
        let ub1 = _mm256_permute4x64_pd::<0x55>(_mm256_castpd128_pd256(ut));
        let bu = _mm256_add_pd(
            zero,
            _mm256_add_pd(_mm256_mul_pd(bcol[0], ub), _mm256_mul_pd(bcol[1], ub1)),
        );
        let xl = lanes(xt);
        let ax = _mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(acol[0], xl[0]), _mm256_mul_pd(acol[2], xl[2])),
            _mm256_add_pd(_mm256_mul_pd(acol[1], xl[1]), _mm256_mul_pd(acol[3], xl[3])),
        );
        unsafe {
            _mm256_storeu_pd(x_trial[k].data.0[0].as_mut_ptr(), xt);
            _mm_storeu_pd(u_trial[k].data.0[0].as_mut_ptr(), ut);
        }
        // SAFETY: as above (NX = 4, NU = 2).
        stage(&x_trial[k], &u_trial[k]);
        xt = _mm256_add_pd(bu, ax);
    }
    unsafe { _mm256_storeu_pd(x_trial[n].data.0[0].as_mut_ptr(), xt) };
}
