//! The column-major array primitives of the fixed-size kernels (`m.data.0[c][r]` is entry
//! `(r, c)`): products, the transpose, `y = A x + B u`, the square-root-free Cholesky
//! `L D L'` and its triangular solves. Every loop has a compile-time trip count, so the
//! compiler unrolls it and drops the bounds checks the generic matrix products keep.

use nalgebra::{SMatrix, SVector};

/// A column-major `R × C` array.
pub(super) type Cm<const R: usize, const C: usize> = [[f64; R]; C];

/// `Σ_k f(k)` over `0..K` in two interleaved partial sums (the even and the odd `k`): the
/// dependent chain of additions is half as long as a running sum's.
#[inline(always)]
pub(super) fn sum<const K: usize>(f: impl Fn(usize) -> f64) -> f64 {
    // Each partial sum starts at its first term (not at 0.0 + it), as the AVX2 kernel does.
    match K {
        0 => return 0.0,
        1 => return f(0),
        _ => {}
    }
    let (mut even, mut odd) = (f(0), f(1));
    let mut k = 2;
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
/// form that vectorises over the rows), each sum in the order of `k` from its first term.
#[inline(always)]
pub(super) fn mul<const R: usize, const K: usize, const C: usize>(
    a: &Cm<R, K>,
    b: &Cm<K, C>,
) -> Cm<R, C> {
    let mut out = [[0.0; R]; C];
    for c in 0..C {
        for r in 0..R {
            out[c][r] = a[0][r] * b[c][0];
        }
        for k in 1..K {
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
pub(super) fn transpose<const R: usize, const C: usize>(a: &Cm<R, C>) -> Cm<C, R> {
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
///
/// For `N = 2` the second pivot is `det / m_00` and its reciprocal `m_00 / det`: the two
/// reciprocals are independent, where the recursion's second waits for the first (the
/// stage's dependent chain is the Riccati pass's; `kernels/avx2.rs` does the same).
#[inline(always)]
pub(super) fn ldl<const N: usize>(m: &Cm<N, N>) -> Option<(Cm<N, N>, [f64; N])> {
    let mut l = [[0.0; N]; N];
    let (mut d, mut dinv) = ([0.0; N], [0.0; N]);
    if N == 2 {
        let (a, b, c) = (m[0][0], m[0][1], m[1][1]);
        let det = a * c - b * b;
        if a <= 0.0 || !a.is_finite() || det <= 0.0 || !det.is_finite() {
            return None;
        }
        dinv[0] = 1.0 / a;
        l[0][1] = b * dinv[0];
        dinv[1] = a * (1.0 / det);
        return Some((l, dinv));
    }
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
pub(super) fn forward<const N: usize, const C: usize>(l: &Cm<N, N>, b: &Cm<N, C>) -> Cm<N, C> {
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
pub(super) fn backward<const N: usize, const C: usize>(l: &Cm<N, N>, b: &Cm<N, C>) -> Cm<N, C> {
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
