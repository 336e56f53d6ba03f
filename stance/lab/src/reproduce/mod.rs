//! `stance reproduce [--quick]`: runs every experiment of the dissertation (the scenarios in
//! `scenarios/thesis/`), analyses them, draws the figures, solves the torque maps and writes
//! `EXPERIMENTS.md`: for each table and figure the thesis's claim or numbers, ours, and a
//! verdict computed from the runs.

//!
//! One module per chapter (`ch4` .. `ch7`), one function per claim or table; each function
//! reads the analysed runs, pushes its verdicts and draws its figures into [`Lab`];
//! `document` writes the page.

mod ch4;
mod ch5;
mod ch6;
mod ch7;
mod document;
mod sweep;

pub use sweep::{SweepOptions, sweep};

use crate::{analyze, plots};
use serde_json::Value;
use stance_common::Scenario;
use stance_loop::core::{Failure, rundir};
use stance_loop::launcher::simulate::simulate;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Options of `stance reproduce`.
pub struct ReproduceOptions {
    /// Coarser torque maps (every 10th grid point per axis); the runs are the same.
    pub quick: bool,
    /// Where the runs and torque-map CSVs go.
    pub out: PathBuf,
    /// Where `EXPERIMENTS.md` and `figures/` go.
    pub doc: PathBuf,
    /// The folder of the thesis scenarios.
    pub scenarios: PathBuf,
    /// The recordings of quiet standing Fig. 7.9 is compared with.
    pub data: PathBuf,
}

/// One verdict.
pub(super) struct Claim {
    pub(super) id: &'static str,
    pub(super) section: &'static str,
    pub(super) thesis: String,
    pub(super) ours: String,
    pub(super) verdict: &'static str,
    pub(super) reason: String,
}

pub(super) const REPRODUCED: &str = "reproduced";
pub(super) const ORDERING: &str = "reproduced in ordering only";
pub(super) const NOT: &str = "not reproduced";

pub(super) fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// The analyses of the runs, by scenario name.
pub(super) struct Runs(BTreeMap<String, Value>);

impl Runs {
    pub(super) fn get(&self, name: &str) -> &Value {
        self.0.get(name).unwrap_or(&Value::Null)
    }
    /// Σ|u·ω| of joint `j` over window `w` (0..4: Table 4.4's; 4: the whole run).
    pub(super) fn energy(&self, name: &str, j: usize, w: usize) -> f64 {
        f(&self.get(name)["joints"][j]["energy"][w]["abs"])
    }
    pub(super) fn angle_rms(&self, name: &str, j: usize) -> f64 {
        f(&self.get(name)["joints"][j]["angle_rad"]["rms"])
    }
    pub(super) fn angle_sd(&self, name: &str, j: usize, key: &str) -> f64 {
        f(&self.get(name)["joints"][j][key]["sd"])
    }
    pub(super) fn torque_rms(&self, name: &str, j: usize, key: &str) -> f64 {
        f(&self.get(name)["joints"][j][key]["rms"])
    }
}

pub(super) fn trajectory(dir: &Path, cols: &[&str]) -> Result<Vec<Vec<(f64, f64)>>, Failure> {
    let t = stance_common::measures::table::Table::read_csv(&dir.join("trajectory.csv"))
        .map_err(Failure::io(dir))?;
    let ct = t.column("t_s").expect("t_s");
    cols.iter()
        .map(|c| {
            let i = t
                .column(c)
                .ok_or_else(|| Failure::runtime(format!("{}: no column {c}", dir.display())))?;
            Ok((0..t.rows()).map(|r| (t.row(r)[ct], t.row(r)[i])).collect())
        })
        .collect()
}

/// The Markdown tables of the page, filled by the chapters.
#[derive(Default)]
pub(super) struct Tables {
    pub(super) maps: String,
    pub(super) t44: String,
    pub(super) t45: String,
    pub(super) sway: String,
    pub(super) t53: String,
    pub(super) delay: String,
    pub(super) c7: String,
}

/// What the chapters read and write: the options, the analysed runs, the verdicts, the
/// figures and the tables.
pub(super) struct Lab<'a> {
    pub(super) o: &'a ReproduceOptions,
    pub(super) names: Vec<String>,
    pub(super) runs: Runs,
    pub(super) runs_dir: PathBuf,
    pub(super) fig: PathBuf,
    pub(super) claims: Vec<Claim>,
    pub(super) figures: Vec<(String, String)>,
    pub(super) tables: Tables,
}

impl Lab<'_> {
    /// The run directory of scenario `name`.
    pub(super) fn run(&self, name: &str) -> PathBuf {
        self.runs_dir.join(name)
    }

    /// Draws `figures/<file>` and lists it under its title.
    pub(super) fn figure(
        &mut self,
        file: &str,
        title: &str,
        x_label: &str,
        y_label: &str,
        series: &[plots::Series],
        log: bool,
    ) -> Result<(), Failure> {
        plots::xy(&self.fig.join(file), title, x_label, y_label, series, log)?;
        self.figures
            .push((title.to_string(), format!("figures/{file}")));
        Ok(())
    }
}

/// A series with its values converted from rad to degrees.
pub(super) fn deg(s: &[(f64, f64)]) -> Vec<(f64, f64)> {
    s.iter().map(|(t, v)| (*t, v.to_degrees())).collect()
}

pub(super) fn fmt_e(v: f64) -> String {
    format!("{v:.4}")
}

/// Runs the whole reproduction.
pub fn reproduce(o: &ReproduceOptions) -> Result<(), Failure> {
    let t0 = std::time::Instant::now();
    let mut lab = run_all(o)?;
    ch4::fig_4_4_torque_maps(&mut lab)?;
    ch4::table_4_4(&mut lab)?;
    ch4::table_4_5_and_sway(&mut lab)?;
    ch4::fig_4_5(&mut lab)?;
    ch4::through_the_map(&mut lab)?;
    ch4::figures_4_5_to_4_7(&mut lab)?;
    ch5::table_5_3_and_delay(&mut lab)?;
    ch5::fig_5_2(&mut lab)?;
    ch5::table_5_5(&mut lab)?;
    ch5::table_5_7_and_sway(&mut lab)?;
    ch5::figures_5_5_to_5_8(&mut lab)?;
    ch5::fig_5_8(&mut lab)?;
    ch6::ankle_strategy(&mut lab)?;
    ch6::hip_strategy(&mut lab)?;
    ch6::coordination(&mut lab)?;
    ch6::figures(&mut lab)?;
    ch7::table(&mut lab)?;
    ch7::claims(&mut lab)?;
    ch7::figures(&mut lab)?;
    ch7::fig_7_9_recordings(&mut lab)?;
    document::write(&lab, t0.elapsed().as_secs_f64())
}

/// Runs and analyses every scenario of the thesis folder.
fn run_all(o: &ReproduceOptions) -> Result<Lab<'_>, Failure> {
    let names = scenario_names(&o.scenarios)?;
    run_named(o, names, true)
}

/// The stems of the `*.toml` files of a scenario folder, sorted.
fn scenario_names(dir: &Path) -> Result<Vec<String>, Failure> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .map_err(Failure::io(dir))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .filter_map(|p| p.file_stem().map(|s| s.to_string_lossy().to_string()))
        .collect();
    names.sort();
    Ok(names)
}

/// Runs and analyses the scenarios `names` of the scenario folder (printing each name when
/// `progress`).
fn run_named(o: &ReproduceOptions, names: Vec<String>, progress: bool) -> Result<Lab<'_>, Failure> {
    let runs_dir = o.out.join("runs");
    let fig = o.doc.join("figures");
    std::fs::create_dir_all(&fig).map_err(Failure::io(&fig))?;
    let mut runs = Runs(BTreeMap::new());
    for name in &names {
        let s = Scenario::load(o.scenarios.join(format!("{name}.toml")))?;
        let dir = runs_dir.join(name);
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).map_err(Failure::io(&dir))?;
        rundir::write_scenario(&dir, &s).map_err(Failure::io(&dir))?;
        simulate(&s, &dir, false)?;
        let a = analyze::analyze(&dir)?;
        if progress {
            eprint!("\rreproduce: {name:<32}");
        }
        runs.0.insert(name.clone(), a);
    }
    if progress {
        eprintln!();
    }
    Ok(Lab {
        o,
        names,
        runs,
        runs_dir,
        fig,
        claims: Vec::new(),
        figures: Vec::new(),
        tables: Tables::default(),
    })
}
