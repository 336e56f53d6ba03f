//! The measures the thesis reports, computed from recorded trajectories: torque energy over
//! windows, sway statistics, the stabilogram diffusion function (SDF) with the Collins-De Luca
//! two-region fit, and per-joint motion shares.
//!
//! Every function takes plain slices sampled at a fixed interval `dt_s` and works in the
//! units it is given (SI from the run directory); the thesis's own numbers are in units it
//! does not state (erratum 12), so only orderings compare with them.

use serde::{Deserialize, Serialize};

/// `E_ab = Σ_{a ≤ t_k < b} u_k · ω_k` (thesis §4.7.2: the torque energy, with the applied
/// torque `u` in N·m and the joint's rate `ω` in rad/s; times `dt_s` it is the work in J).
/// `t_k = k · dt_s`. Non-finite samples are skipped.
pub fn energy(u: &[f64], rate: &[f64], dt_s: f64, window_s: (f64, f64)) -> f64 {
    let (a, b) = window_s;
    u.iter()
        .zip(rate)
        .enumerate()
        .filter(|(k, _)| {
            let t = *k as f64 * dt_s;
            t >= a - 1e-9 && t < b - 1e-9
        })
        .map(|(_, (u, w))| u * w)
        .filter(|v| v.is_finite())
        .sum()
}

/// The median of `v` (sorted in place, `f64::total_cmp`'s order): the middle value, or the
/// mean of the two middle values when there are evenly many; `None` when `v` is empty. The one
/// definition every summary of stance uses (the fit's targets, the lab's figures, the
/// timeline's stage medians, the recordings' and peers' time steps).
pub fn median(v: &mut [f64]) -> Option<f64> {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(v[n / 2]),
        _ => Some(0.5 * (v[n / 2 - 1] + v[n / 2])),
    }
}

/// The `q`-quantile of `v` by nearest rank (sorted in place, `f64::total_cmp`'s order): the
/// smallest value with at least a share `q` of the values at or below it, `v[⌈q n⌉ − 1]`
/// (`q = 1` the maximum, `q ≤ 1/n` the minimum); `None` when `v` is empty. The one percentile
/// every summary of stance computes from samples (the histograms' own percentiles are
/// HdrHistogram's, over their buckets).
pub fn percentile(v: &mut [f64], q: f64) -> Option<f64> {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    (n > 0).then(|| v[((q * n as f64).ceil() as usize).clamp(1, n) - 1])
}

/// Sway statistics of one signal.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Sway {
    /// Root mean square about zero (upright).
    pub rms: f64,
    /// Standard deviation about the mean.
    pub sd: f64,
    /// Mean.
    pub mean: f64,
    /// Max minus min.
    pub range: f64,
}

/// Sway statistics of the finite samples of `x` (NaN if there are none).
pub fn sway(x: &[f64]) -> Sway {
    let v: Vec<f64> = x.iter().copied().filter(|v| v.is_finite()).collect();
    if v.is_empty() {
        return Sway {
            rms: f64::NAN,
            sd: f64::NAN,
            mean: f64::NAN,
            range: f64::NAN,
        };
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let rms = (v.iter().map(|x| x * x).sum::<f64>() / n).sqrt();
    let sd = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
    let (lo, hi) = v
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    Sway {
        rms,
        sd,
        mean,
        range: hi - lo,
    }
}

/// Stabilogram diffusion function `<Δx²(Δt)> = mean_t [x(t + Δt) - x(t)]²` (Collins & De
/// Luca 1993) for lags `Δt = j·dt_s`, `j = 0..=max_lag_s/dt_s` (capped at `len - 1`).
/// Returns `(Δt, <Δx²>)` pairs.
pub fn sdf(x: &[f64], dt_s: f64, max_lag_s: f64) -> Vec<(f64, f64)> {
    let n = x.len();
    if n < 2 {
        return vec![(0.0, 0.0)];
    }
    let max_j = ((max_lag_s / dt_s).round() as usize).min(n - 1);
    if x.iter().all(|v| v.is_finite()) {
        // Every sample finite: four partial sums the compiler can keep in vector registers
        // (the SDF is the cost of a fit's every evaluation).
        return (0..=max_j)
            .map(|j| {
                let (a, b) = (&x[j..], &x[..n - j]);
                let mut acc = [0.0f64; 4];
                let mut ca = a.chunks_exact(4);
                let mut cb = b.chunks_exact(4);
                for (p, q) in (&mut ca).zip(&mut cb) {
                    for l in 0..4 {
                        let d = p[l] - q[l];
                        acc[l] += d * d;
                    }
                }
                let tail: f64 = ca
                    .remainder()
                    .iter()
                    .zip(cb.remainder())
                    .map(|(p, q)| (p - q) * (p - q))
                    .sum();
                let s = (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail;
                (j as f64 * dt_s, s / (n - j) as f64)
            })
            .collect();
    }
    (0..=max_j)
        .map(|j| {
            let (mut s, mut c) = (0.0, 0usize);
            for i in 0..n - j {
                let d = x[i + j] - x[i];
                if d.is_finite() {
                    s += d * d;
                    c += 1;
                }
            }
            (j as f64 * dt_s, if c > 0 { s / c as f64 } else { f64::NAN })
        })
        .collect()
}

/// A number read back from JSON where serde_json wrote NaN, as it does, as `null`: the
/// measures of a signal without a critical point, say, round-trip through a saved table.
pub fn nan_or_number<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// The Collins-De Luca two-region description of an SDF.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SdfFit {
    /// Short-term diffusion coefficient `D_s` (units of x² per s): half the slope of the
    /// linear fit of `<Δx²>` against `Δt` over the short region (for one coordinate,
    /// `<Δx²> = 2 D Δt`).
    #[serde(deserialize_with = "nan_or_number")]
    pub d_short: f64,
    /// Long-term diffusion coefficient `D_l`, the same over the long region.
    #[serde(deserialize_with = "nan_or_number")]
    pub d_long: f64,
    /// Short-term scaling exponent `H_s`: half the slope of `log <Δx²>` against `log Δt`
    /// over the short region (0.5 for a random walk; > 0.5 persistent).
    #[serde(deserialize_with = "nan_or_number")]
    pub h_short: f64,
    /// Long-term scaling exponent `H_l` (< 0.5: anti-persistent).
    #[serde(deserialize_with = "nan_or_number")]
    pub h_long: f64,
    /// Critical time interval `Δt_c`, s: where the two lines meet (see the fit used).
    #[serde(deserialize_with = "nan_or_number")]
    pub critical_dt_s: f64,
    /// `<Δx²>` at the critical point (`x_c²`).
    #[serde(deserialize_with = "nan_or_number")]
    pub critical_msd: f64,
}

impl SdfFit {
    /// From the lin-lin slopes `(short, long)` of `<Δx²>` against `Δt` (twice the diffusion
    /// coefficients) and the log-log slopes (twice the exponents), and the critical point.
    fn of_slopes(lin: (f64, f64), log: (f64, f64), critical_dt_s: f64, critical_msd: f64) -> Self {
        SdfFit {
            d_short: lin.0 / 2.0,
            d_long: lin.1 / 2.0,
            h_short: log.0 / 2.0,
            h_long: log.1 / 2.0,
            critical_dt_s,
            critical_msd,
        }
    }
}

/// The regions of the fixed-region fit (Collins & De Luca 1993, as the shared recordings'
/// reference measures): short `0 < Δt ≤ 1 s`, long `1 s ≤ Δt ≤ 10 s`.
pub const SHORT_REGION_S: (f64, f64) = (0.0, 1.0);
/// See [`SHORT_REGION_S`].
pub const LONG_REGION_S: (f64, f64) = (1.0, 10.0);
/// Where the breakpoint search of [`fit_sdf_breakpoint`] may put the critical point by
/// default, s: a search over every lag to 10 s puts it at long lags where the SDF is flat
/// and noisy (3.6-8.2 s on the COP of 13 of 17 steady thesis runs).
pub const BREAKPOINT_WINDOW_S: (f64, f64) = (0.2, 3.0);

/// Least squares `y = a + b x`: returns `(a, b, sum of squared residuals)`.
fn line(x: &[f64], y: &[f64]) -> (f64, f64, f64) {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let sxx: f64 = x.iter().map(|v| (v - mx).powi(2)).sum();
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let b = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    let a = my - b * mx;
    let r: f64 = x.iter().zip(y).map(|(u, v)| (v - a - b * u).powi(2)).sum();
    (a, b, r)
}

/// The points of an SDF the fits use: `Δt > 0`, `<Δx²> > 0` and finite.
fn usable(sdf: &[(f64, f64)]) -> Vec<(f64, f64)> {
    sdf.iter()
        .copied()
        .filter(|(t, m)| *t > 0.0 && *m > 0.0 && m.is_finite())
        .collect()
}

/// The fixed-region fit: over `short` (`lo < Δt ≤ hi`) and `long` (`lo ≤ Δt ≤ hi`), the
/// lin-lin slopes give `D_s`, `D_l`, the log-log slopes `H_s`, `H_l`; the critical point is
/// where the two lin-lin lines cross (NaN when they do not cross at a positive lag), and
/// `x_c²` the short line's value there. `None` when a region has fewer than 3 points.
pub fn fit_sdf_regions(sdf: &[(f64, f64)], short: (f64, f64), long: (f64, f64)) -> Option<SdfFit> {
    let pts = usable(sdf);
    let pick = |lo: f64, hi: f64, open_lo: bool| -> Vec<(f64, f64)> {
        pts.iter()
            .copied()
            .filter(|(t, _)| {
                (if open_lo {
                    *t > lo + 1e-12
                } else {
                    *t >= lo - 1e-12
                }) && *t <= hi + 1e-12
            })
            .collect()
    };
    let (s, l) = (pick(short.0, short.1, true), pick(long.0, long.1, false));
    if s.len() < 3 || l.len() < 3 {
        return None;
    }
    let cols = |p: &[(f64, f64)]| -> (Vec<f64>, Vec<f64>) { p.iter().copied().unzip() };
    let ((st, sm), (lt, lm)) = (cols(&s), cols(&l));
    let (a1, s1, _) = line(&st, &sm);
    let (a2, s2, _) = line(&lt, &lm);
    let ln = |v: &[f64]| -> Vec<f64> { v.iter().map(|x| x.ln()).collect() };
    let (_, b1, _) = line(&ln(&st), &ln(&sm));
    let (_, b2, _) = line(&ln(&lt), &ln(&lm));
    let cross = if (s1 - s2).abs() > 0.0 {
        (a2 - a1) / (s1 - s2)
    } else {
        f64::NAN
    };
    let critical_dt_s = if cross.is_finite() && cross > 0.0 {
        cross
    } else {
        f64::NAN
    };
    Some(SdfFit::of_slopes(
        (s1, s2),
        (b1, b2),
        critical_dt_s,
        a1 + s1 * critical_dt_s,
    ))
}

/// The breakpoint fit: the critical point is chosen among the sample lags inside `window_s`
/// (each side keeping at least `min_points` points) to minimise the total squared residual
/// of two log-log lines; `Δt_c` is where those lines meet if inside the window, else the
/// breakpoint lag. The diffusion coefficients are the linear fits on each side of it. `None`
/// with fewer than `2 min_points` points or no lag in the window.
pub fn fit_sdf_breakpoint(
    sdf: &[(f64, f64)],
    window_s: (f64, f64),
    min_points: usize,
) -> Option<SdfFit> {
    let pts = usable(sdf);
    let min_points = min_points.max(2);
    if pts.len() < 2 * min_points {
        return None;
    }
    let lx: Vec<f64> = pts.iter().map(|p| p.0.ln()).collect();
    let ly: Vec<f64> = pts.iter().map(|p| p.1.ln()).collect();
    let mut best: Option<(f64, usize)> = None;
    for c in min_points..=pts.len() - min_points {
        let t = pts[c].0;
        if t < window_s.0 - 1e-12 || t > window_s.1 + 1e-12 {
            continue;
        }
        let (_, _, r1) = line(&lx[..c], &ly[..c]);
        let (_, _, r2) = line(&lx[c..], &ly[c..]);
        if best.is_none_or(|(r, _)| r1 + r2 < r) {
            best = Some((r1 + r2, c));
        }
    }
    let (_, c) = best?;
    let (a1, b1, _) = line(&lx[..c], &ly[..c]);
    let (a2, b2, _) = line(&lx[c..], &ly[c..]);
    let t: Vec<f64> = pts.iter().map(|p| p.0).collect();
    let m: Vec<f64> = pts.iter().map(|p| p.1).collect();
    let (_, s1, _) = line(&t[..c], &m[..c]);
    let (_, s2, _) = line(&t[c..], &m[c..]);
    // Where the two log-log lines meet, if inside the window; else the breakpoint lag.
    let meet = if (b1 - b2).abs() > 1e-12 {
        ((a2 - a1) / (b1 - b2)).exp()
    } else {
        f64::NAN
    };
    let critical_dt_s = if meet.is_finite() && meet >= window_s.0 && meet <= window_s.1 {
        meet
    } else {
        t[c]
    };
    Some(SdfFit::of_slopes(
        (s1, s2),
        (b1, b2),
        critical_dt_s,
        (a1 + b1 * critical_dt_s.ln()).exp(),
    ))
}

/// Mean velocity `mean |Δx| / Δt` of `x` sampled at `dt_s`, computed at `rate_hz` when that
/// is an integer fraction (≥ 2) of the sampling rate: the signal is averaged over blocks of
/// that many samples (a boxcar low-pass) and decimated first, since the mean velocity of
/// noisy sway grows with the rate it is sampled at. Otherwise at the signal's own rate.
/// Returns `(velocity, the rate it was computed at in Hz)`.
pub fn mean_velocity(x: &[f64], dt_s: f64, rate_hz: Option<f64>) -> (f64, f64) {
    let own = 1.0 / dt_s;
    let factor = rate_hz
        .map(|r| own / r)
        .filter(|f| *f >= 2.0 - 1e-9 && (f - f.round()).abs() < 1e-6)
        .map_or(1, |f| f.round() as usize);
    let blocks: Vec<f64> = if factor > 1 {
        x.chunks_exact(factor)
            .map(|c| c.iter().sum::<f64>() / factor as f64)
            .collect()
    } else {
        x.to_vec()
    };
    let step = dt_s * factor as f64;
    let d: Vec<f64> = blocks
        .windows(2)
        .map(|w| (w[1] - w[0]).abs())
        .filter(|v| v.is_finite())
        .collect();
    let v = if d.is_empty() {
        f64::NAN
    } else {
        d.iter().sum::<f64>() / d.len() as f64 / step
    };
    (v, 1.0 / step)
}

/// The spontaneous-sway measures of one COP (or COM) coordinate, in mm as the posturography
/// literature reports them: RMS about the mean, mean velocity, and the SDF's fixed-region fit
/// (the default, [`SHORT_REGION_S`] / [`LONG_REGION_S`]) beside the breakpoint fit in
/// [`BREAKPOINT_WINDOW_S`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SwayMeasures {
    /// Samples used.
    pub samples: usize,
    /// Sampling rate of the signal, Hz.
    #[serde(deserialize_with = "nan_or_number")]
    pub rate_hz: f64,
    /// RMS about the mean, mm.
    #[serde(deserialize_with = "nan_or_number")]
    pub rms_mm: f64,
    /// Mean velocity, mm/s, at `velocity_rate_hz`.
    #[serde(deserialize_with = "nan_or_number")]
    pub mean_velocity_mm_s: f64,
    /// The rate the mean velocity was computed at, Hz.
    #[serde(deserialize_with = "nan_or_number")]
    pub velocity_rate_hz: f64,
    /// Fixed-region `D_s`, mm²/s.
    #[serde(deserialize_with = "nan_or_number")]
    pub d_short_mm2_s: f64,
    /// Fixed-region `D_l`, mm²/s.
    #[serde(deserialize_with = "nan_or_number")]
    pub d_long_mm2_s: f64,
    /// Fixed-region `H_s`.
    #[serde(deserialize_with = "nan_or_number")]
    pub h_short: f64,
    /// Fixed-region `H_l`.
    #[serde(deserialize_with = "nan_or_number")]
    pub h_long: f64,
    /// Fixed-region `Δt_c` (the lin-lin lines' crossing), s.
    #[serde(deserialize_with = "nan_or_number")]
    pub critical_dt_s: f64,
    /// `x_c²` at the fixed-region critical point, mm².
    #[serde(deserialize_with = "nan_or_number")]
    pub critical_msd_mm2: f64,
    /// The breakpoint fit (in mm², mm²/s) in [`BREAKPOINT_WINDOW_S`], if it has points.
    pub breakpoint: Option<SdfFit>,
}

/// [`SwayMeasures`] of `x_m` (metres) sampled at `dt_s`, the mean velocity at
/// `velocity_rate_hz` (see [`mean_velocity`]). The SDF runs to 10 s of lag.
pub fn sway_measures(x_m: &[f64], dt_s: f64, velocity_rate_hz: Option<f64>) -> SwayMeasures {
    measures(x_m, dt_s, velocity_rate_hz, true)
}

/// [`sway_measures`] without the breakpoint search (`breakpoint: None`): what a fit's every
/// evaluation needs, at about two thirds of the cost.
pub fn sway_measures_fixed_regions(
    x_m: &[f64],
    dt_s: f64,
    velocity_rate_hz: Option<f64>,
) -> SwayMeasures {
    measures(x_m, dt_s, velocity_rate_hz, false)
}

fn measures(
    x_m: &[f64],
    dt_s: f64,
    velocity_rate_hz: Option<f64>,
    breakpoint: bool,
) -> SwayMeasures {
    let mm: Vec<f64> = x_m.iter().map(|v| v * 1000.0).collect();
    let s = sway(&mm);
    let (v, vr) = mean_velocity(&mm, dt_s, velocity_rate_hz);
    let pts = sdf(&mm, dt_s, LONG_REGION_S.1);
    let f = fit_sdf_regions(&pts, SHORT_REGION_S, LONG_REGION_S);
    let nan = f64::NAN;
    SwayMeasures {
        samples: mm.len(),
        rate_hz: 1.0 / dt_s,
        rms_mm: s.sd,
        mean_velocity_mm_s: v,
        velocity_rate_hz: vr,
        d_short_mm2_s: f.map_or(nan, |f| f.d_short),
        d_long_mm2_s: f.map_or(nan, |f| f.d_long),
        h_short: f.map_or(nan, |f| f.h_short),
        h_long: f.map_or(nan, |f| f.h_long),
        critical_dt_s: f.map_or(nan, |f| f.critical_dt_s),
        critical_msd_mm2: f.map_or(nan, |f| f.critical_msd),
        breakpoint: if breakpoint {
            fit_sdf_breakpoint(&pts, BREAKPOINT_WINDOW_S, 3)
        } else {
            None
        },
    }
}

/// Share of the motion at joint `a` against joint `b`: `rms(a) / (rms(a) + rms(b))` of the
/// deviations from each joint's own mean (0.5: equal; > 0.5: `a` moves more).
pub fn motion_share(a: &[f64], b: &[f64]) -> f64 {
    let (sa, sb) = (sway(a).sd, sway(b).sd);
    sa / (sa + sb)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_percentile_is_the_nearest_rank() {
        let mut v: Vec<f64> = (1..=100).rev().map(f64::from).collect();
        assert_eq!(percentile(&mut v, 0.99), Some(99.0));
        assert_eq!(percentile(&mut v, 0.5), Some(50.0));
        assert_eq!(percentile(&mut v, 1.0), Some(100.0));
        assert_eq!(percentile(&mut v, 0.0), Some(1.0));
        assert_eq!(percentile(&mut v, 0.001), Some(1.0));
        let mut three = [3.0, 1.0, 2.0];
        // ⌈0.5 · 3⌉ = 2: the second smallest; ⌈0.34 · 3⌉ = 2 as well, ⌈0.33 · 3⌉ = 1.
        assert_eq!(percentile(&mut three, 0.5), Some(2.0));
        assert_eq!(percentile(&mut three, 0.34), Some(2.0));
        assert_eq!(percentile(&mut three, 0.33), Some(1.0));
        assert_eq!(percentile(&mut [], 0.5), None);
    }
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};

    #[test]
    fn the_median_is_the_middle_value_or_the_middle_pairs_mean() {
        assert_eq!(median(&mut []), None);
        assert_eq!(median(&mut [4.0]), Some(4.0));
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), Some(2.0));
        // Evenly many: the mean of the middle two (not the upper one, 3).
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), Some(2.5));
        // Unsorted with repeats and a negative zero; the slice is left sorted.
        let mut v = [0.5, -1.0, 0.5, -0.0, 7.0];
        assert_eq!(median(&mut v), Some(0.5));
        assert_eq!(v, [-1.0, -0.0, 0.5, 0.5, 7.0]);
    }

    #[test]
    fn energy_sums_over_the_window_only() {
        let u = [1.0, 2.0, 3.0, 4.0];
        let w = [1.0, 1.0, 2.0, 2.0];
        // t = 0, 0.5, 1.0, 1.5 with dt 0.5; window [0.5, 1.5): k = 1, 2.
        assert_eq!(energy(&u, &w, 0.5, (0.5, 1.5)), 2.0 + 6.0);
        assert_eq!(energy(&u, &w, 0.5, (0.0, 10.0)), 1.0 + 2.0 + 6.0 + 8.0);
    }

    #[test]
    fn sdf_of_a_line_is_the_squared_slope_times_lag_squared() {
        let x: Vec<f64> = (0..100).map(|k| 0.3 * k as f64).collect();
        for (t, m) in sdf(&x, 0.1, 2.0) {
            let want = (0.3 * t / 0.1).powi(2);
            assert!(
                (m - want).abs() <= 1e-9 * want.max(1.0),
                "{t}: {m} vs {want}"
            );
        }
    }

    /// A random walk with diffusion coefficient D: `x_{k+1} = x_k + sqrt(2 D dt) n_k`, so
    /// `<Δx²(Δt)> = 2 D Δt` exactly in expectation. With 10⁶ samples at 20 Hz (5·10⁴ s) and
    /// lags to 10 s, the SDF at 10 s has a relative standard error of about
    /// sqrt(4/3 · 10 / 5·10⁴) ≈ 1.6 %, and a slope fitted over part of the lags a few times
    /// that; the tolerances are 6 % on D and 0.03 on H.
    #[test]
    fn the_fit_recovers_the_diffusion_coefficient_and_exponent_of_brownian_motion() {
        let (d, dt) = (0.37f64, 0.05f64);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut x = vec![0.0f64; 1_000_000];
        for k in 1..x.len() {
            let n: f64 = StandardNormal.sample(&mut rng);
            x[k] = x[k - 1] + (2.0 * d * dt).sqrt() * n;
        }
        let pts = sdf(&x, dt, 10.0);
        let f = fit_sdf_breakpoint(&pts, (0.0, f64::INFINITY), 5).unwrap();
        eprintln!("{f:?}");
        for (name, v) in [("D_s", f.d_short), ("D_l", f.d_long)] {
            assert!((v - d).abs() <= 0.06 * d, "{name} = {v}, D = {d}");
        }
        for (name, v) in [("H_s", f.h_short), ("H_l", f.h_long)] {
            assert!((v - 0.5).abs() <= 0.03, "{name} = {v}");
        }
    }

    /// An Ornstein-Uhlenbeck process (a random walk pulled back to zero, time constant
    /// τ = 1 s) diffuses like Brownian motion for Δt ≪ τ and saturates at 2σ² for Δt ≫ τ:
    /// the fit finds H_s near 0.5 (below it: the short region bends towards saturation),
    /// H_l well below 0.5 and a critical point near τ.
    #[test]
    fn a_mean_reverting_walk_is_anti_persistent_over_long_intervals() {
        let (d, dt, tau) = (0.5f64, 0.01f64, 1.0f64);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut x = vec![0.0f64; 400_000];
        let a = (-dt / tau).exp();
        let sd = (d * tau * (1.0 - a * a)).sqrt();
        for k in 1..x.len() {
            let n: f64 = StandardNormal.sample(&mut rng);
            x[k] = a * x[k - 1] + sd * n;
        }
        let pts: Vec<(f64, f64)> = sdf(&x, dt, 10.0).into_iter().step_by(5).collect();
        let f = fit_sdf_breakpoint(&pts, (0.0, f64::INFINITY), 5).unwrap();
        eprintln!("{f:?}");
        assert!((0.35..0.55).contains(&f.h_short), "H_s = {}", f.h_short);
        assert!(f.h_long < 0.2, "H_l = {}", f.h_long);
        assert!(
            (0.2..5.0).contains(&f.critical_dt_s),
            "Δt_c = {}",
            f.critical_dt_s
        );
        assert!(f.d_long < 0.2 * f.d_short, "{f:?}");
    }

    /// Closed form: an SDF that is `2 D1 Δt` to 1 s and `2 D1 + 2 D2 (Δt - 1)` after it. The
    /// fixed-region fit recovers D_s = D1, D_l = D2, the lines cross at Δt_c = 1 s with
    /// `x_c² = 2 D1`, and H_s = 0.5 (a line through the origin) to rounding.
    #[test]
    fn the_fixed_region_fit_recovers_a_piecewise_linear_sdf() {
        let (d1, d2) = (6.5f64, 0.4f64);
        let pts: Vec<(f64, f64)> = (0..=1000)
            .map(|j| {
                let t = j as f64 * 0.01;
                let m = if t <= 1.0 {
                    2.0 * d1 * t
                } else {
                    2.0 * d1 + 2.0 * d2 * (t - 1.0)
                };
                (t, m)
            })
            .collect();
        let f = fit_sdf_regions(&pts, SHORT_REGION_S, LONG_REGION_S).unwrap();
        assert!((f.d_short - d1).abs() < 1e-12 * d1, "{f:?}");
        assert!((f.d_long - d2).abs() < 1e-12 * d1, "{f:?}");
        assert!((f.h_short - 0.5).abs() < 1e-12, "{f:?}");
        assert!((f.critical_dt_s - 1.0).abs() < 1e-9, "{f:?}");
        assert!((f.critical_msd - 2.0 * d1).abs() < 1e-9, "{f:?}");
        // The long region's log-log slope of a + b t over [1, 10]: by hand, ln of the ends.
        assert!(f.h_long > 0.0 && f.h_long < 0.5, "{f:?}");
        // Too few points in a region: no fit.
        assert!(fit_sdf_regions(&pts[..50], SHORT_REGION_S, LONG_REGION_S).is_none());
    }

    /// The breakpoint search stays in its window: the same piecewise SDF with a window that
    /// excludes 1 s puts the critical point at the window's edge region, not at 1 s.
    #[test]
    fn the_breakpoint_search_keeps_to_its_window() {
        let pts: Vec<(f64, f64)> = (1..=1000)
            .map(|j| {
                let t = j as f64 * 0.01;
                (t, if t <= 1.0 { t } else { 1.0 + 0.01 * (t - 1.0) })
            })
            .collect();
        let free = fit_sdf_breakpoint(&pts, (0.0, f64::INFINITY), 3).unwrap();
        assert!((free.critical_dt_s - 1.0).abs() < 0.1, "{free:?}");
        let kept = fit_sdf_breakpoint(&pts, (2.0, 3.0), 3).unwrap();
        assert!((2.0..=3.0).contains(&kept.critical_dt_s), "{kept:?}");
    }

    /// A ramp has the same mean velocity at every rate; white noise's grows with the rate
    /// (block averaging by 10 divides its step variance: from sqrt(2)σ/δ per step, mean
    /// |Δ| = 2σ/sqrt(π), to 2(σ/sqrt(10))/sqrt(π) per 10δ, i.e. 1/sqrt(10)/10 of it).
    #[test]
    fn mean_velocity_is_computed_at_the_rate_asked() {
        let ramp: Vec<f64> = (0..10_000).map(|k| 0.003 * k as f64 * 0.001).collect();
        let (v1, r1) = mean_velocity(&ramp, 0.001, None);
        let (v2, r2) = mean_velocity(&ramp, 0.001, Some(100.0));
        assert_eq!((r1, r2), (1000.0, 100.0));
        assert!(
            (v1 - 0.003).abs() < 1e-12 && (v2 - 0.003).abs() < 1e-12,
            "{v1} {v2}"
        );
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let w: Vec<f64> = (0..1_000_000)
            .map(|_| StandardNormal.sample(&mut rng))
            .collect();
        let (fast, _) = mean_velocity(&w, 0.001, None);
        let (slow, _) = mean_velocity(&w, 0.001, Some(100.0));
        let want = 1.0 / 10f64.sqrt() / 10.0;
        assert!(
            (slow / fast - want).abs() < 0.01 * want,
            "{} vs {want}",
            slow / fast
        );
        // Not an integer fraction of the rate: measured at the signal's own rate.
        assert_eq!(mean_velocity(&ramp, 0.001, Some(300.0)).1, 1000.0);
    }

    #[test]
    fn motion_share_compares_deviations() {
        let a: Vec<f64> = (0..100).map(|k| 2.0 * (k as f64 * 0.1).sin()).collect();
        let b: Vec<f64> = (0..100).map(|k| 1.0 + (k as f64 * 0.1).sin()).collect();
        let s = motion_share(&a, &b);
        assert!((s - 2.0 / 3.0).abs() < 1e-12, "{s}");
    }
}
