//! `POPULATION.md`'s identifiability section: the Whittle fits of the same trials
//! (`stance fit DIR --method whittle`, [`crate::fit::whittle`]) beside the measures fits, what
//! one minute of sway pins of each parameter (Fisher standard errors, refits from other
//! starts, correlations), and which of the two methods predicts the person better.

use super::stats::{self, Prediction};
use super::{Row, Settings, Table};
use crate::fit::PARAMS;
use crate::fit::whittle::{REFITS, WHITTLE_MAX_HZ};
use stance_loop::core::Failure;
use std::fmt::Write as _;

/// Short names of the parameters, in [`PARAMS`] order, for the correlation matrix.
const SHORT: [&str; 7] = ["σ_e", "τ_e", "r_u", "r_rate", "τ_a", "σ_d", "τ_d"];

/// A standard error "pins" a parameter when one standard error is at most this factor.
const PINNED_FACTOR: f64 = 2.0;

fn significant(v: f64) -> String {
    if !v.is_finite() {
        return "–".into();
    }
    format!("{v:.3}")
}

/// The section, from the measures fits `table` (its `prediction`) and the Whittle fits
/// `whittle` of the same data set.
pub(super) fn section(
    w: &mut String,
    table: &Table,
    prediction: &Prediction,
    whittle: &Table,
    settings: &Settings,
) -> Result<(), Failure> {
    let ids: std::collections::BTreeSet<&str> =
        whittle.rows.iter().map(|r| r.info.trial()).collect();
    let mine: Vec<Row> = table
        .rows
        .iter()
        .filter(|r| ids.contains(r.info.trial()))
        .cloned()
        .collect();
    let theirs = &whittle.rows;
    let p_mine = if mine.len() == table.rows.len() {
        prediction.clone()
    } else {
        stats::predict(settings, &mine)?
    };
    let p_whittle = stats::predict(
        &super::document::settings_of(whittle, &settings.data),
        theirs,
    )?;
    let _ = writeln!(
        w,
        "## How well one minute pins each parameter, and a second fit method\n\n\
         The same {} trials fitted a second way, `stance fit DIR --method whittle`: the template's parameters that \
         maximise the Whittle likelihood of the trial's COP periodogram (Hann taper, the Fourier frequencies up to \
         {WHITTLE_MAX_HZ} Hz) under the analytic spectrum of the linearised closed loop (body, delays, activation, \
         Kalman filter with prediction, LQ gain and every noise source, in the z-domain; no simulation). Its Fisher \
         information gives each parameter's standard error, as a factor on the parameter (×1.2: one standard error \
         is 20 %), and their correlations; {REFITS} refits from other starts (each log parameter moved by ±1: the \
         first {REFITS} starts of `--start`'s design at which the linearised loop has a spectrum{}) show whether the \
         likelihood has one optimum. The Whittle fit's model is then simulated with the measures fit's \
         seeds and judged on the same targets, and its first-trial fits predict the person as above.\n",
        theirs.len(),
        skipped_starts(theirs),
    );
    methods_table(w, &mine, theirs, (&p_mine, &p_whittle));
    parameters_table(w, &mine, theirs);
    correlations(w, theirs);
    verdict(w, theirs, (&p_mine, &p_whittle));
    Ok(())
}

/// Which of the design's first starts the refits skipped (the loop has no spectrum there), and
/// in how many trials: `", start 3 skipped in 108 trials"`, or nothing.
fn skipped_starts(rows: &[Row]) -> String {
    let mut skipped = std::collections::BTreeMap::<usize, usize>::new();
    for r in rows.iter().filter_map(|r| r.identifiability.as_ref()) {
        let last = r.other_starts.last().map_or(0, |l| l + 1);
        for s in (0..last).filter(|s| !r.other_starts.contains(s)) {
            *skipped.entry(s).or_default() += 1;
        }
    }
    skipped
        .iter()
        .map(|(s, n)| format!(", start {} skipped in {n} trials", s + 1))
        .collect()
}

/// The two methods side by side.
fn methods_table(
    w: &mut String,
    mine: &[Row],
    theirs: &[Row],
    (pm, pw): (&Prediction, &Prediction),
) {
    let _ = writeln!(w, "| | measures fit | Whittle fit |\n|---|---|---|");
    super::document::side_by_side(w, mine, theirs, (pm, pw));
    let _ = writeln!(
        w,
        "| evaluations per fit, mean (a simulation of 2 seeds; a spectrum) | {:.0} | {:.0} |\n",
        super::document::mean_evaluations(mine),
        super::document::mean_evaluations(theirs)
    );
}

/// Per parameter: the Whittle standard errors, the refits' spread, the two methods' values.
fn parameters_table(w: &mut String, mine: &[Row], theirs: &[Row]) {
    let _ = writeln!(
        w,
        "Per parameter, over the Whittle fits: the median standard error (as a factor) of the fits that have one; how \
         many fits pin it to a factor {PINNED_FACTOR} or better, how many leave it unpinned (a direction the \
         information does not see) or at a bound of the search; the median of the largest spread of the refits that \
         reach the best likelihood within ½; and how far the two methods' values of the same trial lie apart (median \
         factor).\n\n\
         | parameter | SE factor, median | pinned to ×{PINNED_FACTOR} | not pinned | at a bound | refit spread, median factor | Whittle vs measures, median factor | Whittle median | measures median |\n\
         |---|---|---|---|---|---|---|---|---|"
    );
    let by_trial: std::collections::BTreeMap<&str, &Row> =
        mine.iter().map(|r| (r.info.trial(), r)).collect();
    for (k, p) in PARAMS.iter().enumerate() {
        let ids: Vec<_> = theirs
            .iter()
            .filter_map(|r| r.identifiability.as_ref())
            .collect();
        let se: Vec<f64> = ids
            .iter()
            .filter(|i| !i.at_bound[k])
            .filter_map(|i| i.se_log[k])
            .map(f64::exp)
            .collect();
        let pinned = se.iter().filter(|f| **f <= PINNED_FACTOR).count();
        let at_bound = ids.iter().filter(|i| i.at_bound[k]).count();
        let unpinned = ids.len() - se.len() - at_bound;
        let spread: Vec<f64> = ids.iter().map(|i| i.refit_spread_log[k].exp()).collect();
        let apart: Vec<f64> = theirs
            .iter()
            .filter_map(|r| {
                by_trial
                    .get(r.info.trial())
                    .map(|m| (r.values[k] / m.values[k]).ln().abs().exp())
            })
            .collect();
        let med =
            |rows: &[Row]| stats::median(&rows.iter().map(|r| r.values[k]).collect::<Vec<_>>());
        let _ = writeln!(
            w,
            "| {} [{}] | ×{} | {pinned} | {unpinned} | {at_bound} | ×{} | ×{} | {} | {} |",
            p.name,
            p.unit,
            significant(stats::median(&se)),
            significant(stats::median(&spread)),
            significant(stats::median(&apart)),
            significant(med(theirs)),
            significant(med(mine)),
        );
    }
    w.push('\n');
}

/// The median over the fits of each pair's correlation.
fn correlations(w: &mut String, theirs: &[Row]) {
    let k = PARAMS.len();
    let mats: Vec<&Vec<Option<f64>>> = theirs
        .iter()
        .filter_map(|r| r.identifiability.as_ref()?.correlation.as_ref())
        .collect();
    let _ = writeln!(
        w,
        "Correlations of the parameters' logs from the Fisher information, the median over the {} fits that have them \
         ({}).\n",
        mats.len(),
        PARAMS
            .iter()
            .zip(SHORT)
            .map(|(p, s)| format!("{s}: {}", p.name))
            .collect::<Vec<_>>()
            .join(", ")
    );
    triangle(w, &|i, j| {
        let v: Vec<f64> = mats.iter().filter_map(|m| m[i * k + j]).collect();
        stats::median(&v)
    });
}

/// A lower-triangular matrix of the parameters (short names), `cell(i, j)` below the
/// diagonal.
pub(super) fn triangle(w: &mut String, cell: &dyn Fn(usize, usize) -> f64) {
    let k = PARAMS.len();
    let _ = writeln!(w, "| | {} |", SHORT.join(" | "));
    let _ = writeln!(w, "|---|{}", "---|".repeat(k));
    for i in 0..k {
        let mut line = format!("| {} |", SHORT[i]);
        for j in 0..k {
            if j >= i {
                line += " |";
                continue;
            }
            let _ = write!(line, " {} |", significant(cell(i, j)));
        }
        let _ = writeln!(w, "{line}");
    }
    w.push('\n');
}

/// The section's answer in words.
fn verdict(w: &mut String, theirs: &[Row], (pm, pw): (&Prediction, &Prediction)) {
    let ids: Vec<_> = theirs
        .iter()
        .filter_map(|r| r.identifiability.as_ref())
        .collect();
    let (mut well, mut poorly) = (Vec::new(), Vec::new());
    for (k, p) in PARAMS.iter().enumerate() {
        let pinned = ids
            .iter()
            .filter(|i| !i.at_bound[k] && i.se_log[k].is_some_and(|s| s.exp() <= PINNED_FACTOR))
            .count();
        if 2 * pinned > ids.len() {
            well.push(p.name);
        } else {
            poorly.push(p.name);
        }
    }
    let single = ids
        .iter()
        .filter(|i| i.refits_at_best == i.refits.len())
        .count();
    let (a, b) = (pm.expected_ratio(), pw.expected_ratio());
    let better = if (b / a - 1.0).abs() <= 0.05 {
        "as well as (within 5 %)"
    } else if b < a {
        "better than"
    } else {
        "worse than"
    };
    let rest = if poorly.is_empty() {
        String::new()
    } else {
        format!(
            "; {} {} not",
            poorly.join(", "),
            if poorly.len() == 1 { "is" } else { "are" }
        )
    };
    let _ = writeln!(
        w,
        "In words: one minute of AP sway pins {} to a factor {PINNED_FACTOR} in most fits{rest}. \
         In {single} of {} fits every refit from another start reaches the same likelihood. The Whittle fit predicts \
         the person's next trials {better} the measures fit (ratio of the expectations {b:.3} against {a:.3}).\n",
        if well.is_empty() {
            "no parameter".to_string()
        } else {
            well.join(", ")
        },
        ids.len(),
    );
}
