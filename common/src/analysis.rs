//! The measures the thesis reports, computed from recorded trajectories: torque energy over
//! windows, sway statistics, the stabilogram diffusion function (SDF) with the Collins-De Luca
//! two-region fit, and per-joint motion shares.
//!
//! Every function takes plain slices sampled at a fixed interval `dt_s` and works in the
//! units it is given (SI from the run directory); the thesis's own numbers are in units it
//! does not state (erratum 12), so only orderings compare with them.

use serde::Serialize;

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

/// The Collins-De Luca two-region description of an SDF.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SdfFit {
    /// Short-term diffusion coefficient `D_s` (units of x² per s): half the slope of the
    /// linear fit of `<Δx²>` against `Δt` below the critical point (for one coordinate,
    /// `<Δx²> = 2 D Δt`).
    pub d_short: f64,
    /// Long-term diffusion coefficient `D_l`, the same above the critical point.
    pub d_long: f64,
    /// Short-term scaling exponent `H_s`: half the slope of `log <Δx²>` against `log Δt`
    /// below the critical point (0.5 for a random walk; > 0.5 persistent).
    pub h_short: f64,
    /// Long-term scaling exponent `H_l` (< 0.5: anti-persistent).
    pub h_long: f64,
    /// Critical time interval `Δt_c`, s: where the two log-log lines meet, i.e. the
    /// breakpoint of the best two-line fit in log-log coordinates.
    pub critical_dt_s: f64,
    /// `<Δx²>` at the critical point.
    pub critical_msd: f64,
}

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

/// Fits the two regions of an SDF (points with `Δt > 0` and `<Δx²> > 0`). The breakpoint
/// is chosen among the sample lags, each region keeping at least `min_points` points, to
/// minimise the total squared residual of the two log-log lines; the diffusion coefficients
/// are then the linear fits on each side of it. `None` with fewer than `2 min_points` points.
pub fn fit_sdf(sdf: &[(f64, f64)], min_points: usize) -> Option<SdfFit> {
    let pts: Vec<(f64, f64)> = sdf
        .iter()
        .copied()
        .filter(|(t, m)| *t > 0.0 && *m > 0.0 && m.is_finite())
        .collect();
    let min_points = min_points.max(2);
    if pts.len() < 2 * min_points {
        return None;
    }
    let lx: Vec<f64> = pts.iter().map(|p| p.0.ln()).collect();
    let ly: Vec<f64> = pts.iter().map(|p| p.1.ln()).collect();
    let mut best: Option<(f64, usize)> = None;
    for c in min_points..=pts.len() - min_points {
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
    // Where the two log-log lines meet, if inside the data; else the breakpoint lag.
    let meet = if (b1 - b2).abs() > 1e-12 {
        ((a2 - a1) / (b1 - b2)).exp()
    } else {
        f64::NAN
    };
    let critical_dt_s = if meet.is_finite() && meet >= t[0] && meet <= t[t.len() - 1] {
        meet
    } else {
        t[c]
    };
    Some(SdfFit {
        d_short: s1 / 2.0,
        d_long: s2 / 2.0,
        h_short: b1 / 2.0,
        h_long: b2 / 2.0,
        critical_dt_s,
        critical_msd: (a1 + b1 * critical_dt_s.ln()).exp(),
    })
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
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};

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
        let f = fit_sdf(&pts, 5).unwrap();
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
        let f = fit_sdf(&pts, 5).unwrap();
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

    #[test]
    fn motion_share_compares_deviations() {
        let a: Vec<f64> = (0..100).map(|k| 2.0 * (k as f64 * 0.1).sin()).collect();
        let b: Vec<f64> = (0..100).map(|k| 1.0 + (k as f64 * 0.1).sin()).collect();
        let s = motion_share(&a, &b);
        assert!((s - 2.0 / 3.0).abs() < 1e-12, "{s}");
    }
}
