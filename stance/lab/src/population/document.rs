//! `POPULATION.md`: the report of a population table, written from the table alone (and the
//! recordings' data set for the prediction's scenarios), byte for byte the same each time.

use super::stats::{self, CONDITIONS, Effect, PREDICTED, PREDICTION_SEEDS, Prediction};
use super::{Row, Settings, Table};
use crate::fit::PARAMS;
use crate::plots;
use stance_loop::core::Failure;
use std::fmt::Write as _;
use std::path::Path;

/// The six measures' headings.
const HEADINGS: [&str; 6] = [
    "RMS [mm]",
    "mean vel. [mm/s]",
    "D_s [mm²/s]",
    "H_s",
    "H_l",
    "Δt_c [s]",
];

/// The tables a report sets beside its own.
#[derive(Clone, Copy, Default)]
pub struct Beside<'a> {
    /// Other templates' fits of (some of) the same trials (`--compare`, in the given order).
    pub compare: &'a [Table],
    /// The Whittle fits of the same trials (`--whittle`).
    pub whittle: Option<&'a Table>,
    /// Refits of the same trials from other starts and seeds (`--refit`, each from `--start k`).
    pub refits: &'a [Table],
}

/// Writes `POPULATION.md` to `path` and its figures into `figures/` beside it; with
/// `compare`, a section setting the fits of another template on the same trials beside these;
/// with `whittle`, the section on identifiability from the Whittle fits of the same trials;
/// with `refits`, the section on the spread of the measures fit's refits.
pub fn document(
    table: &Table,
    settings: &Settings,
    path: &Path,
    beside: Beside<'_>,
) -> Result<(), Failure> {
    let Beside {
        compare,
        whittle,
        refits,
    } = beside;
    let dir = path.parent().unwrap_or(Path::new("."));
    let figures = dir.join("figures");
    std::fs::create_dir_all(&figures).map_err(Failure::io(&figures))?;
    velocity_figure(&figures.join("population-velocity.svg"), &table.rows)?;
    let prediction = stats::predict(settings, &table.rows)?;
    let pooled = stats::predict_pooled(settings, &table.rows)?;
    let mut w = String::new();
    intro(&mut w, table, &settings.data, beside);
    conditions_section(&mut w, &table.rows);
    parameters_section(&mut w, &table.rows);
    effects_section(&mut w, &table.rows);
    prediction_section(&mut w, &prediction, &pooled);
    for other in compare {
        compare_section(
            &mut w,
            table,
            &prediction,
            other,
            &settings_of(other, &settings.data),
        )?;
    }
    if compare.len() >= 2 {
        super::controllers::section(&mut w, table, compare, &settings.data)?;
    }
    if !refits.is_empty() {
        super::refits::section(&mut w, table, &prediction, refits, settings)?;
    }
    if let Some(wt) = whittle {
        super::identify::section(&mut w, table, &prediction, wt, settings)?;
    }
    let _ = writeln!(
        w,
        "![Mean velocity: fitted model against recording, per trial](figures/population-velocity.svg)\n"
    );
    std::fs::write(path, w).map_err(Failure::io(path))
}

fn intro(w: &mut String, table: &Table, data: &Path, beside: Beside<'_>) {
    let (compare, whittle) = (beside.compare, beside.whittle.is_some());
    let tables = if compare.len() > 1 { "TABLEs" } else { "TABLE" };
    let refits = if beside.refits.is_empty() {
        String::new()
    } else {
        let starts: Vec<String> = beside.refits.iter().map(|t| t.start.to_string()).collect();
        format!(
            ", RTABLE{} those with `--start {}`",
            if starts.len() > 1 { "s" } else { "" },
            starts.join("`, `--start ")
        )
    };
    let n = table.rows.len();
    let subjects: std::collections::BTreeSet<&str> =
        table.rows.iter().map(|r| r.info.get("subject")).collect();
    let _ = writeln!(
        w,
        "# The model against a population\n\n\
         Written by `stance fit {} --report POPULATION.md{}{}{}`{}{}{refits} (do not edit: `--table population.json` rewrites it from the table alone, and a test compares). \
         Recordings: {n} trials of {} subjects, 60 s at 100 Hz, eyes open or closed on a firm surface or on foam, \
         from the public data set of Santos, D. A. & Duarte, M. (2016), *A public data set of human balance \
         evaluations*, PeerJ 4:e2648, CC BY 4.0 (`{}`).\n\n\
         Each trial is fitted by `stance fit` with the template `{}` ({} seeds per evaluation, at most {} evaluations), \
         its body set to the subject's mass and height. Measures of the AP centre of pressure as in docs/HUMAN.md. \
         Targets: RMS, mean velocity and D_s within ±25 %, H_s within ±0.08, Δt_c within a factor 1.5 (H_l: none).\n",
        data.display(),
        " --compare TABLE".repeat(compare.len()),
        if whittle { " --whittle WTABLE" } else { "" },
        " --refit RTABLE".repeat(beside.refits.len()),
        if compare.is_empty() {
            String::new()
        } else {
            let templates: Vec<String> = compare
                .iter()
                .map(|c| format!("`--template {}`", c.template))
                .collect();
            format!(
                ", {tables} the population.json of the same command with {}",
                templates.join(" and ")
            )
        },
        if whittle {
            ", WTABLE that of the same command with `--method whittle`"
        } else {
            ""
        },
        subjects.len(),
        data.display(),
        table.template,
        table.seeds,
        table.max_evaluations,
    );
}

fn in_condition<'a>(rows: &'a [Row], c: &str) -> Vec<&'a Row> {
    rows.iter().filter(|r| r.info.condition() == c).collect()
}

fn fmt(i: usize, v: f64) -> String {
    if !v.is_finite() {
        return "–".into();
    }
    match i {
        3 | 4 => format!("{v:.3}"),
        _ => format!("{v:.2}"),
    }
}

fn conditions_section(w: &mut String, rows: &[Row]) {
    let _ = writeln!(
        w,
        "## Fits within target, per condition\n\n\
         | condition | trials | RMS | mean vel. | D_s | H_s | Δt_c | all five |\n|---|---|---|---|---|---|---|---|"
    );
    let mut total = (0, 0);
    for c in CONDITIONS {
        let rs = in_condition(rows, c);
        let share = |f: &dyn Fn(&Row) -> bool| rs.iter().filter(|r| f(r)).count();
        let mut line = format!("| {c} | {} |", rs.len());
        for i in PREDICTED {
            let _ = write!(line, " {} |", share(&|r| r.within()[i] == Some(true)));
        }
        let all = share(&|r| r.all_within());
        total = (total.0 + all, total.1 + rs.len());
        let _ = writeln!(
            w,
            "{line} **{all} of {} ({:.0} %)** |",
            rs.len(),
            100.0 * all as f64 / rs.len().max(1) as f64
        );
    }
    let _ = writeln!(
        w,
        "| **all** | {} | | | | | | **{} of {} ({:.1} %)** |\n",
        total.1,
        total.0,
        total.1,
        100.0 * total.0 as f64 / total.1.max(1) as f64
    );
    let _ = writeln!(
        w,
        "Median of the recordings → median of the fitted models, per condition:\n\n| condition | {} |\n|---|---|---|---|---|---|---|",
        HEADINGS.join(" | ")
    );
    for c in CONDITIONS {
        let rs = in_condition(rows, c);
        let mut line = format!("| {c} |");
        for i in 0..6 {
            let rec: Vec<f64> = rs.iter().map(|r| r.recording[i]).collect();
            let model: Vec<f64> = rs.iter().map(|r| r.model[i]).collect();
            let _ = write!(
                line,
                " {} → {} |",
                fmt(i, stats::median(&rec)),
                fmt(i, stats::median(&model))
            );
        }
        let _ = writeln!(w, "{line}");
    }
    let misses: Vec<String> = rows
        .iter()
        .filter(|r| !r.all_within())
        .map(|r| {
            let names = ["RMS", "mean vel.", "D_s", "H_s", "H_l", "Δt_c"];
            let off: Vec<String> = r
                .within()
                .iter()
                .enumerate()
                .filter(|(_, w)| **w == Some(false))
                .map(|(i, _)| {
                    format!(
                        "{} {} → {}",
                        names[i],
                        fmt(i, r.recording[i]),
                        fmt(i, r.model[i])
                    )
                })
                .collect();
            format!(
                "{} ({}, subject {}): {}",
                r.info.trial(),
                r.info.condition(),
                r.info.get("subject"),
                off.join(", ")
            )
        })
        .collect();
    if !misses.is_empty() {
        let _ = writeln!(w, "\nOutside a target:\n");
        for m in misses {
            let _ = writeln!(w, "- {m}");
        }
    }
    w.push('\n');
}

/// `v` to three significant digits ("–" when not finite).
pub(super) fn significant(v: f64) -> String {
    if !v.is_finite() {
        return "–".into();
    }
    let digits = (3 - 1 - v.abs().log10().floor() as i32).max(0) as usize;
    format!("{v:.digits$}")
}

fn parameters_section(w: &mut String, rows: &[Row]) {
    let _ = writeln!(
        w,
        "## Fitted parameters per condition\n\nMedian [first quartile, third quartile] over the condition's trials.\n"
    );
    let _ = writeln!(w, "| parameter | {} |", CONDITIONS.join(" | "));
    let _ = writeln!(w, "|---|---|---|---|---|");
    for (k, p) in PARAMS.iter().enumerate() {
        let mut line = format!("| {} [{}] |", p.name, p.unit);
        for c in CONDITIONS {
            let v: Vec<f64> = in_condition(rows, c).iter().map(|r| r.values[k]).collect();
            let q = stats::quartiles(&v);
            let _ = write!(
                line,
                " {} [{}, {}] |",
                significant(q.median),
                significant(q.q1),
                significant(q.q3)
            );
        }
        let _ = writeln!(w, "{line}");
    }
    w.push('\n');
}

fn effects_section(w: &mut String, rows: &[Row]) {
    let _ = writeln!(
        w,
        "## Which parameters carry the conditions' effects\n\n\
         Per subject, the mean of the parameter's natural log over their trials on each side (six a side); \
         Student's paired t across subjects, two-sided (statrs); d_z the mean difference over its standard \
         deviation; the ratio the geometric mean of the subjects' ratios.\n"
    );
    let _ = writeln!(
        w,
        "| parameter | {} ratio | p | d_z | {} ratio | p | d_z |\n|---|---|---|---|---|---|---|",
        Effect::Vision.label(),
        Effect::Surface.label()
    );
    for (k, p) in PARAMS.iter().enumerate() {
        let mut line = format!("| {} |", p.name);
        for e in Effect::ALL {
            let t = stats::parameter_effect(rows, k, e);
            let _ = write!(
                line,
                " {:.2} | {} | {:.2} |",
                t.ratio,
                if t.p < 0.001 {
                    "< 0.001".to_string()
                } else {
                    format!("{:.3}", t.p)
                },
                t.dz
            );
        }
        let _ = writeln!(w, "{line}");
    }
    let _ = writeln!(
        w,
        "\nThe conditions' effect on the mean velocity (median over subjects of each subject's ratio of mean velocities):\n\n\
         | effect | recordings | fitted models | models / recordings |\n|---|---|---|---|"
    );
    for e in Effect::ALL {
        let (r, m) = (
            stats::velocity_ratio(rows, e, false),
            stats::velocity_ratio(rows, e, true),
        );
        let _ = writeln!(w, "| {} | {r:.2} | {m:.2} | {:.3} |", e.label(), m / r);
    }
    w.push('\n');
}

fn prediction_section(w: &mut String, p: &Prediction, pooled: &Prediction) {
    let _ = writeln!(
        w,
        "## Does the fit describe the person?\n\n\
         The fit of each subject's first trial in a condition, simulated with seeds {PREDICTION_SEEDS:?} (not the fit's), \
         against the person's second and third trials in that condition; the yardstick is the person's first trial \
         against the same two. Distances in target units (1: the edge of a fit's target; `|ln ratio| / ln 1.25` for \
         RMS, mean velocity and D_s, `|difference| / 0.08` for H_s, `|ln ratio| / ln 1.5` for Δt_c); medians over \
         measures, subjects and conditions ({} groups). *The model's expectation*: its measures averaged over the \
         seeds (the geometric mean for the ratios, the mean for H_s), the model's prediction of a trial. *Each \
         simulation*: every seed's measures on their own, a trial of the model against a trial of the person. \
         *Pooled*: the first trial's fitted parameters shrunk toward the other subjects' fits in the same condition \
         (each log parameter by `w = σ_b² / (σ_b² + σ_w²)`, the share of the between-subject variance, both from the \
         other subjects' fits: an empirical-Bayes predictor that uses no trial of the person but the first), its \
         expectation.\n\n\
         | | first trial → other trials | model's expectation → | ratio | each simulation → | ratio | pooled expectation → | ratio |\n\
         |---|---|---|---|---|---|---|---|",
        p.groups,
    );
    let row =
        |w: &mut String, name: &str, d: &stats::Distances, q: &stats::Distances, bold: bool| {
            let b = if bold { "**" } else { "" };
            let _ = writeln!(
                w,
                "| {b}{name}{b} | {:.3} | {:.3} | {b}{:.3}{b} | {:.3} | {:.3} | {:.3} | {:.3} |",
                d.person,
                d.expected,
                d.expected_ratio(),
                d.model,
                d.ratio(),
                q.expected,
                q.expected / d.person
            );
        };
    row(w, "all", &p.all, &pooled.all, true);
    let names = ["RMS", "mean vel.", "D_s", "H_s", "Δt_c"];
    for ((n, d), q) in names.iter().zip(&p.per_measure).zip(&pooled.per_measure) {
        row(w, n, d, q, false);
    }
    for ((c, d), (_, q)) in p.per_condition.iter().zip(&pooled.per_condition) {
        row(w, c, d, q, false);
    }
    let _ = writeln!(
        w,
        "\nThe fitted models' own repeatability, the same distance between two of their simulations (every pair of the \
         four seeds, median over measures and groups): **{:.3}**, against the person's {:.3} between their first trial \
         and the others. With the two alike, a fit that reproduces its trial exactly also reproduces that trial's own \
         deviation from the person, and each simulation adds a deviation of its own: such a fit's simulations are \
         about √(3/2) ≈ 1.22 times as far from the person's next trials as the first trial is, whatever the model. \
         Averaging over the seeds removes most of the second deviation: the expectation of such a fit is about as far \
         as the first trial (√((2 + 1/{}) / 2) ≈ {:.2} times).",
        p.model_self,
        p.all.person,
        PREDICTION_SEEDS.len(),
        ((2.0 + 1.0 / PREDICTION_SEEDS.len() as f64) / 2.0).sqrt()
    );
    let _ = writeln!(
        w,
        "\nPrediction simulations that fell: {} of {} (pooled: {}); each counts as {} target units from every trial, and \
         a model that falls with any seed has no expectation (the same distance).",
        p.fallen,
        p.groups * PREDICTION_SEEDS.len(),
        pooled.fallen,
        stats::FALL_DISTANCE
    );
    w.push('\n');
}

/// The fits of `other` (another template) beside `table`'s, on the trials both have: the
/// share within target per condition, the prediction of the person, the parameters' medians,
/// the evaluations.
fn compare_section(
    w: &mut String,
    table: &Table,
    prediction: &Prediction,
    other: &Table,
    other_settings: &Settings,
) -> Result<(), Failure> {
    let ids: std::collections::BTreeSet<&str> = other.rows.iter().map(|r| r.info.trial()).collect();
    let mine: Vec<Row> = table
        .rows
        .iter()
        .filter(|r| ids.contains(r.info.trial()))
        .cloned()
        .collect();
    let theirs = &other.rows;
    let p_mine = stats::predict(&settings_of(table, &other_settings.data), &mine)?;
    let p_theirs = stats::predict(other_settings, theirs)?;
    let _ = writeln!(
        w,
        "## Against the template `{}`\n\n\
         The same {} trials fitted with `{}` (at most {} evaluations), beside this report's fits of them \
         (`{}`; over all {} trials its prediction ratio is {:.3}, its simulations' {:.3}).\n",
        other.template,
        theirs.len(),
        other.template,
        other.max_evaluations,
        table.template,
        table.rows.len(),
        prediction.expected_ratio(),
        prediction.ratio()
    );
    let _ = writeln!(
        w,
        "| | `{}` | `{}` |\n|---|---|---|",
        table.template, other.template
    );
    side_by_side(w, &mine, theirs, (&p_mine, &p_theirs));
    compare_parameters(w, &mine, theirs);
    compare_verdict(
        w,
        table,
        other,
        &mine,
        (p_mine.expected_ratio(), p_theirs.expected_ratio()),
    );
    Ok(())
}

/// `"k of n"`: of the `n` rows of `rows` in condition `c`, the `k` within every target.
pub(super) fn share_within(rows: &[Row], c: &str) -> String {
    let rs: Vec<&Row> = rows.iter().filter(|r| r.info.condition() == c).collect();
    format!(
        "{} of {}",
        rs.iter().filter(|r| r.all_within()).count(),
        rs.len()
    )
}

/// The rows two sets of fits of the same trials share in a side-by-side table (`mine` and
/// their prediction `pm` in the first column, `theirs` and `pt` in the second): the share
/// within every target per condition, the prediction ratio, the condition effects on mean
/// velocity beside the recordings', the prediction runs that fell.
pub(super) fn side_by_side(
    w: &mut String,
    mine: &[Row],
    theirs: &[Row],
    (pm, pt): (&Prediction, &Prediction),
) {
    for c in CONDITIONS {
        let share = |rows: &[Row]| share_within(rows, c);
        let _ = writeln!(
            w,
            "| within every target, {c} | {} | {} |",
            share(mine),
            share(theirs)
        );
    }
    let _ = writeln!(
        w,
        "| prediction ratio ({} groups), the model's expectation | {:.3} | {:.3} |\n\
         | prediction ratio, each simulation | {:.3} | {:.3} |",
        pt.groups,
        pm.expected_ratio(),
        pt.expected_ratio(),
        pm.ratio(),
        pt.ratio()
    );
    for e in Effect::ALL {
        let _ = writeln!(
            w,
            "| mean velocity {} (recordings {:.2}) | {:.2} | {:.2} |",
            e.label(),
            stats::velocity_ratio(mine, e, false),
            stats::velocity_ratio(mine, e, true),
            stats::velocity_ratio(theirs, e, true)
        );
    }
    let _ = writeln!(
        w,
        "| prediction simulations that fell | {} of {} | {} of {} |",
        pm.fallen,
        pm.groups * PREDICTION_SEEDS.len(),
        pt.fallen,
        pt.groups * PREDICTION_SEEDS.len()
    );
}

/// The mean of the fits' evaluations.
pub(super) fn mean_evaluations(rows: &[Row]) -> f64 {
    rows.iter().map(|r| r.evaluations as f64).sum::<f64>() / rows.len().max(1) as f64
}

/// The rows of the comparison's table: evaluations and the parameters' medians.
fn compare_parameters(w: &mut String, mine: &[Row], theirs: &[Row]) {
    let _ = writeln!(
        w,
        "| objective evaluations per fit, mean | {:.0} | {:.0} |",
        mean_evaluations(mine),
        mean_evaluations(theirs)
    );
    for (k, p) in PARAMS.iter().enumerate() {
        let med = |rows: &[Row]| {
            significant(stats::median(
                &rows.iter().map(|r| r.values[k]).collect::<Vec<_>>(),
            ))
        };
        let _ = writeln!(
            w,
            "| {} [{}], median | {} | {} |",
            p.name,
            p.unit,
            med(mine),
            med(theirs)
        );
    }
}

/// The comparison in words: the shares within target, which predicts the person better
/// (`a`: this report's template's prediction ratio, `b`: the other's).
fn compare_verdict(w: &mut String, table: &Table, other: &Table, mine: &[Row], (a, b): (f64, f64)) {
    let within = |rows: &[Row]| rows.iter().filter(|r| r.all_within()).count();
    let verdict = if (b / a - 1.0).abs() <= 0.05 {
        "as well as (within 5 %)"
    } else if b < a {
        "better than"
    } else {
        "worse than"
    };
    let _ = writeln!(
        w,
        "\nIn words: on these {} trials the fits of `{}` are within every target in {} and those of `{}` in {}; \
         the fitted `{}` predicts the person's next trials {verdict} the fitted `{}` (ratio of the expectations {b:.3} against {a:.3}).\n",
        other.rows.len(),
        table.template,
        within(mine),
        other.template,
        within(&other.rows),
        other.template,
        table.template,
    );
}

/// Mean velocity of the fitted model against the recording's, one dot per trial, by
/// condition, with the identity line.
fn velocity_figure(path: &Path, rows: &[Row]) -> Result<(), Failure> {
    let v: Vec<f64> = rows
        .iter()
        .flat_map(|r| [r.recording[1], r.model[1]])
        .collect();
    let (lo, hi) = v
        .iter()
        .filter(|x| x.is_finite() && **x > 0.0)
        .fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(*x), b.max(*x)));
    let identity = ("model = recording".to_string(), vec![(lo, lo), (hi, hi)]);
    let markers: Vec<plots::Series> = CONDITIONS
        .iter()
        .map(|c| {
            (
                c.to_string(),
                rows.iter()
                    .filter(|r| r.info.condition() == *c)
                    .map(|r| (r.recording[1], r.model[1]))
                    .collect(),
            )
        })
        .collect();
    plots::xy_with_markers(
        path,
        "Mean velocity of the AP COP: fitted model against recording",
        "recording [mm/s]",
        "fitted model [mm/s]",
        &[identity],
        &markers,
        true,
    )
}

/// The settings a table was fitted with, for the report's prediction (the data set's
/// directory is the caller's).
pub fn settings_of(table: &Table, data: &Path) -> Settings {
    Settings {
        data: data.to_path_buf(),
        template: table.template.clone().into(),
        seeds: table.seeds,
        max_evaluations: table.max_evaluations,
        method: table.method,
        start: table.start,
    }
}
