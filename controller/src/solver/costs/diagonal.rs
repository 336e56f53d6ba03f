//! The per-coordinate kernels of the gathered squares and fourth powers of single states or
//! inputs: cost, gradient, Hessian, curvature ratio and the line-search polynomial's
//! coefficients, straight-line code over the coordinates.

use nalgebra::{SMatrix, SVector};

/// `Σ_i w2_i v_i² + w4_i v_i⁴`.
#[inline(always)]
pub(super) fn diagonal_cost<const D: usize>(
    w2: &[f64; D],
    w4: &[f64; D],
    v: &SVector<f64, D>,
) -> f64 {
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
pub(super) fn diagonal_derivatives<const D: usize>(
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
pub(super) fn curvature_ratio(v: f64, vp: f64, p: u32) -> f64 {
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
pub(super) fn diagonal_curvature_ratio<const D: usize>(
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
pub(super) fn lower(c: f64, r: f64) -> f64 {
    if r < c || r.is_nan() { r } else { c }
}

/// The gradient of [`diagonal_cost`] (also [`diagonal_derivatives`]'s).
#[inline(always)]
pub(super) fn diagonal_gradient<const D: usize>(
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
pub(super) fn diagonal_polynomial<const D: usize>(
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
