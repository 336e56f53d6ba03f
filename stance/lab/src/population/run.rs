//! `stance fit DIR` and `stance fit --collect OUT`: the request, its manifest in the output
//! directory (`request.json`: what was asked, so that a collect needs nothing else), the
//! local fits or the Slurm array that makes them, and the table and report from the fits.

use super::document::Beside;
use super::slurm::{self, SlurmOptions};
use super::{Settings, Table, TrialInfo, collect, document, fit_trials, trials};
use serde::{Deserialize, Serialize};
use stance_loop::core::Failure;
use std::path::{Path, PathBuf};

/// What `stance fit DIR` was asked.
#[derive(Clone, Debug)]
pub struct PopulationRequest {
    /// How the fits are made.
    pub settings: Settings,
    /// Only these trials (`--trials`), else all of `trials.csv`.
    pub only: Option<Vec<String>>,
    /// The output directory: `request.json`, `trials/<trial>/`, `population.json` / `.csv`,
    /// `timings.csv`, `POPULATION.md` (unless `report`), `slurm/`.
    pub out: PathBuf,
    /// Fits at a time.
    pub jobs: usize,
    /// Fit, and write no table (what each Slurm task runs).
    pub fits_only: bool,
    /// Write no fits and read no fits: the report of this table (`--table`).
    pub table: Option<PathBuf>,
    /// Where `POPULATION.md` goes (and `population.json` / `.csv` and `figures/` beside it);
    /// else into `out`.
    pub report: Option<PathBuf>,
    /// Write (and with `submit`, submit) a Slurm job array instead of fitting here.
    pub slurm: Option<SlurmOptions>,
    /// Tables of other templates' fits to set beside these in the report (`--compare`).
    pub compare: Vec<PathBuf>,
    /// A table of Whittle fits of the same trials, for the report's identifiability section
    /// (`--whittle`).
    pub whittle: Option<PathBuf>,
    /// Tables of refits of the same trials from other starts and seeds (`--refit`, from
    /// `--start k`), for the report's section on the measures fit's spread.
    pub refits: Vec<PathBuf>,
}

/// `request.json` of a population's output directory: the data set, the template, the fit's
/// settings and the trials, as given.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Manifest {
    /// The data set's directory.
    pub data: PathBuf,
    /// The template scenario.
    pub template: PathBuf,
    /// Seeds per evaluation.
    pub seeds: usize,
    /// Most evaluations per fit.
    pub max_evaluations: usize,
    /// How each trial is fitted (left out for the measures fit).
    #[serde(default, skip_serializing_if = "crate::fit::Method::is_measures")]
    pub method: crate::fit::Method,
    /// The measures fit's start (left out for 0, the fit itself).
    #[serde(default, skip_serializing_if = "super::is_zero")]
    pub start: usize,
    /// The trials, in `trials.csv`'s order.
    pub trials: Vec<String>,
}

impl Manifest {
    fn path(out: &Path) -> PathBuf {
        out.join("request.json")
    }
    /// Reads `out/request.json`.
    pub fn load(out: &Path) -> Result<Manifest, Failure> {
        let path = Manifest::path(out);
        let text = std::fs::read_to_string(&path).map_err(|e| {
            Failure::usage(format!(
                "{}: {e}: expected the output directory of a `stance fit DIR` (its request.json)",
                path.display()
            ))
        })?;
        serde_json::from_str(&text).map_err(|e| Failure::usage(format!("{}: {e}", path.display())))
    }
    /// The settings it asks for.
    pub fn settings(&self) -> Settings {
        Settings {
            data: self.data.clone(),
            template: self.template.clone(),
            seeds: self.seeds,
            max_evaluations: self.max_evaluations,
            method: self.method,
            start: self.start,
        }
    }
    fn write(&self, out: &Path) -> Result<(), Failure> {
        std::fs::create_dir_all(out).map_err(Failure::io(out))?;
        let path = Manifest::path(out);
        let text = serde_json::to_string_pretty(self).expect("plain data") + "\n";
        std::fs::write(&path, text).map_err(Failure::io(&path))
    }
}

/// What a population command came to.
pub enum Outcome {
    /// The table (and its report) were written.
    Table(Table),
    /// Fits only (a Slurm task).
    Fitted(usize),
    /// A Slurm array was written; its script, and its job id when submitted.
    Submitted {
        /// The sbatch script.
        script: PathBuf,
        /// The job id, when `--submit`.
        job: Option<String>,
    },
}

/// `stance fit DIR`.
pub fn run(req: &PopulationRequest) -> Result<Outcome, Failure> {
    if let Some(t) = &req.table {
        let table = Table::load(t)?;
        let settings = document::settings_of(&table, &req.settings.data);
        let report = req
            .report
            .clone()
            .unwrap_or_else(|| req.out.join("POPULATION.md"));
        let beside = BesideTables::load(&req.compare, req.whittle.as_deref(), &req.refits)?;
        document(&table, &settings, &report, beside.borrow())?;
        return Ok(Outcome::Table(table));
    }
    crate::fit::check_start(req.settings.start)?;
    let trials = trials(&req.settings.data, req.only.as_deref())?;
    if req.fits_only {
        fit_trials(&req.settings, &trials, &req.out, req.jobs)?;
        return Ok(Outcome::Fitted(trials.len()));
    }
    let manifest = Manifest {
        data: req.settings.data.clone(),
        template: req.settings.template.clone(),
        seeds: req.settings.seeds,
        max_evaluations: req.settings.max_evaluations,
        method: req.settings.method,
        start: req.settings.start,
        trials: trials.iter().map(|t| t.trial().to_string()).collect(),
    };
    manifest.write(&req.out)?;
    if let Some(opts) = &req.slurm {
        let script = slurm::write_array(&manifest, &req.out, opts)?;
        let job = if opts.submit {
            Some(slurm::submit(&script, &req.out)?)
        } else {
            None
        };
        return Ok(Outcome::Submitted { script, job });
    }
    fit_trials(&req.settings, &trials, &req.out, req.jobs)?;
    let c = collect_dir(
        &req.out,
        req.report.as_deref(),
        &req.compare,
        req.whittle.as_deref(),
        &req.refits,
    )?;
    if !c.missing.is_empty() {
        return Err(Failure::runtime(describe_missing(&req.out, &c)));
    }
    Ok(Outcome::Table(c.table))
}

/// The tables a report sets beside its own, read.
struct BesideTables {
    compare: Vec<Table>,
    whittle: Option<Table>,
    refits: Vec<Table>,
}

impl BesideTables {
    fn load(
        compare: &[PathBuf],
        whittle: Option<&Path>,
        refits: &[PathBuf],
    ) -> Result<BesideTables, Failure> {
        let refits = refits
            .iter()
            .map(|p| {
                let t = Table::load(p)?;
                if t.start == 0 || !t.method.is_measures() {
                    return Err(Failure::usage(format!(
                        "--refit {}: start = {}, method = {}: expected the table of a `stance fit DIR --start K` (K ≥ 1) measures fit",
                        p.display(),
                        t.start,
                        t.method.name()
                    )));
                }
                Ok(t)
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(BesideTables {
            compare: compare
                .iter()
                .map(|p| Table::load(p))
                .collect::<Result<Vec<_>, _>>()?,
            whittle: whittle.map(Table::load).transpose()?,
            refits,
        })
    }
    fn borrow(&self) -> Beside<'_> {
        Beside {
            compare: &self.compare,
            whittle: self.whittle.as_ref(),
            refits: &self.refits,
        }
    }
}

/// What a collect found: the table of the fits there, the trials without one (and why).
pub struct Collected {
    /// The table (of the trials with a fit).
    pub table: Table,
    /// The trials without a fit, with why.
    pub missing: Vec<(String, String)>,
    /// The trials asked for.
    pub asked: usize,
}

/// The trials without a fit, named with their Slurm task and log where `out` has an array.
pub fn describe_missing(out: &Path, c: &Collected) -> String {
    let said: Vec<String> = c
        .missing
        .iter()
        .map(|(t, e)| match slurm::task_of(out, t) {
            Some(task) => format!("{t} (Slurm task {}, log {}): {e}", task.index, task.log),
            None => format!("{t}: {e}"),
        })
        .collect();
    format!(
        "{} of {} trials have no fit in {}{}:\n  {}",
        c.missing.len(),
        c.asked,
        out.display(),
        if slurm::has_array(out) {
            " (`stance fit --collect OUT --resubmit-failed` runs their tasks again)"
        } else {
            ""
        },
        said.join("\n  ")
    )
}

/// `stance fit --collect OUT`: the table of the fits in `out` (the trials of its
/// `request.json`), and, when every trial has its fit, the report (at `report`, else
/// `OUT/POPULATION.md`, with the table beside it).
pub fn collect_dir(
    out: &Path,
    report: Option<&Path>,
    compare: &[PathBuf],
    whittle: Option<&Path>,
    refits: &[PathBuf],
) -> Result<Collected, Failure> {
    let manifest = Manifest::load(out)?;
    let settings = manifest.settings();
    let trials: Vec<TrialInfo> = trials(&manifest.data, Some(&manifest.trials))?;
    let (rows, missing) = collect(out, &trials);
    let table = Table::new(&settings, rows);
    table.write(out)?;
    table.write_timings(out)?;
    if missing.is_empty() {
        let report = report.map_or_else(|| out.join("POPULATION.md"), Path::to_path_buf);
        let dir = match report.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        if dir != out {
            table.write(&dir)?;
        }
        let beside = BesideTables::load(compare, whittle, refits)?;
        document(&table, &settings, &report, beside.borrow())?;
    }
    Ok(Collected {
        table,
        missing,
        asked: trials.len(),
    })
}
