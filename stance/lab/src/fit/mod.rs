//! `stance fit RECORDING`: the free parameters of a template scenario fitted so that the
//! model's steady sway matches a recording's.
//!
//! The parameters (each searched in log space within its bounds):
//! * `external_torque_std_nm`: the external disturbance on the ankle coordinate (the hip's
//!   keeps the template's ratio to it): sets the amplitude (RMS, D_s);
//! * `external_tau_ms`: its time constant: the disturbance's colour, so the long-term SDF
//!   (H_l, the plateau);
//! * `input_weight_scale`: a factor on the controller's input weights against its state
//!   weights, i.e. how stiff the feedback is: the closed loop's bandwidth, so the critical
//!   time and the ratio of velocity to RMS. The overall scale of the cost is not identifiable
//!   (a policy does not change when the whole cost is multiplied), nor, from one COP
//!   coordinate, the split between the state weights: those keep the template's values;
//! * `rate_weight_scale`: a factor on the state weights of the joint rates against those of
//!   the angles: the feedback's damping, so whether the SDF overshoots (a lightly damped
//!   sway shows a peak of `<Δx²>` at half its period);
//! * `activation_ms`: the muscle activation time constant: how smooth the COP is at short
//!   lags (H_s, mean velocity);
//! * `sensory_drift_std_rad`, `sensory_drift_tau_ms`: a slow drift of the sensed ankle angle
//!   (the hip's keeps the template's ratio), which the feedback follows: the body sways about a
//!   wandering reference (the "rambling" of Zatsiorsky & Duarte 1999), a second, slow
//!   time scale beside the fast sway the external disturbance drives. With one disturbance
//!   alone the fits could not bend the SDF early (Δt_c 0.5-0.8 s) and still keep its slow
//!   rise (H_l 0.2-0.25): four of the twelve trials failed on Δt_c. Unless the template has
//!   a drift of its own, the fitted drift is the smooth, second-order one
//!   (`sensory_drift_order = 2`): a first-order drift's increments are white, which at the
//!   amplitude of a drifting trial (BDS00028) adds fast COP motion the recording lacks.
//!
//! Fixed at the template's values: white motor noise and white sensory noise. From the COP
//! alone both are confounded with the disturbances (they add fast COP motion through the
//! feedback), and fits that searched them found the objective flat in both (a change by a
//! factor 1.5 moved it by < 10⁻³), so searching them spent evaluations on nothing.
//!
//! Parameters and how they set a scenario: [`params`]; the objective: [`objective`].
//!
//! The objective compares the measures of `analysis::sway_measures` and the SDF curve, each
//! error divided by its tolerance (RMS, mean velocity, D_s: ln 1.25; H_s: 0.08; H_l: 0.1;
//! Δt_c: ln 1.5; the SDF: the RMS of the log ratio over 30 log-spaced lags from 0.05 to 10 s,
//! over ln 1.25), so a value ≤ 1 per term is within tolerance. Every evaluation simulates the
//! same seeds (common random numbers: the objective is a deterministic function of the
//! parameters), the seeds in parallel, with `stance simulate`'s step code. Derivative-free:
//! argmin's Nelder-Mead.

mod objective;
mod params;
pub mod whittle;

pub use objective::{Errors, Target, curve_lags, model_target, simulate_cop, target_of};
pub use params::{OTHER_STARTS, PARAMS, apply, other_start};

use super::plots;
use super::recording::{self, Recording};
use argmin::core::{CostFunction, Executor, State};
use argmin::solver::neldermead::NelderMead;
use params::start;
use serde::Serialize;
use serde_json::json;
use stance_common::Scenario;
use stance_common::scenario::{BodyConfig, ControllerKind};
use stance_loop::core::Failure;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

/// How a fit matches the model to a recording.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// The six sway measures and the SDF curve, by simulation ([`fit`]).
    #[default]
    Measures,
    /// The Whittle likelihood of the COP's spectrum, in closed form ([`whittle::fit`]; lqg
    /// and lqr templates).
    Whittle,
}

impl Method {
    /// The default (which tables and requests leave out).
    pub fn is_measures(&self) -> bool {
        *self == Method::Measures
    }
    /// As `--method` spells it.
    pub fn name(self) -> &'static str {
        match self {
            Method::Measures => "measures",
            Method::Whittle => "whittle",
        }
    }
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "measures" => Ok(Method::Measures),
            "whittle" => Ok(Method::Whittle),
            _ => Err(format!("`{s}`: expected `measures` or `whittle`")),
        }
    }
}

/// How far apart the seeds of a refit (`--start k`) lie from the fit's: refit `k` simulates
/// seeds from `template.seed + REFIT_SEED_STRIDE · k`.
pub const REFIT_SEED_STRIDE: u64 = 1000;

/// Objective evaluations of a fit by default: 5-45 s on this 2-core machine (most fits stop
/// far earlier, when a restart no longer pays).
pub const DEFAULT_EVALUATIONS: usize = 3000;

/// The optimisation problem: log-space parameters → objective.
struct Problem<'a> {
    template: &'a Scenario,
    seeds: &'a [u64],
    target: &'a Target,
    evaluations: &'a AtomicUsize,
    bar: &'a indicatif::ProgressBar,
}

/// Log-space search coordinates, clamped into the bounds, to natural values; and how far
/// outside the bounds they were.
fn natural(z: &[f64]) -> (Vec<f64>, f64) {
    let mut outside = 0.0;
    let v = z
        .iter()
        .zip(PARAMS)
        .map(|(z, p)| {
            let (lo, hi) = (p.lo.ln(), p.hi.ln());
            outside += (lo - z).max(0.0) + (z - hi).max(0.0);
            z.clamp(lo, hi).exp()
        })
        .collect();
    (v, outside)
}

impl CostFunction for &Problem<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, z: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        self.evaluations.fetch_add(1, Ordering::Relaxed);
        self.bar.inc(1);
        let (p, outside) = natural(z);
        let s = apply(self.template, &p);
        // A fall, or a setting the estimator or controller cannot be built for (a DARE that
        // does not converge), is far off.
        let j = match model_target(&s, self.seeds) {
            Ok(Some((t, _))) => Errors::between(&t, self.target).objective(),
            Ok(None) | Err(_) => 1e6,
        };
        Ok(j + 1e3 * outside)
    }
}

/// How [`restarted_nelder_mead`] searches.
pub(crate) struct Restarts<'a> {
    /// Most rounds (the first and its restarts).
    pub rounds: usize,
    /// Nelder-Mead's tolerance on the standard deviation of the simplex's costs.
    pub sd_tolerance: f64,
    /// Whether a round's gain, with the best cost after it, is too small for another.
    pub enough: &'a dyn Fn(f64, f64) -> bool,
}

/// Nelder-Mead (argmin's) from `z0`, restarted from its best point with a simplex half as
/// large (the first of side 0.7 in the log parameters) while a round still gains and
/// evaluations remain (`remaining()`): a restart escapes a collapsed simplex. Each iteration
/// costs one to (n + 2) evaluations, two on average. The best point and its cost.
pub(crate) fn restarted_nelder_mead<P>(
    problem: P,
    z0: Vec<f64>,
    how: &Restarts<'_>,
    remaining: &dyn Fn() -> usize,
) -> Result<(Vec<f64>, f64), Failure>
where
    P: CostFunction<Param = Vec<f64>, Output = f64> + Copy,
{
    let mut best = z0;
    let mut best_cost = f64::INFINITY;
    let mut step = 0.7;
    for _round in 0..how.rounds {
        let left = remaining();
        if left < 4 * best.len() {
            break;
        }
        let mut simplex = vec![best.clone()];
        for i in 0..best.len() {
            let mut v = best.clone();
            v[i] += step;
            simplex.push(v);
        }
        let solver = NelderMead::new(simplex)
            .with_sd_tolerance(how.sd_tolerance)
            .map_err(|e| Failure::runtime(format!("Nelder-Mead: {e}")))?;
        let res = Executor::new(problem, solver)
            .configure(|st| st.max_iters((left / 2) as u64))
            .run()
            .map_err(|e| Failure::runtime(format!("stance fit: {e}")))?;
        let cost = res.state().get_best_cost();
        let Some(p) = res.state().get_best_param().cloned() else {
            break;
        };
        let gain = best_cost - cost;
        if cost < best_cost {
            best = p;
            best_cost = cost;
        }
        if gain.is_finite() && (how.enough)(gain, best_cost) {
            break;
        }
        step *= 0.5;
    }
    Ok((best, best_cost))
}

/// What `stance fit` was asked.
pub struct FitRequest<'a> {
    /// The recording.
    pub recording: &'a Path,
    /// The template scenario.
    pub template: &'a Path,
    /// Where to write.
    pub out: &'a Path,
    /// The body's mass and height, overriding the template's (inertias scale with M L²).
    pub body: (Option<f64>, Option<f64>),
    /// How many seeds (common random numbers) each evaluation simulates.
    pub seeds: usize,
    /// Most objective evaluations.
    pub max_evaluations: usize,
    /// Which start (the measures fit): 0 the template's values and seeds from the template's
    /// seed; `k ≥ 1` a refit, from [`other_start`] `k − 1` with the seeds from
    /// `template.seed + REFIT_SEED_STRIDE · k` (another start and other random numbers).
    pub start: usize,
    /// Show a progress bar.
    pub progress: bool,
}

/// What a fit found, as `fit.json`'s `"result"` and `human.json` keep it (and read back).
#[derive(Clone, Debug, Serialize, serde::Deserialize, PartialEq)]
pub struct FitOutcome {
    /// Fitted values, in [`PARAMS`] order.
    pub values: Vec<f64>,
    /// The recording's measures.
    pub recording: Target,
    /// The fitted model's (mean over the seeds).
    pub model: Target,
    /// Per seed.
    pub model_per_seed: Vec<Target>,
    /// Each term over its tolerance.
    pub errors: Errors,
    /// The objective.
    pub objective: f64,
    /// Objective evaluations.
    pub evaluations: usize,
    /// Wall time, s.
    pub elapsed_s: f64,
    /// The seeds.
    pub seeds: Vec<u64>,
}

/// The result of a fit: what it found, and the scenario it fitted (rebuilt from a saved
/// outcome by [`scenario_of`]).
#[derive(Clone, Debug, Serialize)]
pub struct FitResult {
    /// What the fit found.
    #[serde(flatten)]
    pub outcome: FitOutcome,
    /// The fitted scenario.
    #[serde(skip)]
    pub scenario: Scenario,
}

impl std::ops::Deref for FitResult {
    type Target = FitOutcome;
    fn deref(&self) -> &FitOutcome {
        &self.outcome
    }
}

/// The template with the recording's duration, the body override, and the recording
/// resampled to the template's rate.
fn prepare(req: &FitRequest<'_>) -> Result<(Scenario, Recording), Failure> {
    let mut rec = recording::load(req.recording)?;
    let mut template = Scenario::load(req.template)?;
    let factor = template.dt_s / rec.dt_s;
    if (factor - factor.round()).abs() > 1e-6 || factor.round() < 1.0 {
        return Err(Failure::usage(format!(
            "{}: sampled every {} s; the template {} runs at dt_s = {} s: a recording at an integer multiple of the template's rate is expected",
            req.recording.display(),
            rec.dt_s,
            req.template.display(),
            template.dt_s
        )));
    }
    let f = factor.round() as usize;
    if f > 1 {
        rec.cop_m = rec
            .cop_m
            .chunks_exact(f)
            .map(|c| c.iter().sum::<f64>() / f as f64)
            .collect();
        rec.dt_s = template.dt_s;
    }
    template.duration_s = rec.duration_s();
    set_body(&mut template, req.body)?;
    template.validate(&req.template.display().to_string())?;
    Ok((template, rec))
}

/// The scenario a fit of `req` simulates at `values` (in [`PARAMS`] order): the template
/// prepared as [`fit`] prepares it (the recording's duration, the body), the values applied.
/// What `fitted.toml` holds, rebuilt from a fit's values alone.
pub fn scenario_of(req: &FitRequest<'_>, values: &[f64]) -> Result<Scenario, Failure> {
    let (template, rec) = prepare(req)?;
    let mut s = apply(&template, values);
    s.name = format!("fitted-{}", rec.stem());
    Ok(s)
}

/// Mass and height overrides; the segment inertias scale with `M L²`.
fn set_body(s: &mut Scenario, (mass, height): (Option<f64>, Option<f64>)) -> Result<(), Failure> {
    if mass.is_none() && height.is_none() {
        return Ok(());
    }
    match &mut s.body {
        BodyConfig::AnkleHip {
            mass_kg,
            height_m,
            leg_inertia_kg_m2,
            trunk_inertia_kg_m2,
            ..
        } => {
            let (m, h) = (mass.unwrap_or(*mass_kg), height.unwrap_or(*height_m));
            let scale = (m / *mass_kg) * (h / *height_m).powi(2);
            *leg_inertia_kg_m2 *= scale;
            *trunk_inertia_kg_m2 *= scale;
            *mass_kg = m;
            *height_m = h;
            Ok(())
        }
        BodyConfig::Sip { .. } => Err(Failure::usage(
            "--mass-kg / --height-m: the template's body is a SIP (given by mass, inertia and COM height); set those in the template",
        )),
    }
}

/// Refuses a `--start K` beyond [`other_start`]'s design (K ≤ [`OTHER_STARTS`]).
pub fn check_start(start: usize) -> Result<(), Failure> {
    if start > OTHER_STARTS {
        return Err(Failure::usage(format!(
            "--start {start}: the design of other starts has {OTHER_STARTS} (expected 0, the fit, or 1 to {OTHER_STARTS}, a refit)"
        )));
    }
    Ok(())
}

/// Fits, writes `fitted.toml`, `fit.json` and `sdf-overlay.svg` into `req.out`.
pub fn fit(req: &FitRequest<'_>) -> Result<FitResult, Failure> {
    check_start(req.start)?;
    let (template, rec) = prepare(req)?;
    if !matches!(
        template.controller.kind,
        ControllerKind::Lqr | ControllerKind::Lqg | ControllerKind::Mpc
    ) {
        return Err(Failure::usage(format!(
            "{}: [controller] kind = {:?}: stance fit scales the controller's input weights, so an lqr, lqg or mpc template is expected",
            req.template.display(),
            template.controller.kind
        )));
    }
    let target = Target::of(&rec.cop_m, rec.dt_s);
    let first = template.seed + REFIT_SEED_STRIDE * req.start as u64;
    let seeds: Vec<u64> = (0..req.seeds.max(1) as u64).map(|i| first + i).collect();
    let t0 = std::time::Instant::now();
    let evaluations = AtomicUsize::new(0);
    let bar = if req.progress {
        indicatif::ProgressBar::new(req.max_evaluations as u64)
            .with_message(format!("fitting {}", req.recording.display()))
    } else {
        indicatif::ProgressBar::hidden()
    };
    let problem = Problem {
        template: &template,
        seeds: &seeds,
        target: &target,
        evaluations: &evaluations,
        bar: &bar,
    };
    let mut z0: Vec<f64> = start(&template).iter().map(|v| v.ln()).collect();
    if req.start > 0 {
        z0 = other_start(&z0, req.start - 1);
    }
    let (best, _) = restarted_nelder_mead(
        &problem,
        z0,
        &Restarts {
            rounds: 4,
            sd_tolerance: 1e-4,
            enough: &|gain, best| gain < 1e-3 * best.max(1e-9),
        },
        &|| {
            req.max_evaluations
                .saturating_sub(evaluations.load(Ordering::Relaxed))
        },
    )?;
    bar.finish_and_clear();
    let (values, _) = natural(&best);
    let mut scenario = apply(&template, &values);
    scenario.name = format!("fitted-{}", rec.stem());
    let (model, per_seed) = model_target(&scenario, &seeds)?
        .ok_or_else(|| Failure::runtime("stance fit: the body falls at the fitted parameters"))?;
    let errors = Errors::between(&model, &target);
    let result = FitResult {
        outcome: FitOutcome {
            values,
            objective: errors.objective(),
            errors,
            recording: target,
            model,
            model_per_seed: per_seed,
            evaluations: evaluations.load(Ordering::Relaxed),
            elapsed_s: t0.elapsed().as_secs_f64(),
            seeds,
        },
        scenario,
    };
    write(req, &rec, &result, None)?;
    Ok(result)
}

/// Writes `fitted.toml`, `fit.json` (with `extra` under `"whittle"`, for a Whittle fit) and
/// `sdf-overlay.svg` into `req.out`.
fn write(
    req: &FitRequest<'_>,
    rec: &Recording,
    r: &FitResult,
    extra: Option<serde_json::Value>,
) -> Result<(), Failure> {
    let out = req.out;
    std::fs::create_dir_all(out).map_err(Failure::io(out))?;
    let header = format!(
        "# Fitted by `stance fit {}` to the recording's steady sway (template {}).\n\
         # Free parameters: {}. Objective {:.4} after {} evaluations ({:.1} s); fit.json has both\n\
         # sets of measures. Recording data: cite its source (the shared trials: Santos & Duarte\n\
         # 2016, PeerJ 4:e2648, CC BY 4.0).\n",
        req.recording.display(),
        req.template.display(),
        PARAMS.iter().map(|p| p.name).collect::<Vec<_>>().join(", "),
        r.objective,
        r.evaluations,
        r.elapsed_s
    );
    let text =
        toml::to_string(&r.scenario).map_err(|e| Failure::runtime(format!("fitted.toml: {e}")))?;
    let path = out.join("fitted.toml");
    std::fs::write(&path, header + &text).map_err(Failure::io(&path))?;
    let params: Vec<_> = PARAMS
        .iter()
        .zip(&r.values)
        .map(|(p, v)| json!({"name": p.name, "unit": p.unit, "value": v, "bounds": [p.lo, p.hi]}))
        .collect();
    let mut v = json!({
        "recording": rec.path,
        "column": rec.column,
        "template": req.template,
        "parameters": params,
        "result": r,
        "curve_lags_s": curve_lags(),
    });
    if let Some(e) = extra {
        v["whittle"] = e;
    }
    let path = out.join("fit.json");
    std::fs::write(&path, serde_json::to_string_pretty(&v).expect("plain data"))
        .map_err(Failure::io(&path))?;
    overlay(
        &out.join("sdf-overlay.svg"),
        &rec.path.display().to_string(),
        &r.recording,
        &r.model,
    )
}

/// The fits a `human.json` (`stance human`) holds, by trial: its `trials` and `fits` side by
/// side.
pub fn saved_fits(
    path: &Path,
) -> Result<(&Path, std::collections::BTreeMap<String, FitOutcome>), Failure> {
    let bad = |e: String| Failure::usage(format!("{}: {e}", path.display()));
    let text = std::fs::read_to_string(path).map_err(Failure::io(path))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| bad(e.to_string()))?;
    let (Some(trials), Some(fits)) = (v["trials"].as_array(), v["fits"].as_array()) else {
        return Err(bad(
            "expected the human.json of a `stance human` (its `trials` and `fits`)".into(),
        ));
    };
    let mut map = std::collections::BTreeMap::new();
    for (k, (t, f)) in trials.iter().zip(fits).enumerate() {
        let id = t["trial"]
            .as_str()
            .ok_or_else(|| bad(format!("trials[{k}].trial: expected a trial id")))?;
        let outcome: FitOutcome =
            serde_json::from_value(f.clone()).map_err(|e| bad(format!("fits[{k}]: {e}")))?;
        map.insert(id.to_string(), outcome);
    }
    Ok((path, map))
}

/// Draws the SDF curves of a recording (named `name`) and of its fitted model on log axes.
pub fn overlay(path: &Path, name: &str, rec: &Target, model: &Target) -> Result<(), Failure> {
    let lags = curve_lags();
    let pts = |c: &[f64]| {
        lags.iter()
            .copied()
            .zip(c.iter().copied())
            .collect::<Vec<_>>()
    };
    plots::xy(
        path,
        &format!("SDF of the AP COP: {name} and its fitted model"),
        "Δt [s]",
        "<Δx²> [mm²]",
        &[
            (format!("{name} (recording)"), pts(&rec.curve_mm2)),
            (
                "fitted model (mean over seeds)".to_string(),
                pts(&model.curve_mm2),
            ),
        ],
        true,
    )
}

/// Prints a fit: the parameters, then recording against model, measure by measure.
pub fn print(r: &FitResult) {
    for (p, v) in PARAMS.iter().zip(&r.values) {
        println!("  {:<24} {v:>10.4} {}", p.name, p.unit);
    }
    let (a, b) = (&r.recording.measures, &r.model.measures);
    println!("  {:<24} {:>10} {:>10}", "measure", "recording", "model");
    for (name, x, y) in [
        ("RMS [mm]", a.rms_mm, b.rms_mm),
        (
            "mean velocity [mm/s]",
            a.mean_velocity_mm_s,
            b.mean_velocity_mm_s,
        ),
        ("D_s [mm²/s]", a.d_short_mm2_s, b.d_short_mm2_s),
        ("H_s", a.h_short, b.h_short),
        ("H_l", a.h_long, b.h_long),
        ("Δt_c [s]", a.critical_dt_s, b.critical_dt_s),
    ] {
        println!("  {name:<24} {x:>10.3} {y:>10.3}");
    }
    println!(
        "  objective {:.4} after {} evaluations in {:.1} s (seeds {:?})",
        r.objective, r.evaluations, r.elapsed_s, r.seeds
    );
}

/// The rise of the objective when parameter `k` alone is multiplied, and divided, by 1.5 at
/// the fit (the mean of the two; a fall or a failure counts as it is), per parameter.
pub fn sensitivity(f: &FitResult, target: &Target) -> Result<Vec<f64>, Failure> {
    let at = |k: usize, factor: f64| -> Result<f64, Failure> {
        let p: Vec<f64> = (0..PARAMS.len())
            .map(|i| {
                let base = if PARAMS[i].relative { 1.0 } else { f.values[i] };
                if i == k { base * factor } else { base }
            })
            .collect();
        let s = apply(&f.scenario, &p);
        Ok(match model_target(&s, &f.seeds) {
            Ok(Some((t, _))) => Errors::between(&t, target).objective(),
            _ => 1e6,
        })
    };
    (0..PARAMS.len())
        .map(|k| Ok(((at(k, 1.5)? - f.objective) + (at(k, 1.0 / 1.5)? - f.objective)) / 2.0))
        .collect()
}
