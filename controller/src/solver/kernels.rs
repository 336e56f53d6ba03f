//! The backward Riccati stage on fixed sizes, written out on nalgebra's column-major arrays
//! (`m.data.0[c][r]` is entry `(r, c)`): every loop has a compile-time trip count, so the
//! compiler unrolls it and drops the bounds checks that the generic matrix products keep, and
//! the symmetric products (`A'PA`, `P = Qxx − W'W`) are formed once per entry pair.
//!
//! One stage (`riccati` module docs): with `L L' = Quu` (Cholesky), `W = L⁻¹ Qux`,
//! `v = L⁻¹ qu`, the gains are `K = −L'⁻¹ W`, `k = −L'⁻¹ v`, and the value function
//! `P = Qxx − W'W`, `p = qx − W'v` (which is `Qxx + Qux'K`, `qx + Qux'k`).

use nalgebra::{SMatrix, SVector};

/// A column-major `R × C` array.
type Cm<const R: usize, const C: usize> = [[f64; R]; C];

/// `a b`.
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

/// `a' b`.
#[inline(always)]
fn tr_mul<const K: usize, const R: usize, const C: usize>(a: &Cm<K, R>, b: &Cm<K, C>) -> Cm<R, C> {
    let mut out = [[0.0; R]; C];
    for c in 0..C {
        for r in 0..R {
            let mut s = 0.0;
            for k in 0..K {
                s += a[r][k] * b[c][k];
            }
            out[c][r] = s;
        }
    }
    out
}

/// `a' v`.
#[inline(always)]
fn tr_mul_v<const K: usize, const R: usize>(a: &Cm<K, R>, v: &[f64; K]) -> [f64; R] {
    let mut out = [0.0; R];
    for r in 0..R {
        let mut s = 0.0;
        for k in 0..K {
            s += a[r][k] * v[k];
        }
        out[r] = s;
    }
    out
}

/// The lower Cholesky factor of a symmetric `N × N` matrix, `None` unless positive definite.
#[inline(always)]
fn cholesky<const N: usize>(m: &Cm<N, N>) -> Option<Cm<N, N>> {
    let mut l = [[0.0; N]; N];
    for j in 0..N {
        let mut d = m[j][j];
        for k in 0..j {
            d -= l[k][j] * l[k][j];
        }
        if d <= 0.0 || !d.is_finite() {
            return None;
        }
        let djj = d.sqrt();
        l[j][j] = djj;
        for i in j + 1..N {
            let mut s = m[j][i];
            for k in 0..j {
                s -= l[k][i] * l[k][j];
            }
            l[j][i] = s / djj;
        }
    }
    Some(l)
}

/// `L⁻¹ b` for lower-triangular `L` (each column of `b`).
#[inline(always)]
fn forward<const N: usize, const C: usize>(l: &Cm<N, N>, b: &Cm<N, C>) -> Cm<N, C> {
    let mut x = *b;
    for c in 0..C {
        for i in 0..N {
            let mut s = x[c][i];
            for k in 0..i {
                s -= l[k][i] * x[c][k];
            }
            x[c][i] = s / l[i][i];
        }
    }
    x
}

/// `L'⁻¹ b` for lower-triangular `L` (each column of `b`).
#[inline(always)]
fn backward<const N: usize, const C: usize>(l: &Cm<N, N>, b: &Cm<N, C>) -> Cm<N, C> {
    let mut x = *b;
    for c in 0..C {
        for i in (0..N).rev() {
            let mut s = x[c][i];
            for k in i + 1..N {
                s -= l[i][k] * x[c][k];
            }
            x[c][i] = s / l[i][i];
        }
    }
    x
}

/// One stage's cost derivatives: `q`, `r`, `Q`, `S`, `R`.
pub type Derivatives<'a, const NX: usize, const NU: usize> = (
    &'a SVector<f64, NX>,
    &'a SVector<f64, NU>,
    &'a SMatrix<f64, NX, NX>,
    &'a SMatrix<f64, NU, NX>,
    &'a SMatrix<f64, NU, NU>,
);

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
}

/// One backward Riccati stage from the next stage's `(P, p)` and this stage's derivatives.
/// When `Quu` is not positive definite (only possible without an `r u²` term) it is ridged by
/// `1e-12 |tr Quu|`; when that fails too the stage has no control (`K = 0`, `k = 0`,
/// `P = Qxx`, `p = qx`) and the flag is `false`.
#[inline]
pub fn stage<const NX: usize, const NU: usize>(
    a: &SMatrix<f64, NX, NX>,
    b: &SMatrix<f64, NX, NU>,
    P: &SMatrix<f64, NX, NX>,
    p: &SVector<f64, NX>,
    d: Derivatives<'_, NX, NU>,
    ridge: f64,
) -> (Stage<NX, NU>, bool) {
    let (q, r, Qk, Sk, Rk) = d;
    let (Qk, Sk, Rk) = (&Qk.data.0, &Sk.data.0, &Rk.data.0);
    let (a, b, pm) = (&a.data.0, &b.data.0, &P.data.0);
    let pa = mul(pm, a); // P A
    let pb = mul(pm, b); // P B
    let mut quu = tr_mul(b, &pb); // B'P B
    let mut qux = tr_mul(b, &pa); // B'P A
    let mut qxx = tr_mul(a, &pa); // A'P A
    let qu0 = tr_mul_v(b, &p.data.0[0]);
    let qx0 = tr_mul_v(a, &p.data.0[0]);
    let (mut qu, mut qx) = ([0.0; NU], [0.0; NX]);
    for i in 0..NU {
        qu[i] = r[i] + qu0[i];
        for j in 0..NU {
            quu[j][i] += Rk[j][i];
        }
        quu[i][i] += ridge;
        for j in 0..NX {
            qux[j][i] += Sk[j][i];
        }
    }
    for i in 0..NX {
        qx[i] = q[i] + qx0[i];
        for j in 0..NX {
            qxx[j][i] += Qk[j][i];
        }
    }
    let mut out = Stage {
        K: SMatrix::zeros(),
        k: SVector::zeros(),
        P: SMatrix::zeros(),
        p: SVector::zeros(),
    };
    let l = match cholesky(&quu) {
        Some(l) => l,
        None => {
            let tr: f64 = (0..NU).map(|i| quu[i][i]).sum();
            let bump = 1e-12 * tr.abs().max(1e-300);
            for i in 0..NU {
                quu[i][i] += bump;
            }
            match cholesky(&quu) {
                Some(l) => l,
                None => {
                    for c in 0..NX {
                        out.p[c] = qx[c];
                        for rr in 0..NX {
                            out.P[(rr, c)] = 0.5 * (qxx[c][rr] + qxx[rr][c]);
                        }
                    }
                    return (out, false);
                }
            }
        }
    };
    let w = forward(&l, &qux); // L⁻¹ Qux
    let v = forward(&l, &[qu])[0]; // L⁻¹ qu
    let kk = backward(&l, &w);
    let kf = backward(&l, &[v])[0];
    let wtv = tr_mul_v(&w, &v);
    for c in 0..NX {
        for i in 0..NU {
            out.K[(i, c)] = -kk[c][i];
        }
        out.p[c] = qx[c] - wtv[c];
        // P = Qxx − W'W, symmetric: the mean of Qxx's two halves, one W'W per pair.
        for rr in c..NX {
            let mut s = 0.0;
            for i in 0..NU {
                s += w[rr][i] * w[c][i];
            }
            let v = 0.5 * (qxx[c][rr] + qxx[rr][c]) - s;
            out.P[(rr, c)] = v;
            out.P[(c, rr)] = v;
        }
    }
    for i in 0..NU {
        out.k[i] = -kf[i];
    }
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
        d: Derivatives<'_, NX, NU>,
    ) -> Stage<NX, NU> {
        let (q, r, Q, S, R) = d;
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
        let d = (&q, &r, &Q, &S, &R);
        let (got, ok) = stage(&a, &b, &P, &p, d, 0.0);
        assert!(ok);
        let want = reference(&a, &b, &P, &p, d);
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
        let (st, ok) = stage(&a, &b, &P, &q, (&q, &r, &Q, &S, &R), 0.0);
        assert!(!ok);
        assert_eq!(st.K, SMatrix::<f64, 1, 2>::zeros());
        // P = Q + A'PA = 5 I, p = q + A'p = 3 q.
        assert_eq!(st.P, SMatrix::<f64, 2, 2>::identity() * 5.0);
        assert_eq!(st.p, q * 3.0);
        // A ridge that makes it positive lets it factorise.
        assert!(stage(&a, &b, &P, &q, (&q, &r, &Q, &S, &R), 1.5).1);
    }
}
