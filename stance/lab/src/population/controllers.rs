//! The report's section setting three or more templates' fits of the same trials side by side
//! (`--compare A --compare B`): LQG, the MPC with the angles to the fourth and chapter 7's MPC
//! with the COP to the fourth, in the shipped reports. Per template, on the trials every table
//! has: the fits within every target per condition, the prediction of the person's next trials
//! (the expectation and each simulation, overall and per condition), the prediction runs that
//! fell with seeds the fits never saw, the fits with a parameter at a bound of its search, the
//! parameters' medians; then in words which template predicts the person best and in how many
//! of the four conditions it does.

use super::document::{mean_evaluations, settings_of, share_within, significant};
use super::stats::{self, CONDITIONS, PREDICTION_SEEDS, Prediction};
use super::{Row, Table};
use crate::fit::PARAMS;
use stance_loop::core::Failure;
use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::Path;

/// A fitted value within this factor of a bound of its search is "at the bound" (the search
/// ran into its box: the value is a limit, not an estimate).
const AT_BOUND: f64 = 1.02;

/// The rows of `t` on the trials `ids`, in `t`'s order.
fn on(t: &Table, ids: &BTreeSet<String>) -> Vec<Row> {
    t.rows
        .iter()
        .filter(|r| ids.contains(r.info.trial()))
        .cloned()
        .collect()
}

/// How many of `rows` have a parameter within [`AT_BOUND`] of a bound of its search.
fn at_a_bound(rows: &[Row]) -> usize {
    rows.iter()
        .filter(|r| {
            // A relative parameter is a factor on the template's values, its bounds factors too.
            PARAMS
                .iter()
                .zip(&r.values)
                .any(|(p, &v)| v <= p.lo * AT_BOUND || v >= p.hi / AT_BOUND)
        })
        .count()
}

/// Writes the section for `table` and `others` (two or more), each template's fitted models
/// simulated for the prediction from the data set in `data`.
pub fn section(
    w: &mut String,
    table: &Table,
    others: &[Table],
    data: &Path,
) -> Result<(), Failure> {
    let all: Vec<&Table> = std::iter::once(table).chain(others).collect();
    let mut ids: BTreeSet<String> = table
        .rows
        .iter()
        .map(|r| r.info.trial().to_string())
        .collect();
    for t in others {
        let theirs: BTreeSet<String> = t.rows.iter().map(|r| r.info.trial().to_string()).collect();
        ids = ids.intersection(&theirs).cloned().collect();
    }
    let rows: Vec<Vec<Row>> = all.iter().map(|t| on(t, &ids)).collect();
    let predictions: Vec<Prediction> = all
        .iter()
        .zip(&rows)
        .map(|(t, r)| stats::predict(&settings_of(t, data), r))
        .collect::<Result<_, _>>()?;
    let names: Vec<String> = all.iter().map(|t| format!("`{}`", t.template)).collect();
    let _ = writeln!(
        w,
        "## {} controllers side by side\n\n\
         The {} trials every table has, fitted with each template. The prediction is that of the \
         sections above: the fit of a person's first trial in a condition against their next trials \
         (the model's expectation over {} seeds it was not fitted on, and each simulation on its own), \
         as a ratio to the person's own first trial; a simulation that falls predicts nothing. A fit \
         \"at a bound\" has a parameter within a factor {AT_BOUND} of the end of its search range.\n",
        all.len(),
        ids.len(),
        PREDICTION_SEEDS.len(),
    );
    let _ = writeln!(w, "| | {} |", names.join(" | "));
    let _ = writeln!(w, "|---|{}", "---|".repeat(all.len()));
    let row = |w: &mut String, label: &str, cells: Vec<String>| {
        let _ = writeln!(w, "| {label} | {} |", cells.join(" | "));
    };
    for c in CONDITIONS {
        row(
            w,
            &format!("within every target, {c}"),
            rows.iter().map(|r| share_within(r, c)).collect(),
        );
    }
    let groups = predictions[0].groups;
    row(
        w,
        &format!("prediction ratio ({groups} groups), the model's expectation"),
        predictions
            .iter()
            .map(|p| format!("{:.3}", p.expected_ratio()))
            .collect(),
    );
    row(
        w,
        "prediction ratio, each simulation",
        predictions
            .iter()
            .map(|p| format!("{:.3}", p.ratio()))
            .collect(),
    );
    for c in CONDITIONS {
        row(
            w,
            &format!("prediction ratio, the expectation, {c}"),
            predictions
                .iter()
                .map(|p| {
                    p.per_condition
                        .iter()
                        .find(|(pc, _)| pc == c)
                        .map_or("–".into(), |(_, d)| format!("{:.3}", d.expected_ratio()))
                })
                .collect(),
        );
    }
    row(
        w,
        "prediction simulations that fell (unseen seeds)",
        predictions
            .iter()
            .map(|p| format!("{} of {}", p.fallen, p.groups * PREDICTION_SEEDS.len()))
            .collect(),
    );
    row(
        w,
        "fits with a parameter at a bound of its search",
        rows.iter()
            .map(|r| format!("{} of {}", at_a_bound(r), r.len()))
            .collect(),
    );
    row(
        w,
        "objective evaluations per fit, mean",
        rows.iter()
            .map(|r| format!("{:.0}", mean_evaluations(r)))
            .collect(),
    );
    for (k, p) in PARAMS.iter().enumerate() {
        row(
            w,
            &format!("{} [{}], median", p.name, p.unit),
            rows.iter()
                .map(|r| {
                    significant(stats::median(
                        &r.iter().map(|x| x.values[k]).collect::<Vec<_>>(),
                    ))
                })
                .collect(),
        );
    }
    verdict(w, &names, &rows, &predictions);
    Ok(())
}

/// The comparison in words: the template whose expectation predicts the person best overall,
/// in how many conditions it is also the best, how many fits of each are within every target
/// and how many prediction runs fell.
fn verdict(w: &mut String, names: &[String], rows: &[Vec<Row>], predictions: &[Prediction]) {
    let overall: Vec<f64> = predictions.iter().map(Prediction::expected_ratio).collect();
    let best = (0..overall.len())
        .min_by(|&a, &b| overall[a].total_cmp(&overall[b]))
        .expect("two or more");
    let second = (0..overall.len())
        .filter(|&i| i != best)
        .min_by(|&a, &b| overall[a].total_cmp(&overall[b]))
        .expect("two or more");
    let per_condition = |i: usize, c: &str| {
        predictions[i]
            .per_condition
            .iter()
            .find(|(pc, _)| pc == c)
            .map_or(f64::INFINITY, |(_, d)| d.expected_ratio())
    };
    let wins = CONDITIONS
        .iter()
        .filter(|c| (0..overall.len()).all(|i| per_condition(best, c) <= per_condition(i, c)))
        .count();
    let within: Vec<String> = names
        .iter()
        .zip(rows)
        .map(|(n, r)| format!("{n} {}", r.iter().filter(|x| x.all_within()).count()))
        .collect();
    let margin = overall[second] / overall[best] - 1.0;
    let sure = if margin <= 0.05 {
        "; the margin is within 5 %: on these trials the two are not told apart"
    } else if wins * 2 > CONDITIONS.len() {
        ""
    } else {
        "; it is not the best in most conditions: the order is not firm"
    };
    let _ = writeln!(
        w,
        "\nIn words: within every target, of {} trials: {}. The fitted {} predicts the person's next \
         trials best (expectation ratio {:.3}; next {} at {:.3}, {:.0} % more), the best in {wins} of \
         the {} conditions{sure}. Prediction runs that fell: {}.\n",
        rows[0].len(),
        within.join(", "),
        names[best],
        overall[best],
        names[second],
        overall[second],
        100.0 * margin,
        CONDITIONS.len(),
        names
            .iter()
            .zip(predictions)
            .map(|(n, p)| format!("{n} {}", p.fallen))
            .collect::<Vec<_>>()
            .join(", "),
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn root() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
    }

    /// The committed table `name` on subjects 1 and 3, eyes open on a firm surface (6 trials, 2
    /// prediction groups), its template made absolute (the test runs in the crate's folder).
    fn subset(name: &str) -> Table {
        let mut t = Table::load(&root().join("docs").join(name)).unwrap();
        t.rows.retain(|r| {
            ["1", "3"].contains(&r.info.get("subject")) && r.info.condition() == "Open/Firm"
        });
        assert_eq!(t.rows.len(), 6, "{name}");
        t.template = root().join(&t.template).display().to_string();
        t
    }

    /// Three committed tables of the same trials side by side (the LQG fits, the MPC's and the
    /// Whittle fits, standing in for three controllers): one column per table in the given
    /// order, each column's prediction that of its own table (against `stats::predict` of it
    /// alone), and the verdict naming the template whose expectation ratio is lowest.
    #[test]
    fn the_side_by_side_section_has_a_column_per_table_and_names_the_best() {
        let data = root().join("data/population");
        let (lqg, mpc, whittle) = (
            subset("population.json"),
            subset("population-mpc.json"),
            subset("population-whittle.json"),
        );
        let mut w = String::new();
        section(&mut w, &lqg, &[mpc.clone(), whittle.clone()], &data).unwrap();
        assert!(w.starts_with("## 3 controllers side by side\n"), "{w}");
        let all = [&lqg, &mpc, &whittle];
        let ratios: Vec<f64> = all
            .iter()
            .map(|t| {
                stats::predict(&settings_of(t, &data), &t.rows)
                    .unwrap()
                    .expected_ratio()
            })
            .collect();
        let want = format!(
            "| prediction ratio (2 groups), the model's expectation | {:.3} | {:.3} | {:.3} |",
            ratios[0], ratios[1], ratios[2]
        );
        assert!(w.contains(&want), "{want}\n{w}");
        let within: Vec<usize> = all
            .iter()
            .map(|t| t.rows.iter().filter(|r| r.all_within()).count())
            .collect();
        let want = format!(
            "| within every target, Open/Firm | {} of 6 | {} of 6 | {} of 6 |",
            within[0], within[1], within[2]
        );
        assert!(w.contains(&want), "{want}\n{w}");
        let best = (0..3)
            .min_by(|&a, &b| ratios[a].total_cmp(&ratios[b]))
            .unwrap();
        let want = format!(
            "The fitted `{}` predicts the person's next trials best",
            all[best].template
        );
        assert!(w.contains(&want), "{want}\n{w}");
    }
}
