//! The population's statistics: quartiles per condition, paired tests of the conditions'
//! effects across subjects, and the prediction of a person's next trials.
//!
//! * **Paired tests.** For a parameter and an effect (eyes closed against open, foam against
//!   firm), each subject gives the mean of the parameter's natural log over their trials on
//!   each side (both levels of the other factor pooled: six trials a side); the test is
//!   Student's paired t on those differences (`statrs`'s t distribution, two-sided), the
//!   effect size Cohen's `d_z` (mean difference over its standard deviation), the ratio the
//!   geometric mean of the subjects' ratios. Medians and quartiles are the workspace's one
//!   definition (`stance_common::measures::analysis`: the median, the nearest-rank percentile).
//! * **Prediction.** For each subject and condition, the fit of the first trial is simulated
//!   with [`PREDICTION_SEEDS`] (seeds the fit never saw) and each simulation's measures are
//!   compared with the person's second and third trials; the yardstick is the person's first
//!   trial against the same two. A distance is in target units: `|ln(a/b)| / ln 1.25` for RMS,
//!   mean velocity and D_s, `|a − b| / 0.08` for H_s, `|ln(a/b)| / ln 1.5` for Δt_c (so 1 is
//!   the edge of the fit's target). The ratio is the median of the model's distances over the
//!   median of the person's, both over measures, subjects and conditions: of the model's
//!   expectation (its measures averaged over the seeds, [`expectation`]: its prediction of a
//!   trial) and of each simulation on its own (a trial of the model against one of the person,
//!   which even an exact fit of the first trial puts near √(3/2) of the person's distance).

use super::{Row, Settings};
use crate::fit;
use stance_common::measures::analysis;
use stance_loop::core::Failure;
use statrs::distribution::{ContinuousCDF, StudentsT};
use std::collections::BTreeMap;

/// The four conditions, in the report's order.
pub const CONDITIONS: [&str; 4] = ["Open/Firm", "Closed/Firm", "Open/Foam", "Closed/Foam"];

/// The measures the prediction compares (indices into the six: all but H_l).
pub const PREDICTED: [usize; 5] = [0, 1, 2, 3, 5];

/// The distance a prediction's simulation that falls counts for, in target units: farther than
/// any standing one (a fall is no sway at all).
pub const FALL_DISTANCE: f64 = 1000.0;

/// Seeds of the prediction's simulations (the fits use the template's seed and the next).
pub const PREDICTION_SEEDS: [u64; 4] = [101, 102, 103, 104];

/// First quartile, median, third quartile.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quartiles {
    /// 25 %.
    pub q1: f64,
    /// 50 %.
    pub median: f64,
    /// 75 %.
    pub q3: f64,
}

/// The quartiles of the finite values of `v` (NaN when there are none): the workspace's one
/// median and one percentile (nearest rank), `stance_common::measures::analysis`.
pub fn quartiles(v: &[f64]) -> Quartiles {
    let mut finite: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    let mut at = |q: f64| analysis::percentile(&mut finite, q).unwrap_or(f64::NAN);
    let (q1, q3) = (at(0.25), at(0.75));
    Quartiles {
        q1,
        median: analysis::median(&mut finite).unwrap_or(f64::NAN),
        q3,
    }
}

/// The median of the finite values of `v`.
pub fn median(v: &[f64]) -> f64 {
    quartiles(v).median
}

/// A factor of the design and its two levels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Effect {
    /// Eyes closed against open.
    Vision,
    /// Foam against firm.
    Surface,
}

impl Effect {
    /// Both effects, in the report's order.
    pub const ALL: [Effect; 2] = [Effect::Vision, Effect::Surface];

    /// `eyes closed / open`, `foam / firm`.
    pub fn label(self) -> &'static str {
        match self {
            Effect::Vision => "eyes closed / open",
            Effect::Surface => "foam / firm",
        }
    }

    /// `Some(true)` for the treated level (closed, foam), `Some(false)` for the other.
    fn side(self, r: &Row) -> Option<bool> {
        let (col, treated, control) = match self {
            Effect::Vision => ("vision", "Closed", "Open"),
            Effect::Surface => ("surface", "Foam", "Firm"),
        };
        match r.info.get(col) {
            v if v == treated => Some(true),
            v if v == control => Some(false),
            _ => None,
        }
    }
}

/// A paired comparison across subjects.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Paired {
    /// Subjects with trials on both sides.
    pub n: usize,
    /// Geometric mean of the subjects' ratios (treated over control).
    pub ratio: f64,
    /// Student's t.
    pub t: f64,
    /// Two-sided p-value.
    pub p: f64,
    /// Cohen's d_z.
    pub dz: f64,
}

/// Per subject, the mean of `f` over their rows on each side of `effect`: (treated, control)
/// for the subjects that have both, by subject.
fn per_subject(
    rows: &[Row],
    effect: Effect,
    f: &dyn Fn(&Row) -> f64,
) -> BTreeMap<String, (f64, f64)> {
    let mut acc: BTreeMap<String, [(f64, usize); 2]> = BTreeMap::new();
    for r in rows {
        let Some(side) = effect.side(r) else {
            continue;
        };
        let v = f(r);
        if !v.is_finite() {
            continue;
        }
        let e = acc.entry(r.info.get("subject").to_string()).or_default();
        let slot = &mut e[usize::from(!side)];
        slot.0 += v;
        slot.1 += 1;
    }
    acc.into_iter()
        .filter(|(_, [a, b])| a.1 > 0 && b.1 > 0)
        .map(|(s, [a, b])| (s, (a.0 / a.1 as f64, b.0 / b.1 as f64)))
        .collect()
}

/// The paired t test of `ln(values[k])` between the sides of `effect`.
pub fn parameter_effect(rows: &[Row], k: usize, effect: Effect) -> Paired {
    let pairs = per_subject(rows, effect, &|r| r.values[k].ln());
    let d: Vec<f64> = pairs.values().map(|(a, b)| a - b).collect();
    paired_t(&d)
}

/// Student's paired t on the differences `d`.
pub fn paired_t(d: &[f64]) -> Paired {
    let n = d.len();
    let mean = d.iter().sum::<f64>() / n.max(1) as f64;
    let sd = if n > 1 {
        (d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
    } else {
        f64::NAN
    };
    let t = mean / (sd / (n as f64).sqrt());
    let p = if n > 1 && t.is_finite() {
        let dist = StudentsT::new(0.0, 1.0, (n - 1) as f64).expect("n - 1 ≥ 1 degrees of freedom");
        2.0 * (1.0 - dist.cdf(t.abs()))
    } else {
        f64::NAN
    };
    Paired {
        n,
        ratio: mean.exp(),
        t,
        p,
        dz: mean / sd,
    }
}

/// The median over subjects of their mean velocity ratio (treated over control): of the
/// recordings (`model` false) or of the fitted models.
pub fn velocity_ratio(rows: &[Row], effect: Effect, model: bool) -> f64 {
    let pairs = per_subject(rows, effect, &|r| {
        if model { r.model[1] } else { r.recording[1] }
    });
    let ratios: Vec<f64> = pairs.values().map(|(a, b)| a / b).collect();
    median(&ratios)
}

/// The distance of measure `i` (in the six's order) between `a` and `b`, in target units.
pub fn distance(i: usize, a: f64, b: f64) -> f64 {
    match i {
        0..=2 => (a / b).ln().abs() / 1.25f64.ln(),
        3 => (a - b).abs() / 0.08,
        5 => (a.max(1e-3) / b.max(1e-3)).ln().abs() / 1.5f64.ln(),
        _ => f64::NAN,
    }
}

/// Medians of distances to the person's other trials, in target units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Distances {
    /// The model's simulations, each on its own (every seed against every other trial).
    pub model: f64,
    /// The model's expectation: its measures averaged over the seeds (in the distance's own
    /// scale: the geometric mean for the ratios, the mean for H_s) against every other trial.
    pub expected: f64,
    /// The person's first trial against every other.
    pub person: f64,
}

impl Distances {
    /// `model / person`: a simulation against a trial, beside a trial against a trial.
    pub fn ratio(&self) -> f64 {
        self.model / self.person
    }

    /// `expected / person`: the model's prediction of a trial, beside the person's first trial
    /// as that prediction.
    pub fn expected_ratio(&self) -> f64 {
        self.expected / self.person
    }
}

/// The prediction of a person's other trials by the fit of their first.
#[derive(Clone, Debug, PartialEq)]
pub struct Prediction {
    /// Subject × condition groups with a first trial and at least one more.
    pub groups: usize,
    /// Over measures, subjects and conditions.
    pub all: Distances,
    /// Median distance between the model's own simulations (every pair of seeds that stood):
    /// its repeatability, beside the person's (`all.person`).
    pub model_self: f64,
    /// Simulations that fell (of `groups` × [`PREDICTION_SEEDS`]).
    pub fallen: usize,
    /// Per measure of [`PREDICTED`].
    pub per_measure: Vec<Distances>,
    /// Per condition.
    pub per_condition: Vec<(String, Distances)>,
}

impl Prediction {
    /// `all.model / all.person`.
    pub fn ratio(&self) -> f64 {
        self.all.ratio()
    }

    /// `all.expected / all.person`.
    pub fn expected_ratio(&self) -> f64 {
        self.all.expected_ratio()
    }
}

/// The measures `xs` of one kind `i` averaged in the scale of [`distance`]: the geometric mean
/// for the ratios (RMS, mean velocity, D_s, Δt_c, the last floored as there), the mean for H_s.
pub fn expectation(i: usize, xs: &[f64]) -> f64 {
    let n = xs.len() as f64;
    match i {
        3 => xs.iter().sum::<f64>() / n,
        5 => (xs.iter().map(|x| x.max(1e-3).ln()).sum::<f64>() / n).exp(),
        _ => (xs.iter().map(|x| x.ln()).sum::<f64>() / n).exp(),
    }
}

/// The distances of one group, per measure, each the mean over the other trials (see
/// [`Distances`]).
type GroupDistances = Vec<Distances>;

/// Simulates the fit of each group's first trial with [`PREDICTION_SEEDS`] and measures it
/// against the group's other trials (see the module's text).
pub fn predict(settings: &Settings, rows: &[Row]) -> Result<Prediction, Failure> {
    predict_with(settings, rows, &|first, _| first.values.clone())
}

/// As [`predict`], the first trial's fitted parameters pooled with the other subjects' first:
/// each parameter's log shrunk toward the mean of the other subjects' fits in the same
/// condition (all their trials), by the share of the between-subject variance in the total,
/// `w = σ_b² / (σ_b² + σ_w²)`, both estimated from the other subjects' fits (σ_w² the mean of
/// their within-subject variances, σ_b² the variance of their means less σ_w² / trials). The
/// empirical-Bayes predictor of a person's parameters from one trial (James-Stein); it uses no
/// trial of the person but the first.
pub fn predict_pooled(settings: &Settings, rows: &[Row]) -> Result<Prediction, Failure> {
    predict_with(settings, rows, &|first, all| pooled_values(first, all))
}

/// `first`'s values shrunk toward the other subjects' in its condition (see [`predict_pooled`]).
pub fn pooled_values(first: &Row, all: &[Row]) -> Vec<f64> {
    let subject = first.info.get("subject");
    let condition = first.info.condition();
    let mut by_subject: BTreeMap<&str, Vec<&Row>> = BTreeMap::new();
    for r in all {
        if r.info.condition() == condition && r.info.get("subject") != subject {
            by_subject.entry(r.info.get("subject")).or_default().push(r);
        }
    }
    (0..first.values.len())
        .map(|k| {
            let groups: Vec<Vec<f64>> = by_subject
                .values()
                .map(|rs| rs.iter().map(|r| r.values[k].ln()).collect())
                .collect();
            let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
            let var = |v: &[f64]| {
                let m = mean(v);
                v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() as f64 - 1.0)
            };
            let usable: Vec<&Vec<f64>> = groups.iter().filter(|g| g.len() >= 2).collect();
            if usable.len() < 2 {
                return first.values[k];
            }
            let within = usable.iter().map(|g| var(g)).sum::<f64>() / usable.len() as f64;
            let means: Vec<f64> = usable.iter().map(|g| mean(g)).collect();
            let per = usable.iter().map(|g| g.len() as f64).sum::<f64>() / usable.len() as f64;
            let between = (var(&means) - within / per).max(0.0);
            let w = if between + within > 0.0 {
                between / (between + within)
            } else {
                1.0
            };
            let mu = mean(&means);
            (mu + w * (first.values[k].ln() - mu)).exp()
        })
        .collect()
}

/// The prediction with the first trial's parameters given by `values_of(first, rows)`.
fn predict_with(
    settings: &Settings,
    rows: &[Row],
    values_of: &dyn Fn(&Row, &[Row]) -> Vec<f64>,
) -> Result<Prediction, Failure> {
    let mut groups: BTreeMap<(String, String), Vec<&Row>> = BTreeMap::new();
    for r in rows {
        groups
            .entry((r.info.get("subject").to_string(), r.info.condition()))
            .or_default()
            .push(r);
    }
    let mut all: Vec<(String, GroupDistances)> = Vec::new();
    let mut model_self = Vec::new();
    let mut fallen = 0;
    for ((_, condition), g) in &groups {
        if g.len() < 2 {
            continue;
        }
        let (first, others) = (g[0], &g[1..]);
        let rec = settings.recording(&first.info);
        let dir = std::path::PathBuf::new();
        let values = values_of(first, rows);
        let s = fit::scenario_of(&settings.request(&first.info, &rec, &dir), &values)?;
        // Each seed alone: a fitted model may fall with a seed it was not fitted on.
        let mut sims: Vec<[f64; 6]> = Vec::new();
        for seed in PREDICTION_SEEDS {
            let mut one = s.clone();
            one.seed = seed;
            match fit::simulate_cop(&one)? {
                Some(cop) => sims.push(super::measures_of(&fit::Target::of(&cop, one.dt_s))),
                None => fallen += 1,
            }
        }
        let falls = PREDICTION_SEEDS.len() - sims.len();
        for &i in &PREDICTED {
            let mut pairs = Vec::new();
            for a in 0..sims.len() {
                for b in a + 1..sims.len() {
                    pairs.push(distance(i, sims[a][i], sims[b][i]));
                }
            }
            model_self.push(pairs.iter().sum::<f64>() / pairs.len().max(1) as f64);
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let d = PREDICTED
            .iter()
            .map(|&i| {
                let others_of = |x: f64| -> Vec<f64> {
                    others
                        .iter()
                        .map(|o| distance(i, x, o.recording[i]))
                        .collect()
                };
                let mut model: Vec<f64> = sims.iter().flat_map(|m| others_of(m[i])).collect();
                model.extend(std::iter::repeat_n(FALL_DISTANCE, falls * others.len()));
                // A model that falls with any seed predicts no sway at all for that trial.
                let expected = if falls == 0 {
                    let xs: Vec<f64> = sims.iter().map(|m| m[i]).collect();
                    mean(&others_of(expectation(i, &xs)))
                } else {
                    FALL_DISTANCE
                };
                Distances {
                    model: mean(&model),
                    expected,
                    person: mean(&others_of(first.recording[i])),
                }
            })
            .collect();
        all.push((condition.clone(), d));
    }
    let pick = |keep: &dyn Fn(&str, usize) -> bool| -> Distances {
        let (mut m, mut e, mut p) = (Vec::new(), Vec::new(), Vec::new());
        for (c, d) in &all {
            for (j, x) in d.iter().enumerate() {
                if keep(c, j) {
                    m.push(x.model);
                    e.push(x.expected);
                    p.push(x.person);
                }
            }
        }
        Distances {
            model: median(&m),
            expected: median(&e),
            person: median(&p),
        }
    };
    Ok(Prediction {
        groups: all.len(),
        all: pick(&|_, _| true),
        model_self: median(&model_self),
        fallen,
        per_measure: (0..PREDICTED.len())
            .map(|j| pick(&|_, jj| jj == j))
            .collect(),
        per_condition: CONDITIONS
            .iter()
            .map(|c| (c.to_string(), pick(&|cc, _| cc == *c)))
            .collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paired_t_test_is_students() {
        // d = 1, 2, 3, 4: mean 2.5, sd sqrt(5/3), t = 2.5 / (sd / 2) = 3.8729833462,
        // p two-sided with 3 degrees of freedom = 0.030466 (R: 2*pt(-3.8729833462, 3)).
        let p = paired_t(&[1.0, 2.0, 3.0, 4.0]);
        assert!((p.t - 3.872983346207417).abs() < 1e-12, "{p:?}");
        assert!((p.p - 0.030466).abs() < 1e-6, "{p:?}");
        assert!((p.dz - 2.5 / (5.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!((p.ratio - 2.5f64.exp()).abs() < 1e-9);
    }

    #[test]
    fn quartiles_are_the_data_sets() {
        let q = quartiles(&[1.0, 2.0, 3.0, 4.0, 5.0, f64::NAN]);
        assert_eq!(q.median, 3.0);
        assert!(q.q1 < q.median && q.median < q.q3);
    }

    #[test]
    fn a_models_expectation_averages_in_the_distances_scale() {
        assert!((expectation(0, &[1.0, 4.0]) - 2.0).abs() < 1e-12);
        assert!((expectation(3, &[0.6, 0.8]) - 0.7).abs() < 1e-12);
        assert!((expectation(5, &[0.0, 1.0]) - 1e-3f64.sqrt()).abs() < 1e-12);
        // Equidistant in the scale: the expectation of 1 and 1.25² is 1.25, one unit from each.
        let e = expectation(1, &[1.0, 1.5625]);
        assert!((distance(1, e, 1.0) - 1.0).abs() < 1e-12);
        assert!((distance(1, e, 1.5625) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn distances_are_in_target_units() {
        assert!((distance(0, 1.25, 1.0) - 1.0).abs() < 1e-12);
        assert!((distance(3, 0.7, 0.78) - 1.0).abs() < 1e-12);
        assert!((distance(5, 1.0, 1.5) - 1.0).abs() < 1e-12);
    }
}
