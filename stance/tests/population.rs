//! `stance fit DIR` on the population data set (data/population): a subset of trials fits to
//! exactly the rows of the committed table (docs/population.json, made by the README's
//! command over all 108 trials), and docs/POPULATION.md regenerates byte for byte from that
//! table; bad data sets are refused naming the file and what was expected.
#![allow(missing_docs)]

mod support;

use serde_json::Value;
use std::path::PathBuf;
use support::*;

/// `stance ARGS` run from the repository's root, as the README's commands are (the template's
/// default path, and so the table's, is relative to it).
fn at_root(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_stance"))
        .current_dir(repo_root())
        .args(args)
        .output()
        .unwrap()
}

/// The rows of a population.json, by trial.
fn rows(path: &std::path::Path) -> std::collections::BTreeMap<String, Value> {
    let v = json(path);
    v["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            let id = r["info"]["columns"]
                .as_array()
                .unwrap()
                .iter()
                .find(|c| c[0] == "trial")
                .unwrap()[1]
                .as_str()
                .unwrap()
                .to_string();
            (id, r.clone())
        })
        .collect()
}

/// Two trials (eyes open on a firm surface, eyes closed on foam: the population's extremes;
/// of each, the trial whose fit takes fewest evaluations, to keep CI short) fitted here equal
/// their rows of the committed table, value for value: the fits are deterministic, so the
/// table is the README command's and not edited.
#[test]
fn a_subset_of_trials_fits_to_the_committed_tables_rows() {
    let root = repo_root();
    let out = tmp("population-subset");
    let r = at_root(&[
        "fit",
        "data/population",
        "--trials",
        "BDS00141,BDS00065",
        "--jobs",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    ok(&r);
    let here = rows(&out.join("population.json"));
    let committed = rows(&root.join("docs/population.json"));
    assert_eq!(here.len(), 2);
    for (id, row) in &here {
        assert_eq!(Some(row), committed.get(id), "{id}");
    }
    for id in ["BDS00141", "BDS00065"] {
        assert!(out.join(format!("trials/{id}/fit.json")).exists());
        assert!(out.join(format!("trials/{id}/fitted.toml")).exists());
    }
    let csv = std::fs::read_to_string(out.join("population.csv")).unwrap();
    assert_eq!(csv.lines().count(), 3, "{csv}");
    std::fs::remove_dir_all(&out).ok();
}

/// docs/POPULATION.md and its figure, rewritten from docs/population.json, the MPC
/// template's docs/population-mpc.json, the Whittle fits' docs/population-whittle.json and
/// the refits' docs/population-start1.json and -start2.json alone (the predictions'
/// simulations included), are the committed files byte for byte.
#[test]
fn the_population_report_regenerates_byte_for_byte_from_its_table() {
    let root = repo_root();
    let out = tmp("population-report");
    let report = out.join("POPULATION.md");
    let r = at_root(&[
        "fit",
        "data/population",
        "--table",
        "docs/population.json",
        "--compare",
        "docs/population-mpc.json",
        "--whittle",
        "docs/population-whittle.json",
        "--refit",
        "docs/population-start1.json",
        "--refit",
        "docs/population-start2.json",
        "--report",
        report.to_str().unwrap(),
    ]);
    ok(&r);
    let (a, b) = (
        std::fs::read_to_string(&report).unwrap(),
        std::fs::read_to_string(root.join("docs/POPULATION.md")).unwrap(),
    );
    assert!(
        a == b,
        "docs/POPULATION.md differs from its regeneration ({})",
        report.display()
    );
    let fig = "figures/population-velocity.svg";
    assert_eq!(
        std::fs::read(out.join(fig)).unwrap(),
        std::fs::read(root.join("docs").join(fig)).unwrap(),
        "{fig}"
    );
    std::fs::remove_dir_all(&out).ok();
}

/// Fits `trial` of data/population with `flags` into a fresh `label` directory, asserts that
/// its row equals the committed `table`'s row of it, and returns the directory and the row.
fn fits_to_its_committed_row(
    label: &str,
    flags: &[&str],
    trial: &str,
    table: &str,
) -> (PathBuf, Value) {
    let out = tmp(label);
    let mut args = vec!["fit", "data/population"];
    args.extend_from_slice(flags);
    args.extend_from_slice(&["--trials", trial, "--out", out.to_str().unwrap()]);
    ok(&at_root(&args));
    let here = rows(&out.join("population.json"));
    let committed = rows(&repo_root().join(table));
    assert_eq!(
        Some(&here[trial]),
        committed.get(trial),
        "{trial} of {table}"
    );
    (out, here[trial].clone())
}

/// The MPC template's fit of one trial (the one that takes fewest evaluations) equals its row
/// of docs/population-mpc.json.
#[test]
fn an_mpc_fit_equals_its_row_of_the_committed_mpc_table() {
    let (out, _) = fits_to_its_committed_row(
        "population-mpc-subset",
        &["--template", "scenarios/quiet-standing-mpc.toml"],
        "BDS00135",
        "docs/population-mpc.json",
    );
    std::fs::remove_dir_all(&out).ok();
}

/// A refit of one trial from another start and with other seeds (`--start 1`, the trial whose
/// refit takes fewest evaluations) equals its row of docs/population-start1.json, and says
/// which start it is.
#[test]
fn a_refit_from_another_start_equals_its_row_of_the_committed_refit_table() {
    let (out, _) = fits_to_its_committed_row(
        "population-start1-subset",
        &["--start", "1"],
        "BDS00040",
        "docs/population-start1.json",
    );
    assert_eq!(json(&out.join("population.json"))["start"], 1);
    let fit = json(&out.join("trials/BDS00040/fit.json"));
    assert_eq!(
        fit["result"]["seeds"],
        serde_json::json!([1001, 1002]),
        "{fit}"
    );
    std::fs::remove_dir_all(&out).ok();
}

/// The Whittle fit of one trial (`--method whittle`: the spectrum's likelihood, its standard
/// errors, correlations and refits) equals its row of docs/population-whittle.json, and its
/// fit.json says so: the method's table is the README command's, not edited.
#[test]
fn a_whittle_fit_equals_its_row_of_the_committed_whittle_table() {
    let (out, row) = fits_to_its_committed_row(
        "population-whittle-subset",
        &["--method", "whittle"],
        "BDS00010",
        "docs/population-whittle.json",
    );
    let id = &row["identifiability"];
    assert_eq!(id["se_log"].as_array().unwrap().len(), 7, "{id}");
    assert_eq!(json(&out.join("population.json"))["method"], "whittle");
    let fit = json(&out.join("trials/BDS00010/fit.json"));
    assert!(fit["whittle"]["neg_log_likelihood"].is_f64(), "{fit}");
    std::fs::remove_dir_all(&out).ok();
}

/// A Whittle fit of a template that is not linear is refused, naming the field.
#[test]
fn a_whittle_fit_of_an_mpc_template_is_refused_naming_the_field() {
    let out = tmp("population-whittle-mpc");
    let r = at_root(&[
        "fit",
        "data/population/BDS00010.csv.gz",
        "--method",
        "whittle",
        "--template",
        "scenarios/quiet-standing-mpc.toml",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("[controller] kind = Mpc"), "{err}");
    std::fs::remove_dir_all(&out).ok();
}

/// A table that is no refit (`--start 0`) as `--refit`, `--start` with the Whittle fit
/// (which makes its own refits) and a start beyond the design's 14 are refused naming what
/// was expected.
#[test]
fn a_refit_table_that_is_none_a_whittle_start_and_a_start_beyond_the_design_are_refused() {
    let out = tmp("population-refit-bad");
    let r = at_root(&[
        "fit",
        "data/population",
        "--table",
        "docs/population.json",
        "--refit",
        "docs/population.json",
        "--report",
        out.join("POPULATION.md").to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("--refit docs/population.json: start = 0")
            && err.contains("expected the table of a `stance fit DIR --start K` (K ≥ 1)"),
        "{err}"
    );
    let r = at_root(&[
        "fit",
        "data/population/BDS00010.csv.gz",
        "--method",
        "whittle",
        "--start",
        "2",
        "--out",
        out.join("w").to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("--start 2: the Whittle fit makes its own"),
        "{err}"
    );
    let r = at_root(&[
        "fit",
        "data/population",
        "--start",
        "15",
        "--out",
        out.join("s").to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("--start 15: the design of other starts has 14 (expected 0, the fit, or 1 to 14, a refit)"),
        "{err}"
    );
    assert!(!out.join("s").join("population.json").exists());
    std::fs::remove_dir_all(&out).ok();
}

#[test]
fn a_data_set_without_its_columns_or_trials_is_refused_naming_what() {
    let dir = tmp("population-bad");
    std::fs::write(dir.join("trials.csv"), "trial,subject\nX1,1\n").unwrap();
    let r = stance(&[
        "fit",
        dir.to_str().unwrap(),
        "--out",
        dir.join("o").to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("trials.csv: no column `vision`"), "{err}");
    let r = stance(&[
        "fit",
        repo_root().join("data/population").to_str().unwrap(),
        "--trials",
        "BDS99999",
        "--out",
        dir.join("o").to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("--trials BDS99999: not in"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

/// `--stand-seeds`: every fitted model of a table (here two of the angles⁴ MPC's committed
/// fits) simulated with seeds its fit never saw. BDS00135's fit falls with seed 202 (found by
/// the README's command over all 108: 15 of 324 runs fell) and is named, with exit 1;
/// BDS00001's stands with both seeds, exit 0; a trial not in the table is refused (exit 2).
#[test]
fn stand_seeds_names_the_fitted_models_that_fall_with_unseen_seeds() {
    let run = |trials: &str| {
        at_root(&[
            "fit",
            "data/population",
            "--table",
            "docs/population-mpc.json",
            "--stand-seeds",
            "201,202",
            "--trials",
            trials,
        ])
    };
    let out = |r: &std::process::Output| String::from_utf8_lossy(&r.stdout).to_string();
    let r = run("BDS00135");
    assert_eq!(r.status.code(), Some(1), "{}", out(&r));
    assert!(out(&r).contains("BDS00135: seed 202 fell\n"), "{}", out(&r));
    assert!(out(&r).contains("1 of 2 simulations stood"), "{}", out(&r));
    let r = run("BDS00001");
    ok(&r);
    assert!(out(&r).contains("2 of 2 simulations stood"), "{}", out(&r));
    let r = run("BDS99999");
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("BDS99999 is not in the table"));
}

/// The COP⁴ MPC template's fit (`scenarios/quiet-standing-cop.toml`, chapter 7's cost with the
/// `tail` terminal) of the trial that takes fewest evaluations equals its row of
/// docs/population-cop-subjects-1-3.json (the README's command over subjects 1 and 3).
#[test]
fn a_cop_fit_equals_its_row_of_the_committed_cop_table() {
    let (out, _) = fits_to_its_committed_row(
        "population-cop-subset",
        &["--template", "scenarios/quiet-standing-cop.toml"],
        "BDS00025",
        "docs/population-cop-subjects-1-3.json",
    );
    std::fs::remove_dir_all(&out).ok();
}
