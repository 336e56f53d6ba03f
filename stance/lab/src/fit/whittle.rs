//! `stance fit --method whittle`: the second fit method, for linear templates (lqg, lqr). The
//! same free parameters ([`PARAMS`]), fitted to the whole COP power spectrum instead of six
//! measures, with no simulation: the negative Whittle log-likelihood of the recording's
//! periodogram `I_j` under the closed loop's analytic spectrum `S_θ` ([`ClosedLoop`]),
//!
//! `ℓ(θ) = (1/κ) Σ_j [ln S_θ(ω_j) + I_j / S_θ(ω_j)]`, over the Fourier frequencies
//! `0 < ω_j ≤ 2π · `[`WHITTLE_MAX_HZ`]` · δ`,
//!
//! with `κ` the Hann taper's variance factor (1.94: fewer frequencies are independent with the
//! taper), so that `ℓ` rises by ½ at one standard error. The standard errors are those of its
//! Fisher information `F = (1/κ) Σ_j ∇ln S_j ∇ln S_jᵀ` (the expected Hessian of `ℓ`; the
//! gradients by central differences of step [`FD_STEP`] in the log parameters), in the log of
//! each parameter: `exp(±se)` is the factor of one standard error. `F⁻¹` also gives the
//! parameters' correlations.
//!
//! The identifiability of a fit is also seen directly: [`REFITS`] more fits from other starts
//! (each parameter's log start moved by ±1, the signs from a fixed design), and the spread of
//! their results. A parameter the data do not pin shows as a large standard error, a strong
//! correlation, and refits that end far apart at the same likelihood.

use super::params::start;
use super::{OTHER_STARTS, PARAMS, apply, natural, other_start, prepare};
use crate::spectrum::{ClosedLoop, periodogram};
use argmin::core::CostFunction;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use stance_common::Scenario;
use stance_loop::core::Failure;

/// The highest frequency the likelihood uses, Hz: the sway's power lies below 2 Hz; above 5 Hz
/// the recordings hold the force plate's noise and its filter, which no part of the model is.
pub const WHITTLE_MAX_HZ: f64 = 10.0;

/// The step of the central differences of `ln S` in the log parameters.
pub const FD_STEP: f64 = 1e-4;

/// Fits from other starts beside the first.
pub const REFITS: usize = 4;

/// Most likelihood evaluations per fit (each start).
pub const WHITTLE_EVALUATIONS: usize = 2500;

/// How much search a Whittle fit makes.
#[derive(Clone, Copy, Debug)]
pub struct WhittleOptions {
    /// Fits from other starts beside the first.
    pub refits: usize,
    /// Most likelihood evaluations per start.
    pub evaluations: usize,
}

impl Default for WhittleOptions {
    fn default() -> Self {
        WhittleOptions {
            refits: REFITS,
            evaluations: WHITTLE_EVALUATIONS,
        }
    }
}

/// What the identifiability of one fit shows.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Identifiability {
    /// Standard error of each parameter's natural log (Fisher); `None` where the information
    /// does not pin it (a singular direction) or it lies at a bound.
    pub se_log: Vec<Option<f64>>,
    /// Correlations of the parameters' logs (`F⁻¹` scaled), row-major, [`PARAMS`]² entries;
    /// `None` when `F` is singular; an entry `None` for a parameter at a bound.
    pub correlation: Option<Vec<Option<f64>>>,
    /// The parameters at a bound of their search.
    pub at_bound: Vec<bool>,
    /// The refits' values (natural), each with its `ℓ` above the best's.
    pub refits: Vec<(Vec<f64>, f64)>,
    /// Per parameter: the largest `|ln(refit / best)|` over the refits that reach the best
    /// likelihood within ½ (statistically the same fit).
    pub refit_spread_log: Vec<f64>,
    /// How many refits reached the best within ½.
    pub refits_at_best: usize,
    /// The design's starts ([`other_start`]) the refits began from, in order: the first ones
    /// at which the linearised loop has a spectrum (a start where it has none would leave its
    /// search on the likelihood's penalty, unmoved). Empty in tables made before 2026-12-24.
    #[serde(default)]
    pub other_starts: Vec<usize>,
}

/// A Whittle fit.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct WhittleFit {
    /// Fitted values, in [`PARAMS`] order (the best of all starts).
    pub values: Vec<f64>,
    /// `ℓ` at them.
    pub neg_log_likelihood: f64,
    /// Frequencies used.
    pub frequencies: usize,
    /// The taper's variance factor κ.
    pub kappa: f64,
    /// Likelihood evaluations, all starts.
    pub evaluations: usize,
    /// What pins the parameters.
    pub identifiability: Identifiability,
}

/// The Whittle problem of one recording.
struct Problem<'a> {
    template: &'a Scenario,
    /// The periodogram, m² per rad/sample.
    periodogram: Vec<f64>,
    n: usize,
    omega_max: f64,
    kappa: f64,
    evaluations: std::cell::Cell<usize>,
    /// Most evaluations per start.
    budget: usize,
}

impl<'a> Problem<'a> {
    /// The problem of `cop_m` under `template`, at most `budget` evaluations per start.
    fn new(template: &'a Scenario, cop_m: &[f64], budget: usize) -> Problem<'a> {
        let omega_max = 2.0 * std::f64::consts::PI * WHITTLE_MAX_HZ * template.dt_s;
        let (periodogram, kappa) = periodogram(cop_m, omega_max);
        Problem {
            template,
            periodogram,
            n: cop_m.len(),
            omega_max,
            kappa,
            evaluations: std::cell::Cell::new(0),
            budget,
        }
    }

    /// `ln S_j` at natural parameter values `p`; `None` where the loop has no finite spectrum
    /// or the template cannot be built (a DARE that does not converge).
    fn log_spectrum(&self, p: &[f64]) -> Option<Vec<f64>> {
        let s = apply(self.template, p);
        let cl = ClosedLoop::new(&s).ok()?;
        let psd = cl.psd_at_bins(self.n, self.omega_max)?;
        psd.iter().map(|v| (*v > 0.0).then(|| v.ln())).collect()
    }

    /// `ℓ` at log parameters `z` (clamped into the bounds, with a penalty outside).
    fn objective(&self, z: &[f64]) -> f64 {
        self.evaluations.set(self.evaluations.get() + 1);
        let (p, outside) = natural(z);
        let Some(ls) = self.log_spectrum(&p) else {
            return 1e12;
        };
        let l: f64 = ls
            .iter()
            .zip(&self.periodogram)
            .map(|(ls, i)| ls + i / ls.exp())
            .sum::<f64>()
            / self.kappa;
        l + 1e6 * outside
    }
}

impl CostFunction for &Problem<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, z: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        Ok(self.objective(z))
    }
}

/// Nelder-Mead from `z0` with restarts from its best, as the measures fit runs it (more
/// rounds, a tighter tolerance: an evaluation costs milliseconds).
fn minimise(problem: &Problem<'_>, z0: Vec<f64>) -> Result<(Vec<f64>, f64), Failure> {
    let first = problem.evaluations.get();
    super::restarted_nelder_mead(
        problem,
        z0,
        &super::Restarts {
            rounds: 6,
            sd_tolerance: 1e-6,
            enough: &|gain, _| gain < 1e-3,
        },
        &|| {
            problem
                .budget
                .saturating_sub(problem.evaluations.get() - first)
        },
    )
}

/// Fits the template's parameters to `cop_m` (sampled every `template.dt_s`) by the Whittle
/// likelihood, from the template's start and `opts.refits` others; the template must be
/// linear (lqg or lqr).
pub fn fit_spectrum(
    template: &Scenario,
    cop_m: &[f64],
    opts: &WhittleOptions,
) -> Result<WhittleFit, Failure> {
    ClosedLoop::new(template)?;
    let problem = Problem::new(template, cop_m, opts.evaluations);
    let z0: Vec<f64> = start(template).iter().map(|v| v.ln()).collect();
    let mut runs = vec![minimise(&problem, z0.clone())?];
    let starts = refit_starts(&problem, &z0, opts.refits);
    for r in &starts {
        runs.push(minimise(&problem, other_start(&z0, *r))?);
    }
    // The best of all starts is the fit (the first on a tie), the others its refits.
    let ib = (0..runs.len())
        .min_by(|a, b| runs[*a].1.total_cmp(&runs[*b].1))
        .expect("at least one start");
    let (zb, lb) = runs.remove(ib);
    let (values, _) = natural(&zb);
    let identifiability = identify(&problem, &values, lb, &runs, starts);
    Ok(WhittleFit {
        values,
        neg_log_likelihood: lb,
        frequencies: problem.periodogram.len(),
        kappa: problem.kappa,
        evaluations: problem.evaluations.get(),
        identifiability,
    })
}

/// The Fisher information at `values` and what the refits `runs` (log values, `ℓ`) from the
/// design's `other_starts` show.
fn identify(
    problem: &Problem<'_>,
    values: &[f64],
    best: f64,
    runs: &[(Vec<f64>, f64)],
    other_starts: Vec<usize>,
) -> Identifiability {
    let k = PARAMS.len();
    let z: Vec<f64> = values.iter().map(|v| v.ln()).collect();
    let at_bound: Vec<bool> = PARAMS
        .iter()
        .zip(&z)
        .map(|(p, z)| (z - p.lo.ln()).abs() < 1e-3 || (p.hi.ln() - z).abs() < 1e-3)
        .collect();
    // ∇ ln S_j by central differences in each log parameter (inside the bounds).
    let grads: Option<Vec<Vec<f64>>> = (0..k)
        .map(|i| {
            let mut up = z.clone();
            let mut dn = z.clone();
            up[i] += FD_STEP;
            dn[i] -= FD_STEP;
            let (pu, _) = natural(&up);
            let (pd, _) = natural(&dn);
            let (su, sd) = (problem.log_spectrum(&pu)?, problem.log_spectrum(&pd)?);
            let h = up[i].min(PARAMS[i].hi.ln()) - dn[i].max(PARAMS[i].lo.ln());
            Some(su.iter().zip(&sd).map(|(a, b)| (a - b) / h).collect())
        })
        .collect();
    let (se_log, correlation) = match grads {
        Some(g) => fisher(&g, problem.kappa, &at_bound),
        None => (vec![None; k], None),
    };
    let refits: Vec<(Vec<f64>, f64)> = runs
        .iter()
        .map(|(zr, l)| (natural(zr).0, l - best))
        .collect();
    let close: Vec<&(Vec<f64>, f64)> = refits.iter().filter(|(_, d)| *d <= 0.5).collect();
    let refit_spread_log = (0..k)
        .map(|i| {
            close
                .iter()
                .map(|(v, _)| (v[i] / values[i]).ln().abs())
                .fold(0.0, f64::max)
        })
        .collect();
    Identifiability {
        se_log,
        correlation,
        at_bound,
        refits_at_best: close.len(),
        refits,
        refit_spread_log,
        other_starts,
    }
}

/// The first `n` starts of [`other_start`]'s design from `z0` at which the linearised loop has
/// a spectrum (fewer when the design runs out).
fn refit_starts(problem: &Problem<'_>, z0: &[f64], n: usize) -> Vec<usize> {
    (0..OTHER_STARTS)
        .filter(|r| {
            let (p, _) = natural(&other_start(z0, *r));
            problem.log_spectrum(&p).is_some()
        })
        .take(n)
        .collect()
}

/// Standard errors and correlations from the gradients `g[i][j] = ∂ ln S_j / ∂ ln θ_i`: the
/// inverse of `F = (1/κ) Σ_j g_j g_jᵀ` over the parameters not at a bound. A direction the
/// information does not see (an eigenvalue below 1e-9 of the largest) leaves every parameter
/// in it without a standard error.
fn fisher(
    g: &[Vec<f64>],
    kappa: f64,
    at_bound: &[bool],
) -> (Vec<Option<f64>>, Option<Vec<Option<f64>>>) {
    let k = g.len();
    let free: Vec<usize> = (0..k).filter(|i| !at_bound[*i]).collect();
    let f = DMatrix::from_fn(free.len(), free.len(), |a, b| {
        g[free[a]]
            .iter()
            .zip(&g[free[b]])
            .map(|(x, y)| x * y)
            .sum::<f64>()
            / kappa
    });
    let eig = f.clone().symmetric_eigen();
    let top = eig.eigenvalues.iter().cloned().fold(0.0, f64::max);
    let unseen: Vec<bool> = (0..free.len())
        .map(|a| {
            eig.eigenvalues
                .iter()
                .enumerate()
                .any(|(e, v)| *v <= 1e-9 * top && eig.eigenvectors[(a, e)].abs() > 0.1)
        })
        .collect();
    if top <= 0.0 || unseen.iter().all(|u| *u) {
        return (vec![None; k], None);
    }
    let Some(cov) = f.try_inverse() else {
        return (vec![None; k], None);
    };
    let mut se = vec![None; k];
    for (a, &i) in free.iter().enumerate() {
        if !unseen[a] && cov[(a, a)] > 0.0 {
            se[i] = Some(cov[(a, a)].sqrt());
        }
    }
    let mut corr = vec![None; k * k];
    for (a, &i) in free.iter().enumerate() {
        for (b, &j) in free.iter().enumerate() {
            corr[i * k + j] = Some(cov[(a, b)] / (cov[(a, a)] * cov[(b, b)]).sqrt());
        }
    }
    (se, Some(corr))
}

/// `stance fit RECORDING --method whittle`: the Whittle fit, then its model simulated with
/// the measures fit's seeds (so that its measures sit beside the recording's as a measures
/// fit's do); writes `fitted.toml`, `fit.json` (the Whittle fit and its identifiability
/// under `"whittle"`) and `sdf-overlay.svg` into `req.out`.
pub fn fit(req: &super::FitRequest<'_>) -> Result<(super::FitResult, WhittleFit), Failure> {
    if req.start != 0 {
        return Err(Failure::usage(format!(
            "--start {}: the Whittle fit makes its own {REFITS} refits from other starts; --start is the measures fit's (expected 0 with --method whittle)",
            req.start
        )));
    }
    let t0 = std::time::Instant::now();
    let (template, rec) = prepare(req)?;
    let w = fit_spectrum(&template, &rec.cop_m, &WhittleOptions::default())?;
    let target = super::Target::of(&rec.cop_m, rec.dt_s);
    let seeds: Vec<u64> = (0..req.seeds.max(1) as u64)
        .map(|i| template.seed + i)
        .collect();
    let mut scenario = apply(&template, &w.values);
    scenario.name = format!("fitted-{}", rec.stem());
    let (model, per_seed) = super::model_target(&scenario, &seeds)?.ok_or_else(|| {
        Failure::runtime("stance fit --method whittle: the body falls at the fitted parameters")
    })?;
    let errors = super::Errors::between(&model, &target);
    let result = super::FitResult {
        outcome: super::FitOutcome {
            values: w.values.clone(),
            objective: errors.objective(),
            errors,
            recording: target,
            model,
            model_per_seed: per_seed,
            evaluations: w.evaluations,
            elapsed_s: t0.elapsed().as_secs_f64(),
            seeds,
        },
        scenario,
    };
    let extra = serde_json::to_value(&w).expect("plain data");
    super::write(req, &rec, &result, Some(extra))?;
    Ok((result, w))
}

/// Prints what pins a Whittle fit: each parameter's standard error (as a factor), the refits'
/// spread, the strongest correlations.
pub fn print(w: &WhittleFit) {
    let id = &w.identifiability;
    println!(
        "  Whittle: -log-likelihood {:.2} over {} frequencies (≤ {WHITTLE_MAX_HZ} Hz, κ = {:.2}), {} evaluations",
        w.neg_log_likelihood, w.frequencies, w.kappa, w.evaluations
    );
    println!(
        "  {:<24} {:>10} {:>10} {:>14}",
        "parameter", "value", "SE factor", "refit spread"
    );
    for (k, p) in PARAMS.iter().enumerate() {
        let se = match (id.at_bound[k], id.se_log[k]) {
            (true, _) => "at bound".to_string(),
            (false, Some(s)) => format!("×{:.3}", s.exp()),
            (false, None) => "not pinned".to_string(),
        };
        println!(
            "  {:<24} {:>10.4} {:>10} {:>14}",
            p.name,
            w.values[k],
            se,
            format!("×{:.3}", id.refit_spread_log[k].exp())
        );
    }
    println!(
        "  {} of {} refits from other starts reach the best likelihood within ½",
        id.refits_at_best,
        id.refits.len()
    );
    if let Some(c) = &id.correlation {
        let k = PARAMS.len();
        let mut pairs: Vec<(f64, usize, usize)> = (0..k)
            .flat_map(|i| (i + 1..k).map(move |j| (i, j)))
            .filter_map(|(i, j)| c[i * k + j].map(|r| (r, i, j)))
            .collect();
        pairs.sort_by(|a, b| b.0.abs().total_cmp(&a.0.abs()));
        for (r, i, j) in pairs.iter().take(3) {
            println!(
                "  correlation {} ~ {}: {r:+.3}",
                PARAMS[*i].name, PARAMS[*j].name
            );
        }
    }
}

/// `ℓ` of `cop_m` under `template` at natural values `p` (what the fit minimises).
pub fn neg_log_likelihood(template: &Scenario, cop_m: &[f64], p: &[f64]) -> f64 {
    Problem::new(template, cop_m, 0).objective(&p.iter().map(|v| v.ln()).collect::<Vec<_>>())
}

#[cfg(test)]
mod tests {
    use super::*;
    use stance_common::scenario::Dynamics;

    #[test]
    fn the_refits_start_only_where_the_loop_has_a_spectrum() {
        // quiet-standing's template: the design's start 3 (the disturbance's time constant,
        // stiffness and damping down by e, the other four up) leaves the linearised loop
        // without a spectrum, so its search would sit on the penalty; the refits take the next
        // start instead.
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../scenarios/quiet-standing.toml"
        );
        let template = Scenario::load(std::path::Path::new(path)).unwrap();
        let cop: Vec<f64> = (0..6000).map(|i| 1e-3 * (0.01 * i as f64).sin()).collect();
        let problem = Problem::new(&template, &cop, 10);
        let z0: Vec<f64> = start(&template).iter().map(|v| v.ln()).collect();
        let has_spectrum = |r: usize| {
            problem
                .log_spectrum(&natural(&other_start(&z0, r)).0)
                .is_some()
        };
        let starts = refit_starts(&problem, &z0, REFITS);
        assert_eq!(starts.len(), REFITS, "{starts:?}");
        assert!(!has_spectrum(3));
        assert!(!starts.contains(&3), "{starts:?}");
        let last = *starts.last().unwrap();
        for r in 0..=last {
            assert_eq!(
                starts.contains(&r),
                has_spectrum(r),
                "start {r}: {starts:?}"
            );
        }
        assert_eq!(
            problem.evaluations.get(),
            0,
            "choosing the starts is no evaluation"
        );
    }

    #[test]
    fn the_fit_recovers_the_parameters_of_a_simulated_record_within_its_standard_errors() {
        // A 300-s record of quiet-standing at known parameters (the linearised body, so the
        // closed form is the simulated loop's), fitted from the template's start: every
        // parameter with a standard error lies within 4 of them of the truth, and the fit's
        // likelihood is at least the truth's.
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../scenarios/quiet-standing.toml"
        );
        let mut template = Scenario::load(std::path::Path::new(path)).unwrap();
        template.plant.dynamics = Dynamics::Linear;
        template.duration_s = 300.0;
        let truth = [3.0, 1500.0, 2.0, 0.5, 60.0, 6e-4, 8000.0];
        let mut s = apply(&template, &truth);
        s.seed = 7;
        let mut cop = Vec::new();
        stance_loop::launcher::simulate::step::<4, 2>(&s, s.samples(), |st| {
            cop.push(st.tick.cop_m)
        })
        .unwrap();
        let fit = fit_spectrum(
            &template,
            &cop,
            &WhittleOptions {
                refits: 0,
                evaluations: 2500,
            },
        )
        .unwrap();
        let at_truth = neg_log_likelihood(&template, &cop, &truth);
        assert!(
            fit.neg_log_likelihood <= at_truth + 1e-6,
            "fit {} against the truth's {at_truth}",
            fit.neg_log_likelihood
        );
        let id = &fit.identifiability;
        // A 300-s record pins at least the disturbance's level and colour, the stiffness and
        // the activation (the damping and the slow drift may go unpinned or to a bound).
        for k in [0, 1, 2, 4] {
            assert!(
                id.se_log[k].is_some(),
                "{}: no standard error: {id:?}",
                PARAMS[k].name
            );
        }
        for (k, p) in PARAMS.iter().enumerate() {
            if let Some(se) = id.se_log[k] {
                let off = (fit.values[k] / truth[k]).ln();
                assert!(
                    off.abs() < 4.0 * se,
                    "{}: fitted {} against {} (ln ratio {off:.3}, SE {se:.3})",
                    p.name,
                    fit.values[k],
                    truth[k]
                );
            }
        }
    }
}
