//! `POPULATION.md`'s section on the measures fit's refits: the same trials fitted again from
//! other starts and with other seeds (`stance fit DIR --start k`), how far each parameter
//! moves between the fit and its refits, how the moves correlate, and whether the refits
//! still meet the targets and predict the person as the fit does.

use super::stats::{self, CONDITIONS, Prediction};
use super::{Row, Settings, Table};
use crate::fit::{PARAMS, REFIT_SEED_STRIDE};
use stance_loop::core::Failure;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// A parameter is pinned in a trial when no refit moves it by more than this factor.
const PINNED_FACTOR: f64 = 2.0;

/// A trial's fit and its refits, in the refit tables' order.
type Paired<'a> = (&'a Row, Vec<&'a Row>);

/// A trial's fit and the log moves of its refits within every target.
type Moves<'a> = (&'a Row, Vec<Vec<f64>>);

/// Per trial of `table` that every refit table has: the fit and its refits.
fn pairs<'a>(table: &'a Table, refits: &'a [Table]) -> Vec<Paired<'a>> {
    let by_trial: Vec<BTreeMap<&str, &Row>> = refits
        .iter()
        .map(|t| t.rows.iter().map(|r| (r.info.trial(), r)).collect())
        .collect();
    table
        .rows
        .iter()
        .filter_map(|fit| {
            let rs: Option<Vec<&Row>> = by_trial
                .iter()
                .map(|t| t.get(fit.info.trial()).copied())
                .collect();
            Some((fit, rs?))
        })
        .collect()
}

/// Per trial of [`pairs`] with a refit within every target: the log moves `ln(refit / fit)`
/// of each such refit. A refit outside the targets has not found the fit's optimum again (its
/// search stopped elsewhere): its distance from the fit measures the search, not what the
/// trial pins, so it is left out (and counted).
fn moves<'a>(pairs: &[Paired<'a>]) -> Vec<Moves<'a>> {
    pairs
        .iter()
        .filter_map(|(fit, refits)| {
            let ms: Vec<Vec<f64>> = refits
                .iter()
                .filter(|r| r.all_within())
                .map(|r| {
                    r.values
                        .iter()
                        .zip(&fit.values)
                        .map(|(a, b)| (a / b).ln())
                        .collect()
                })
                .collect();
            (!ms.is_empty()).then_some((*fit, ms))
        })
        .collect()
}

/// Pearson's correlation of `a` and `b`.
fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma).powi(2);
        sbb += (y - mb).powi(2);
    }
    sab / (saa * sbb).sqrt()
}

/// The section, from the fits `table` (its `prediction`) and the refit tables `refits`.
pub(super) fn section(
    w: &mut String,
    table: &Table,
    prediction: &Prediction,
    refits: &[Table],
    settings: &Settings,
) -> Result<(), Failure> {
    let paired = pairs(table, refits);
    let trials = moves(&paired);
    let starts: Vec<String> = refits.iter().map(|t| t.start.to_string()).collect();
    let kept: usize = trials.iter().map(|(_, m)| m.len()).sum();
    let _ = writeln!(
        w,
        "## The measures fit from other starts and other seeds\n\n\
         The same {} trials fitted again {} times, `stance fit DIR --start k` (k = {}): each search starts from the \
         template's values with every log parameter moved by ±1 (a factor e; `--start 2j − 1` and `--start 2j` are each other's mirror, \
         so together they move every parameter both ways; the design of the Whittle fit's other starts) and simulates other random numbers (seeds from the template's + {REFIT_SEED_STRIDE} k). A parameter's \
         spread in a trial is the largest factor between the fit's value and a refit's, over the refits within every \
         target (a refit outside them has not found the fit's optimum again: its search stopped elsewhere, which says \
         how far the search reaches, not what the trial pins; the table below counts them); a trial pins it when that \
         is at most ×{PINNED_FACTOR}. {kept} of the {} refits are within every target, and {} of the {} trials have at \
         least one.\n",
        table.rows.len(),
        refits.len(),
        starts.join(", "),
        refits.iter().map(|t| t.rows.len()).sum::<usize>(),
        trials.len(),
        table.rows.len(),
    );
    spread_table(w, &trials);
    correlations(w, &trials);
    let predictions = refits
        .iter()
        .map(|t| stats::predict(&super::document::settings_of(t, &settings.data), &t.rows))
        .collect::<Result<Vec<_>, _>>()?;
    targets_table(w, table, prediction, refits, &predictions);
    verdict(
        w,
        (&paired, &trials),
        table,
        prediction,
        refits,
        &predictions,
    );
    Ok(())
}

/// Per trial and parameter, the largest |log move| over the refits.
fn spread(moves: &[Vec<f64>], k: usize) -> f64 {
    moves.iter().map(|m| m[k].abs()).fold(0.0, f64::max)
}

fn spread_table(w: &mut String, trials: &[Moves<'_>]) {
    let _ = writeln!(
        w,
        "| parameter | spread, median factor | first quartile | third quartile | trials pinned to ×{PINNED_FACTOR} |\n\
         |---|---|---|---|---|"
    );
    for (k, p) in PARAMS.iter().enumerate() {
        let s: Vec<f64> = trials.iter().map(|(_, m)| spread(m, k).exp()).collect();
        let q = stats::quartiles(&s);
        let pinned = s.iter().filter(|f| **f <= PINNED_FACTOR).count();
        let _ = writeln!(
            w,
            "| {} [{}] | ×{:.2} | ×{:.2} | ×{:.2} | {pinned} of {} |",
            p.name,
            p.unit,
            q.median,
            q.q1,
            q.q3,
            s.len()
        );
    }
    w.push('\n');
}

/// Correlations of the log moves, pooled over trials and refits.
fn correlations(w: &mut String, trials: &[Moves<'_>]) {
    let k = PARAMS.len();
    let column = |i: usize| -> Vec<f64> {
        trials
            .iter()
            .flat_map(|(_, ms)| ms.iter().map(move |m| m[i]))
            .collect()
    };
    let cols: Vec<Vec<f64>> = (0..k).map(column).collect();
    let _ = writeln!(
        w,
        "Correlations of the refits' log moves from the fit, pooled over the trials and refits ({} moves): the \
         directions in which the measures fit trades one parameter for another.\n",
        cols[0].len()
    );
    super::identify::triangle(w, &|i, j| correlation(&cols[i], &cols[j]));
}

fn targets_table(
    w: &mut String,
    table: &Table,
    prediction: &Prediction,
    refits: &[Table],
    predictions: &[Prediction],
) {
    let header: Vec<String> = refits
        .iter()
        .map(|t| format!("refit `--start {}`", t.start))
        .collect();
    let _ = writeln!(
        w,
        "| | fit | {} |\n|---|---|{}",
        header.join(" | "),
        "---|".repeat(refits.len())
    );
    let share = super::document::share_within;
    for c in CONDITIONS {
        let cells: Vec<String> = refits.iter().map(|t| share(&t.rows, c)).collect();
        let _ = writeln!(
            w,
            "| within every target, {c} | {} | {} |",
            share(&table.rows, c),
            cells.join(" | ")
        );
    }
    let ratios = |f: &dyn Fn(&Prediction) -> f64| -> String {
        predictions
            .iter()
            .map(|p| format!("{:.3}", f(p)))
            .collect::<Vec<_>>()
            .join(" | ")
    };
    let _ = writeln!(
        w,
        "| prediction ratio, the model's expectation | {:.3} | {} |\n\
         | prediction ratio, each simulation | {:.3} | {} |",
        prediction.expected_ratio(),
        ratios(&|p| p.expected_ratio()),
        prediction.ratio(),
        ratios(&|p| p.ratio()),
    );
    let objective = |rows: &[Row]| {
        let o: Vec<f64> = rows.iter().map(|r| r.objective).collect();
        format!("{:.3}", stats::median(&o))
    };
    let objectives: Vec<String> = refits.iter().map(|t| objective(&t.rows)).collect();
    let _ = writeln!(
        w,
        "| objective at the end of the search, median | {} | {} |",
        objective(&table.rows),
        objectives.join(" | ")
    );
    let means: Vec<String> = refits
        .iter()
        .map(|t| format!("{:.0}", super::document::mean_evaluations(&t.rows)))
        .collect();
    let _ = writeln!(
        w,
        "| objective evaluations per fit, mean | {:.0} | {} |\n",
        super::document::mean_evaluations(&table.rows),
        means.join(" | ")
    );
}

/// `paired` and `trials` are [`pairs`] and [`moves`] of `table` and `refits`.
fn verdict(
    w: &mut String,
    (paired, trials): (&[Paired<'_>], &[Moves<'_>]),
    table: &Table,
    prediction: &Prediction,
    refits: &[Table],
    predictions: &[Prediction],
) {
    let (mut pinned, mut loose) = (Vec::new(), Vec::new());
    for (k, p) in PARAMS.iter().enumerate() {
        let n = trials
            .iter()
            .filter(|(_, m)| spread(m, k).exp() <= PINNED_FACTOR)
            .count();
        if 2 * n > trials.len() {
            pinned.push(p.name);
        } else {
            loose.push(p.name);
        }
    }
    let within = |rows: &[Row]| rows.iter().filter(|r| r.all_within()).count();
    let refit_within: Vec<String> = refits
        .iter()
        .map(|t| format!("{} of {}", within(&t.rows), t.rows.len()))
        .collect();
    let refit_ratios: Vec<String> = predictions
        .iter()
        .map(|p| format!("{:.3}", p.expected_ratio()))
        .collect();
    let _ = writeln!(
        w,
        "In words: from other starts and seeds the measures fit finds {} again within a factor {PINNED_FACTOR} in most \
         trials; {} it does not. The refits are within every target in {} trials (the fit: {} of {}) and predict \
         the person with ratios {} (the fit: {:.3}).\n",
        if pinned.is_empty() {
            "no parameter".to_string()
        } else {
            pinned.join(", ")
        },
        if loose.is_empty() {
            "none".to_string()
        } else {
            loose.join(", ")
        },
        refit_within.join(", "),
        within(&table.rows),
        table.rows.len(),
        refit_ratios.join(", "),
        prediction.expected_ratio(),
    );
    let missed: Vec<(&Row, &Row)> = paired
        .iter()
        .flat_map(|(f, rs)| rs.iter().map(move |r| (*r, *f)))
        .filter(|(r, _)| !r.all_within())
        .collect();
    if !missed.is_empty() {
        let higher = missed
            .iter()
            .filter(|(r, f)| r.objective > f.objective)
            .count();
        let _ = writeln!(
            w,
            "Of the {} refits outside the targets, {higher} ended at a higher objective than the fit's of the same \
             trial: their searches stopped short of the fit's optimum, so the measures fit's search is local and where \
             it starts matters.\n",
            missed.len()
        );
    }
}

#[cfg(test)]
mod tests {
    use super::{Row, Table, correlation, moves, pairs};
    use crate::population::TrialInfo;

    fn row(trial: &str, values: [f64; 7], model_rms: f64) -> Row {
        let recording = [10.0, 20.0, 100.0, 0.8, 0.05, 1.0];
        let mut model = recording;
        model[0] = model_rms;
        Row {
            info: TrialInfo {
                columns: vec![("trial".into(), trial.into())],
            },
            recording,
            model,
            values: values.to_vec(),
            objective: 0.0,
            evaluations: 0,
            elapsed_s: 0.0,
            identifiability: None,
        }
    }

    fn table(start: usize, rows: Vec<Row>) -> Table {
        Table {
            template: String::new(),
            seeds: 2,
            max_evaluations: 10,
            method: Default::default(),
            start,
            parameters: Vec::new(),
            rows,
        }
    }

    #[test]
    fn the_moves_leave_out_refits_outside_the_targets_and_trials_without_any() {
        let one = [1.0; 7];
        let fit = table(
            0,
            vec![
                row("A", one, 10.0),
                row("B", one, 10.0),
                row("C", one, 10.0),
                row("D", one, 10.0),
            ],
        );
        let e = std::f64::consts::E;
        // A: both refits within (RMS 11 of 10, inside ±25 %); B: the second outside (RMS 20);
        // C: both outside; D, missing from the first refit table, is left out too.
        let r1 = table(
            1,
            vec![
                row("A", [e; 7], 11.0),
                row("B", [e; 7], 9.0),
                row("C", one, 20.0),
            ],
        );
        let r2 = table(
            2,
            vec![
                row("A", [1.0 / e; 7], 10.0),
                row("B", [e * e; 7], 20.0),
                row("C", one, 2.0),
                row("D", [e; 7], 10.0),
            ],
        );
        let refits = [r1, r2];
        let paired = pairs(&fit, &refits);
        assert_eq!(paired.len(), 3, "D is in one refit table only");
        let m = moves(&paired);
        let trials: Vec<&str> = m.iter().map(|(r, _)| r.info.trial()).collect();
        assert_eq!(trials, ["A", "B"]);
        assert_eq!(m[0].1.len(), 2);
        assert!(m[0].1[0].iter().all(|z| (z - 1.0).abs() < 1e-12));
        assert!(m[0].1[1].iter().all(|z| (z + 1.0).abs() < 1e-12));
        assert_eq!(m[1].1.len(), 1, "B's second refit is outside the targets");
        assert!(m[1].1[0].iter().all(|z| (z - 1.0).abs() < 1e-12));
    }

    #[test]
    fn pearsons_correlation_of_lines_and_of_noise() {
        let a = [1.0, 2.0, 3.0, 4.0];
        assert!((correlation(&a, &[2.0, 4.0, 6.0, 8.0]) - 1.0).abs() < 1e-12);
        assert!((correlation(&a, &[-1.0, -2.0, -3.0, -4.0]) + 1.0).abs() < 1e-12);
        // Orthogonal after centering: (-1.5, -0.5, 0.5, 1.5) · (1, -1, -1, 1) = 0.
        assert!(correlation(&a, &[1.0, -1.0, -1.0, 1.0]).abs() < 1e-12);
    }
}
