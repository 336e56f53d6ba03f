//! A population's fits as a Slurm job array (`stance fit DIR --slurm`): one task per trial,
//! or per `--chunk K` trials, each running the very `stance fit` of its trials into the
//! population's output directory (`--fits-only`: fits, no table). Slurm's own job arrays do
//! the scheduling; nothing here queues or retries on its own. `stance fit --collect OUT`
//! makes the table and report (as a local run does) and names the trials without a fit with
//! their task and log; `--resubmit-failed` submits just those tasks again.
//!
//! Files, in `OUT/slurm/`: `fit.sbatch` (the script), `tasks.csv` (`task,trials`, the trials
//! `;`-separated), `jobs.txt` (each submission's job id and array, one per line), `logs/`
//! (`<job>_<task>.out`, stdout and stderr of each task).

use super::Manifest;
use stance_loop::core::Failure;
use std::path::{Path, PathBuf};
use std::process::Command;

/// `--slurm`'s options.
#[derive(Clone, Debug, PartialEq)]
pub struct SlurmOptions {
    /// `--partition`.
    pub partition: Option<String>,
    /// `--time` (Slurm's format, e.g. `00:30:00`).
    pub time: Option<String>,
    /// `--cpus-per-task`: also the task's `--jobs`.
    pub cpus_per_task: usize,
    /// Trials per task.
    pub chunk: usize,
    /// Submit with `sbatch`.
    pub submit: bool,
}

/// One task of the array.
#[derive(Clone, Debug, PartialEq)]
pub struct Task {
    /// `SLURM_ARRAY_TASK_ID`.
    pub index: usize,
    /// Its trials.
    pub trials: Vec<String>,
    /// Its log of the latest submission that ran it.
    pub log: String,
}

fn dir(out: &Path) -> PathBuf {
    out.join("slurm")
}

/// Whether `out` holds a Slurm array.
pub fn has_array(out: &Path) -> bool {
    dir(out).join("tasks.csv").is_file()
}

/// `'text'` for the shell.
fn quoted(p: &Path) -> String {
    format!("'{}'", p.display().to_string().replace('\'', "'\\''"))
}

/// Writes `OUT/slurm/fit.sbatch` and `tasks.csv` for the trials of `manifest`; returns the
/// script's path.
pub fn write_array(
    manifest: &Manifest,
    out: &Path,
    opts: &SlurmOptions,
) -> Result<PathBuf, Failure> {
    if opts.chunk == 0 || opts.cpus_per_task == 0 {
        return Err(Failure::usage(format!(
            "--chunk {} / --cpus-per-task {}: expected at least 1",
            opts.chunk, opts.cpus_per_task
        )));
    }
    let d = dir(out);
    let logs = d.join("logs");
    std::fs::create_dir_all(&logs).map_err(Failure::io(&logs))?;
    let tasks: Vec<&[String]> = manifest.trials.chunks(opts.chunk).collect();
    let mut csv = String::from("task,trials\n");
    let mut cases = String::new();
    for (i, t) in tasks.iter().enumerate() {
        csv += &format!("{i},{}\n", t.join(";"));
        cases += &format!("  {i}) TRIALS={} ;;\n", t.join(","));
    }
    let path = d.join("tasks.csv");
    std::fs::write(&path, csv).map_err(Failure::io(&path))?;
    let here = std::env::current_dir()
        .map_err(|e| Failure::runtime(format!("the working directory: {e}")))?;
    let stance = std::env::current_exe()
        .map_err(|e| Failure::runtime(format!("the stance executable: {e}")))?;
    let mut head = format!(
        "#!/bin/bash\n\
         # The fits of {} trials as a job array, written by `stance fit --slurm` (docs/cluster.md).\n\
         # Each task runs the very `stance fit` of its trials into {}; `stance fit --collect {}`\n\
         # makes the table and report when the array is done.\n\
         #SBATCH --job-name=stance-fit\n\
         #SBATCH --array=0-{}\n\
         #SBATCH --cpus-per-task={}\n\
         #SBATCH --chdir={}\n\
         #SBATCH --output={}/%A_%a.out\n",
        manifest.trials.len(),
        out.display(),
        out.display(),
        tasks.len() - 1,
        opts.cpus_per_task,
        here.display(),
        logs.display(),
    );
    if let Some(p) = &opts.partition {
        head += &format!("#SBATCH --partition={p}\n");
    }
    if let Some(t) = &opts.time {
        head += &format!("#SBATCH --time={t}\n");
    }
    let script = format!(
        "{head}set -eu\ncase \"$SLURM_ARRAY_TASK_ID\" in\n{cases}  *) echo \"no task $SLURM_ARRAY_TASK_ID\" >&2; exit 2 ;;\nesac\n\
         exec {} fit {} --trials \"$TRIALS\" --template {} --seeds {} --max-evaluations {}{}{} --jobs {} --fits-only --out {}\n",
        quoted(&stance),
        quoted(&manifest.data),
        quoted(&manifest.template),
        manifest.seeds,
        manifest.max_evaluations,
        if manifest.method.is_measures() {
            String::new()
        } else {
            format!(" --method {}", manifest.method.name())
        },
        if manifest.start == 0 {
            String::new()
        } else {
            format!(" --start {}", manifest.start)
        },
        opts.cpus_per_task,
        quoted(out),
    );
    let path = d.join("fit.sbatch");
    std::fs::write(&path, script).map_err(Failure::io(&path))?;
    Ok(path)
}

/// `sbatch --parsable [--array=ARRAY] SCRIPT`: the job id (recorded in `jobs.txt`).
pub fn submit_array(script: &Path, out: &Path, array: Option<&str>) -> Result<String, Failure> {
    let mut c = Command::new("sbatch");
    c.arg("--parsable");
    if let Some(a) = array {
        c.arg(format!("--array={a}"));
    }
    let o = c.arg(script).output().map_err(|e| {
        Failure::runtime(format!(
            "sbatch: {e}: Slurm's sbatch is needed to submit (the script is {}; submit it on the cluster's login node)",
            script.display()
        ))
    })?;
    if !o.status.success() {
        return Err(Failure::runtime(format!(
            "sbatch {}: {}",
            script.display(),
            String::from_utf8_lossy(&o.stderr).trim()
        )));
    }
    let text = String::from_utf8_lossy(&o.stdout);
    let job = text.trim().split(';').next().unwrap_or("").to_string();
    if job.is_empty() || !job.chars().all(|c| c.is_ascii_digit()) {
        return Err(Failure::runtime(format!(
            "sbatch --parsable said `{}`: expected a job id",
            text.trim()
        )));
    }
    let path = dir(out).join("jobs.txt");
    let mut jobs = std::fs::read_to_string(&path).unwrap_or_default();
    jobs += &format!("{job} {}\n", array.unwrap_or("all"));
    std::fs::write(&path, jobs).map_err(Failure::io(&path))?;
    Ok(job)
}

/// Submits the whole array of `script`.
pub fn submit(script: &Path, out: &Path) -> Result<String, Failure> {
    submit_array(script, out, None)
}

/// The tasks of `out`'s array (empty when it has none).
fn tasks(out: &Path) -> Vec<(usize, Vec<String>)> {
    let text = std::fs::read_to_string(dir(out).join("tasks.csv")).unwrap_or_default();
    text.lines()
        .skip(1)
        .filter_map(|l| {
            let (i, t) = l.split_once(',')?;
            Some((i.parse().ok()?, t.split(';').map(str::to_string).collect()))
        })
        .collect()
}

/// The latest job that ran task `index` (by `jobs.txt`).
fn job_of(out: &Path, index: usize) -> Option<String> {
    let text = std::fs::read_to_string(dir(out).join("jobs.txt")).ok()?;
    text.lines().rev().find_map(|l| {
        let (job, array) = l.split_once(' ')?;
        let ran = array == "all" || array.split(',').any(|a| a.parse() == Ok(index));
        ran.then(|| job.to_string())
    })
}

/// The task of `trial`, with its log, when `out` has an array.
pub fn task_of(out: &Path, trial: &str) -> Option<Task> {
    let (index, trials) = tasks(out)
        .into_iter()
        .find(|(_, t)| t.iter().any(|x| x == trial))?;
    let log = match job_of(out, index) {
        Some(job) => dir(out).join("logs").join(format!("{job}_{index}.out")),
        None => dir(out)
            .join("logs")
            .join(format!("<job>_{index}.out (never submitted)")),
    };
    Some(Task {
        index,
        trials,
        log: log.display().to_string(),
    })
}

/// Submits again the tasks of the `missing` trials; returns the job id and the tasks.
pub fn resubmit(out: &Path, missing: &[String]) -> Result<(String, Vec<usize>), Failure> {
    let mut idx: Vec<usize> = missing
        .iter()
        .filter_map(|t| task_of(out, t).map(|t| t.index))
        .collect();
    idx.sort_unstable();
    idx.dedup();
    if idx.is_empty() {
        return Err(Failure::usage(format!(
            "--resubmit-failed: {} has no Slurm task of the missing trials {missing:?}",
            out.display()
        )));
    }
    let array = idx
        .iter()
        .map(usize::to_string)
        .collect::<Vec<_>>()
        .join(",");
    let job = submit_array(&dir(out).join("fit.sbatch"), out, Some(&array))?;
    Ok((job, idx))
}
