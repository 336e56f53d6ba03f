//! `stance fit DIR`: the fit of every recording of a data set (a directory with `trials.csv`
//! and `TRIAL.csv.gz` files), in parallel, one folder per trial, then the population's table
//! (`population.json`, `population.csv`) and its report (`POPULATION.md`).
//!
//! The three steps are apart so that each can run elsewhere: [`fit_trials`] fits (here with
//! `--jobs N`, or one Slurm task per trial), [`collect`] reads the fits' `fit.json` back into
//! the table, [`document`] writes the report from the table alone (it rebuilds each fitted
//! scenario from its values, [`fit::scenario_of`]). A table is a deterministic function of
//! the trials, the template and the fit's settings: the fits are (common random numbers,
//! seeded), and nothing in it depends on the machine or the order the fits finished in (wall
//! times go to `timings.csv` beside it, not into the table or the report).

mod controllers;
mod document;
mod identify;
mod refits;
mod run;
pub mod slurm;
pub mod stats;

pub use document::{Beside, document};
pub use run::{
    Collected, Manifest, Outcome, PopulationRequest, collect_dir, describe_missing, run,
};

use super::fit::{self, FitRequest, PARAMS};
use super::human::six;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use stance_loop::core::Failure;
use std::path::{Path, PathBuf};

/// The columns of `trials.csv` a population needs; the others are carried through as text.
pub const NEEDED: [&str; 6] = [
    "trial",
    "subject",
    "vision",
    "surface",
    "height_cm",
    "mass_kg",
];

/// The six measures' keys in `fit.json` (in [`six`]'s order) and the table's column names.
pub const MEASURE_KEYS: [&str; 6] = [
    "rms_mm",
    "mean_velocity_mm_s",
    "d_short_mm2_s",
    "h_short",
    "h_long",
    "critical_dt_s",
];

/// One trial of the data set: `trials.csv`'s row.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct TrialInfo {
    /// Every column of its `trials.csv` row, in the file's order.
    pub columns: Vec<(String, String)>,
}

impl TrialInfo {
    /// The value of column `name` (empty when absent).
    pub fn get(&self, name: &str) -> &str {
        self.columns
            .iter()
            .find(|(k, _)| k == name)
            .map_or("", |(_, v)| v.as_str())
    }
    /// The trial id (the recording's file stem).
    pub fn trial(&self) -> &str {
        self.get("trial")
    }
    /// `Open/Firm`, `Closed/Foam`, ...
    pub fn condition(&self) -> String {
        format!("{}/{}", self.get("vision"), self.get("surface"))
    }
    /// Mass (kg) and height (m) for the fit's body.
    fn body(&self) -> (Option<f64>, Option<f64>) {
        (
            self.get("mass_kg").parse().ok(),
            self.get("height_cm").parse::<f64>().ok().map(|h| h / 100.0),
        )
    }
}

/// Reads `DIR/trials.csv`; with `only`, just those trials (each must be there).
pub fn trials(data: &Path, only: Option<&[String]>) -> Result<Vec<TrialInfo>, Failure> {
    let path = data.join("trials.csv");
    let text = std::fs::read_to_string(&path).map_err(Failure::io(&path))?;
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap_or("")
        .split(',')
        .map(|h| h.trim().to_string())
        .collect();
    for n in NEEDED {
        if !header.iter().any(|h| h == n) {
            return Err(Failure::usage(format!(
                "{}: no column `{n}`: expected the columns {NEEDED:?}",
                path.display()
            )));
        }
    }
    let mut all = Vec::new();
    for (i, line) in lines.enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        if cells.len() != header.len() {
            return Err(Failure::usage(format!(
                "{}:{}: {} cells: expected {}, one per column",
                path.display(),
                i + 2,
                cells.len(),
                header.len()
            )));
        }
        let t = TrialInfo {
            columns: header
                .iter()
                .cloned()
                .zip(cells.iter().map(|c| c.to_string()))
                .collect(),
        };
        for n in ["height_cm", "mass_kg"] {
            if !t.get(n).parse::<f64>().is_ok_and(|v| v > 0.0) {
                return Err(Failure::usage(format!(
                    "{}:{}: {n} = `{}`: expected a positive number",
                    path.display(),
                    i + 2,
                    t.get(n)
                )));
            }
        }
        all.push(t);
    }
    let Some(only) = only else {
        return Ok(all);
    };
    only.iter()
        .map(|id| {
            all.iter()
                .find(|t| t.trial() == id)
                .cloned()
                .ok_or_else(|| Failure::usage(format!("--trials {id}: not in {}", path.display())))
        })
        .collect()
}

/// How the population's fits are made.
#[derive(Clone, Debug)]
pub struct Settings {
    /// The data set's directory.
    pub data: PathBuf,
    /// The template scenario.
    pub template: PathBuf,
    /// Seeds per objective evaluation.
    pub seeds: usize,
    /// Most objective evaluations per fit.
    pub max_evaluations: usize,
    /// How each trial is fitted.
    pub method: fit::Method,
    /// The measures fit's start (`--start`; 0 the fit, k ≥ 1 refit k: [`fit::FitRequest::start`]).
    pub start: usize,
}

impl Settings {
    /// The recording of `t`.
    pub fn recording(&self, t: &TrialInfo) -> PathBuf {
        self.data.join(format!("{}.csv.gz", t.trial()))
    }
    /// The fit of `t`'s request, into `out`.
    pub fn request<'a>(
        &'a self,
        t: &TrialInfo,
        recording: &'a Path,
        out: &'a Path,
    ) -> FitRequest<'a> {
        FitRequest {
            recording,
            template: &self.template,
            out,
            body: t.body(),
            seeds: self.seeds,
            max_evaluations: self.max_evaluations,
            start: self.start,
            progress: false,
        }
    }
}

/// The folder of trial `id`'s fit under a population's output directory.
pub fn trial_dir(out: &Path, id: &str) -> PathBuf {
    out.join("trials").join(id)
}

/// Fits `trials` into `out/trials/<trial>/` with `jobs` fits at a time (each fit's seeds run
/// in threads of their own). A failed fit is reported and the others go on; the error lists
/// the failed ones.
pub fn fit_trials(
    settings: &Settings,
    trials: &[TrialInfo],
    out: &Path,
    jobs: usize,
) -> Result<(), Failure> {
    use rayon::prelude::*;
    std::fs::create_dir_all(out).map_err(Failure::io(out))?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.max(1))
        .build()
        .map_err(|e| Failure::runtime(format!("--jobs {jobs}: {e}")))?;
    let done = std::sync::atomic::AtomicUsize::new(0);
    let results: Vec<(String, Result<f64, Failure>)> = pool.install(|| {
        trials
            .par_iter()
            .map(|t| {
                let rec = settings.recording(t);
                let dir = trial_dir(out, t.trial());
                let req = settings.request(t, &rec, &dir);
                let r = match settings.method {
                    fit::Method::Measures => fit::fit(&req).map(|f| f.elapsed_s),
                    fit::Method::Whittle => fit::whittle::fit(&req).map(|(f, _)| f.elapsed_s),
                };
                let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                match &r {
                    Ok(s) => eprintln!(
                        "stance fit: {} ({}) fitted in {s:.1} s ({n}/{})",
                        t.trial(),
                        t.condition(),
                        trials.len()
                    ),
                    Err(e) => eprintln!("stance fit: {}: failed: {}", t.trial(), e.message),
                }
                (t.trial().to_string(), r)
            })
            .collect()
    });
    let failed: Vec<String> = results
        .iter()
        .filter_map(|(id, r)| r.as_ref().err().map(|e| format!("{id}: {}", e.message)))
        .collect();
    if failed.is_empty() {
        Ok(())
    } else {
        Err(Failure::runtime(format!(
            "{} of {} fits failed: {}",
            failed.len(),
            trials.len(),
            failed.join("; ")
        )))
    }
}

/// One row of the population's table: a trial, its recording's and its fitted model's
/// measures, the fitted parameters.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Row {
    /// The trial's `trials.csv` row.
    pub info: TrialInfo,
    /// The recording's six measures ([`MEASURE_KEYS`]; NaN, written null, where undefined).
    #[serde(with = "nan_as_null")]
    pub recording: [f64; 6],
    /// The fitted model's (mean over the fit's seeds).
    #[serde(with = "nan_as_null")]
    pub model: [f64; 6],
    /// The fitted values, in [`PARAMS`] order.
    pub values: Vec<f64>,
    /// The fit's objective.
    pub objective: f64,
    /// Objective evaluations the fit made.
    pub evaluations: u64,
    /// The fit's wall time, s: machine-dependent, so kept out of the table's files.
    #[serde(skip)]
    pub elapsed_s: f64,
    /// A Whittle fit's standard errors, correlations and refits.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub identifiability: Option<fit::whittle::Identifiability>,
}

impl Row {
    /// Whether each of the five targeted measures is within its target (H_l: `None`).
    pub fn within(&self) -> [Option<bool>; 6] {
        std::array::from_fn(|i| super::human::within(i, self.model[i], self.recording[i]))
    }
    /// All five within target.
    pub fn all_within(&self) -> bool {
        self.within().iter().all(|w| w.unwrap_or(true))
    }
}

/// What `fit.json` of trial `t` under `out` says, as a table row; `Err` names the file.
fn row_of(out: &Path, t: &TrialInfo) -> Result<Row, Failure> {
    let path = trial_dir(out, t.trial()).join("fit.json");
    let text = std::fs::read_to_string(&path).map_err(Failure::io(&path))?;
    let v: Value = serde_json::from_str(&text)
        .map_err(|e| Failure::runtime(format!("{}: {e}", path.display())))?;
    let r = &v["result"];
    let bad = |what: &str| Failure::runtime(format!("{}: no {what}", path.display()));
    let measures = |side: &str| -> Result<[f64; 6], Failure> {
        let m = &r[side]["measures"];
        let mut out = [0.0; 6];
        for (o, k) in out.iter_mut().zip(MEASURE_KEYS) {
            // NaN is written as null.
            *o = if m[k].is_null() {
                f64::NAN
            } else {
                m[k].as_f64()
                    .ok_or_else(|| bad(&format!("{side}.measures.{k}")))?
            };
        }
        Ok(out)
    };
    let values: Vec<f64> = r["values"]
        .as_array()
        .ok_or_else(|| bad("result.values"))?
        .iter()
        .map(|x| x.as_f64().ok_or_else(|| bad("result.values")))
        .collect::<Result<_, _>>()?;
    if values.len() != PARAMS.len() {
        return Err(bad(&format!("{} values", PARAMS.len())));
    }
    Ok(Row {
        info: t.clone(),
        recording: measures("recording")?,
        model: measures("model")?,
        values,
        objective: r["objective"].as_f64().unwrap_or(f64::NAN),
        evaluations: r["evaluations"]
            .as_u64()
            .ok_or_else(|| bad("result.evaluations"))?,
        elapsed_s: r["elapsed_s"].as_f64().unwrap_or(f64::NAN),
        identifiability: match v.get("whittle") {
            Some(w) => Some(
                serde_json::from_value(w["identifiability"].clone())
                    .map_err(|e| bad(&format!("whittle.identifiability ({e})")))?,
            ),
            None => None,
        },
    })
}

/// The rows of `trials` from their fits under `out`, and the trials whose fit is missing or
/// unreadable (with why).
pub fn collect(out: &Path, trials: &[TrialInfo]) -> (Vec<Row>, Vec<(String, String)>) {
    let mut rows = Vec::new();
    let mut missing = Vec::new();
    for t in trials {
        match row_of(out, t) {
            Ok(r) => rows.push(r),
            Err(e) => missing.push((t.trial().to_string(), e.message)),
        }
    }
    (rows, missing)
}

/// What a population table holds: how it was fitted, and its rows.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Table {
    /// The template scenario, as given.
    pub template: String,
    /// Seeds per evaluation.
    pub seeds: usize,
    /// Most evaluations per fit.
    pub max_evaluations: usize,
    /// How the trials were fitted (left out for the measures fit).
    #[serde(default, skip_serializing_if = "fit::Method::is_measures")]
    pub method: fit::Method,
    /// The measures fit's start (left out for the fit itself, 0; k ≥ 1: refit k).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub start: usize,
    /// The parameters' names, in the rows' `values` order.
    pub parameters: Vec<String>,
    /// One per trial, in `trials.csv`'s order.
    pub rows: Vec<Row>,
}

impl Table {
    /// The table of `rows` fitted with `settings`.
    pub fn new(settings: &Settings, rows: Vec<Row>) -> Table {
        Table {
            template: settings.template.display().to_string(),
            seeds: settings.seeds,
            max_evaluations: settings.max_evaluations,
            method: settings.method,
            start: settings.start,
            parameters: PARAMS.iter().map(|p| p.name.to_string()).collect(),
            rows,
        }
    }

    /// Reads a `population.json`.
    pub fn load(path: &Path) -> Result<Table, Failure> {
        let text = std::fs::read_to_string(path).map_err(Failure::io(path))?;
        serde_json::from_str(&text)
            .map_err(|e| Failure::usage(format!("{}: not a population table: {e}", path.display())))
    }

    /// Writes `timings.csv` (each fit's wall time, s) into `dir`: beside the table, not in it.
    pub fn write_timings(&self, dir: &Path) -> Result<(), Failure> {
        let mut t = String::from("trial,fit_s\n");
        for r in &self.rows {
            t += &format!("{},{:.3}\n", r.info.trial(), r.elapsed_s);
        }
        let path = dir.join("timings.csv");
        std::fs::write(&path, t).map_err(Failure::io(&path))
    }

    /// Writes `population.json` and `population.csv` into `dir`.
    pub fn write(&self, dir: &Path) -> Result<(), Failure> {
        std::fs::create_dir_all(dir).map_err(Failure::io(dir))?;
        let path = dir.join("population.json");
        let json = serde_json::to_string_pretty(self).expect("plain data") + "\n";
        std::fs::write(&path, json).map_err(Failure::io(&path))?;
        let path = dir.join("population.csv");
        std::fs::write(&path, self.csv()).map_err(Failure::io(&path))
    }

    /// The table as CSV: `trials.csv`'s columns, then the recording's and the model's
    /// measures, whether each is within target, the parameters, the objective.
    pub fn csv(&self) -> String {
        let Some(first) = self.rows.first() else {
            return String::new();
        };
        let mut head: Vec<String> = first.info.columns.iter().map(|(k, _)| k.clone()).collect();
        head.extend(MEASURE_KEYS.iter().map(|k| format!("recording_{k}")));
        head.extend(MEASURE_KEYS.iter().map(|k| format!("model_{k}")));
        head.extend(
            MEASURE_KEYS
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != 4)
                .map(|(_, k)| format!("within_{k}")),
        );
        head.push("within_all".into());
        head.extend(self.parameters.iter().cloned());
        head.extend(["objective".to_string(), "evaluations".to_string()]);
        let mut text = head.join(",") + "\n";
        for r in &self.rows {
            let mut c: Vec<String> = r.info.columns.iter().map(|(_, v)| v.clone()).collect();
            c.extend(r.recording.iter().chain(&r.model).map(|v| v.to_string()));
            c.extend(
                r.within()
                    .iter()
                    .flatten()
                    .map(|w| if *w { "1" } else { "0" }.to_string()),
            );
            c.push(if r.all_within() { "1" } else { "0" }.into());
            c.extend(r.values.iter().map(|v| v.to_string()));
            c.push(r.objective.to_string());
            c.push(r.evaluations.to_string());
            text += &(c.join(",") + "\n");
        }
        text
    }
}

/// The six measures of a fit's `Target` (for callers that hold one).
pub fn measures_of(t: &fit::Target) -> [f64; 6] {
    six(&t.measures)
}

/// Six numbers with NaN written as JSON's null and read back as NaN.
mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(v: &[f64; 6], s: S) -> Result<S::Ok, S::Error> {
        v.map(|x| x.is_finite().then_some(x)).serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; 6], D::Error> {
        let v = <[Option<f64>; 6]>::deserialize(d)?;
        Ok(v.map(|x| x.unwrap_or(f64::NAN)))
    }
}

/// Whether a count is 0 (what tables and manifests leave out).
pub(crate) fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// One simulation of a fitted model with a seed its fit never saw ([`stands`]).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Stand {
    /// The trial whose fit it is.
    pub trial: String,
    /// The seed.
    pub seed: u64,
    /// Whether the body stood the recording's whole duration.
    pub stood: bool,
}

/// Simulates the fitted model of every row of `table` (only the trials in `only`, when given)
/// with each of `seeds` for its recording's duration, `jobs` at a time; the recordings are
/// read from `data` (for the body and the duration, as the fit prepared them).
pub fn stands(
    table: &Table,
    data: &Path,
    only: Option<&[String]>,
    seeds: &[u64],
    jobs: usize,
) -> Result<Vec<Stand>, Failure> {
    let settings = document::settings_of(table, data);
    let rows: Vec<&Row> = table
        .rows
        .iter()
        .filter(|r| only.is_none_or(|o| o.iter().any(|t| t == r.info.trial())))
        .collect();
    if let Some(o) = only
        && let Some(t) = o
            .iter()
            .find(|t| !rows.iter().any(|r| r.info.trial() == t.as_str()))
    {
        return Err(Failure::usage(format!("--trials: {t} is not in the table")));
    }
    let work: Vec<(&Row, u64)> = rows
        .iter()
        .flat_map(|r| seeds.iter().map(move |&s| (*r, s)))
        .collect();
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results: Vec<Result<Vec<(usize, Stand)>, Failure>> = std::thread::scope(|sc| {
        let handles: Vec<_> = (0..jobs.max(1))
            .map(|_| {
                sc.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(&(row, seed)) = work.get(i) else {
                            return Ok(mine);
                        };
                        let rec = settings.recording(&row.info);
                        let dir = PathBuf::new();
                        let mut s = fit::scenario_of(
                            &settings.request(&row.info, &rec, &dir),
                            &row.values,
                        )?;
                        s.seed = seed;
                        let stood = fit::simulate_cop(&s)?.is_some();
                        mine.push((
                            i,
                            Stand {
                                trial: row.info.trial().to_string(),
                                seed,
                                stood,
                            },
                        ));
                    }
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("a stand thread panicked"))
            .collect()
    });
    let mut all = Vec::with_capacity(work.len());
    for r in results {
        all.extend(r?);
    }
    all.sort_by_key(|(i, _)| *i);
    Ok(all.into_iter().map(|(_, s)| s).collect())
}
