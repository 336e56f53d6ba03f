//! The backward Riccati stage on fixed sizes, written out on nalgebra's column-major arrays
//! (`m.data.0[c][r]` is entry `(r, c)`): every loop has a compile-time trip count, so the
//! compiler unrolls it and drops the bounds checks that the generic matrix products keep.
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

use crate::problem::StageDerivatives;
use nalgebra::{SMatrix, SVector};

/// A column-major `R × C` array.
type Cm<const R: usize, const C: usize> = [[f64; R]; C];

/// `Σ_k f(k)` over `0..K` in two interleaved partial sums (the even and the odd `k`): the
/// dependent chain of additions is half as long as a running sum's.
#[inline(always)]
fn sum<const K: usize>(f: impl Fn(usize) -> f64) -> f64 {
    let (mut even, mut odd) = (0.0, 0.0);
    let mut k = 0;
    while k + 1 < K {
        even += f(k);
        odd += f(k + 1);
        k += 2;
    }
    if k < K {
        even += f(k);
    }
    even + odd
}

/// `a b`, column by column (each column of the result a combination of `a`'s columns: the
/// form that vectorises over the rows).
#[inline(always)]
fn mul<const R: usize, const K: usize, const C: usize>(a: &Cm<R, K>, b: &Cm<K, C>) -> Cm<R, C> {
    let mut out = [[0.0; R]; C];
    for c in 0..C {
        for k in 0..K {
            let bkc = b[c][k];
            for r in 0..R {
                out[c][r] += a[k][r] * bkc;
            }
        }
    }
    out
}

/// The transpose of `a`.
#[inline(always)]
fn transpose<const R: usize, const C: usize>(a: &Cm<R, C>) -> Cm<C, R> {
    let mut t = [[0.0; C]; R];
    for c in 0..C {
        for r in 0..R {
            t[r][c] = a[c][r];
        }
    }
    t
}

/// `m v + c` with each row's sum in two interleaved halves (the forward pass's chain).
#[inline(always)]
pub fn affine<const R: usize, const C: usize>(
    m: &SMatrix<f64, R, C>,
    v: &SVector<f64, C>,
    c: &SVector<f64, R>,
) -> SVector<f64, R> {
    let (m, v) = (&m.data.0, &v.data.0[0]);
    let mut out = *c;
    for r in 0..R {
        out[r] += sum::<C>(|k| m[k][r] * v[k]);
    }
    out
}

/// The factors `L D L'` of a symmetric `N × N` matrix: `L` unit lower-triangular (its
/// strictly lower part returned; the diagonal is 1) and the reciprocals of `D`; `None` unless
/// positive definite (every `D_j > 0` and finite).
#[inline(always)]
fn ldl<const N: usize>(m: &Cm<N, N>) -> Option<(Cm<N, N>, [f64; N])> {
    let mut l = [[0.0; N]; N];
    let (mut d, mut dinv) = ([0.0; N], [0.0; N]);
    for j in 0..N {
        // d_j = m_jj − Σ_k l_jk² d_k, l_ij = (m_ij − Σ_k l_ik l_jk d_k) / d_j.
        let mut dj = m[j][j];
        for k in 0..j {
            dj -= l[k][j] * l[k][j] * d[k];
        }
        if dj <= 0.0 || !dj.is_finite() {
            return None;
        }
        d[j] = dj;
        dinv[j] = 1.0 / dj;
        for i in j + 1..N {
            let mut s = m[j][i];
            for k in 0..j {
                s -= l[k][i] * l[k][j] * d[k];
            }
            l[j][i] = s * dinv[j];
        }
    }
    Some((l, dinv))
}

/// `L⁻¹ b` for unit lower-triangular `L` (each column of `b`).
#[inline(always)]
fn forward<const N: usize, const C: usize>(l: &Cm<N, N>, b: &Cm<N, C>) -> Cm<N, C> {
    let mut x = *b;
    for c in 0..C {
        for i in 0..N {
            for k in 0..i {
                x[c][i] -= l[k][i] * x[c][k];
            }
        }
    }
    x
}

/// `L'⁻¹ b` for unit lower-triangular `L` (each column of `b`).
#[inline(always)]
fn backward<const N: usize, const C: usize>(l: &Cm<N, N>, b: &Cm<N, C>) -> Cm<N, C> {
    let mut x = *b;
    for c in 0..C {
        for i in (0..N).rev() {
            for k in i + 1..N {
                x[c][i] -= l[i][k] * x[c][k];
            }
        }
    }
    x
}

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
}

/// One backward Riccati stage from the next stage's `(P, p)` (`P` symmetric) and this
/// stage's derivatives. When `Quu` is not positive definite (only possible without an `r u²`
/// term) it is ridged by `1e-12 |tr Quu|`; when that fails too the stage has no control
/// (`K = 0`, `k = 0`, `P = Qxx`, `p = qx`) and the flag is `false`.
#[inline(always)]
pub fn stage<const NX: usize, const NU: usize>(
    a: &SMatrix<f64, NX, NX>,
    b: &SMatrix<f64, NX, NU>,
    P: &SMatrix<f64, NX, NX>,
    p: &SVector<f64, NX>,
    d: &StageDerivatives<NX, NU>,
    ridge: f64,
) -> (Stage<NX, NU>, bool) {
    let (q, r) = (&d.q, &d.r);
    let (Qk, Sk, Rk) = (&d.Q.data.0, &d.S.data.0, &d.R.data.0);
    let (a, b, pm, pv) = (&a.data.0, &b.data.0, &P.data.0, &p.data.0);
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
        quu[i][i] += ridge;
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
    let mut out = Stage {
        K: SMatrix::zeros(),
        k: SVector::zeros(),
        P: SMatrix::zeros(),
        p: SVector::zeros(),
        decrement: 0.0,
    };
    let (l, dinv) = match ldl(&quu) {
        Some(f) => f,
        None => {
            let tr: f64 = (0..NU).map(|i| quu[i][i]).sum();
            let bump = 1e-12 * tr.abs().max(1e-300);
            for i in 0..NU {
                quu[i][i] += bump;
            }
            match ldl(&quu) {
                Some(f) => f,
                None => {
                    out.P = SMatrix::from_data(nalgebra::ArrayStorage(qxx));
                    out.p = SVector::from(qx);
                    return (out, false);
                }
            }
        }
    };
    // Y' = Qux' L'⁻¹ (column i less the earlier columns), Z' = Y' D⁻¹; y = L⁻¹ qu, z = D⁻¹ y.
    let mut yt = quxt;
    for i in 0..NU {
        for j in 0..i {
            let lij = l[j][i];
            for rr in 0..NX {
                yt[i][rr] -= lij * yt[j][rr];
            }
        }
    }
    let yv = forward(&l, &[qu])[0];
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
    let kf = backward(&l, &[zv])[0];
    // P = Qxx − Y'Z (column c: Qxx's less Y' times Z's column c), then mirrored; p = qx − Y'z.
    let mut pn = qxx;
    for c in 0..NX {
        for i in 0..NU {
            let zic = zt[i][c];
            for rr in 0..NX {
                pn[c][rr] -= yt[i][rr] * zic;
            }
        }
    }
    for c in 0..NX {
        for rr in c + 1..NX {
            pn[rr][c] = pn[c][rr];
        }
    }
    let mut pp = qx;
    for i in 0..NU {
        for rr in 0..NX {
            pp[rr] -= yt[i][rr] * zv[i];
        }
    }
    out.P = SMatrix::from_data(nalgebra::ArrayStorage(pn));
    out.p = SVector::from(pp);
    for c in 0..NX {
        for i in 0..NU {
            out.K[(i, c)] = -xt[i][c];
        }
    }
    for i in 0..NU {
        out.k[i] = -kf[i];
    }
    out.decrement = sum::<NU>(|i| yv[i] * zv[i]);
    (out, true)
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
        let (got, ok) = stage(&a, &b, &P, &p, &d, 0.0);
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
    }

    #[test]
    fn the_fixed_size_stage_equals_the_equations_to_1e_12() {
        for seed in 0..20 {
            check::<2, 1>(seed);
            check::<4, 2>(seed);
        }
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
        let (st, ok) = stage(&a, &b, &P, &q, &d, 0.0);
        assert!(!ok);
        assert_eq!(st.K, SMatrix::<f64, 1, 2>::zeros());
        // P = Q + A'PA = 5 I, p = q + A'p = 3 q.
        assert_eq!(st.P, SMatrix::<f64, 2, 2>::identity() * 5.0);
        assert_eq!(st.p, q * 3.0);
        // A ridge that makes it positive lets it factorise.
        assert!(stage(&a, &b, &P, &q, &d, 1.5).1);
    }
}
