//! `stance run`: starts estimator, controller and plant as child processes, watches them,
//! and writes the run directory (also when a process fails or the run is interrupted).

use crate::procs::Mode;
use crate::signals::stop_requested;
use crate::{Failure, rundir};
use serde_json::{Value, json};
use stance_common::Scenario;
use stance_common::services;
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus};
use std::time::{Duration, Instant};

/// Options of `stance run`.
pub struct RunOptions {
    /// Scenario file.
    pub scenario: PathBuf,
    /// Pacing.
    pub mode: Mode,
    /// Duration override, s.
    pub duration_s: Option<f64>,
    /// Instance name (default `run<pid>`).
    pub instance: Option<String>,
    /// Run directory (default `runs/<scenario>-<unix seconds>`).
    pub out: Option<PathBuf>,
    /// Sampling-rate override, Hz.
    pub rate_hz: Option<f64>,
    /// Horizon override, stages.
    pub horizon: Option<usize>,
    /// Bare chain (no work): the benchmark baseline.
    pub bare: bool,
}

/// Loads the scenario with the overrides applied and validated: `--duration`, and
/// `--rate-hz` (the model is re-discretised at `1/F`, delays stay in milliseconds and are
/// re-rounded to samples, the horizon stays in steps unless `--horizon` says otherwise, a DARE
/// terminal cost is recomputed at the new interval).
pub fn resolve(
    path: &Path,
    duration_s: Option<f64>,
    rate_hz: Option<f64>,
    horizon: Option<usize>,
) -> Result<Scenario, Failure> {
    let mut s = Scenario::load(path)?;
    if let Some(f) = rate_hz {
        if !(f.is_finite() && (1.0..=100_000.0).contains(&f)) {
            return Err(Failure::usage(format!(
                "--rate-hz {f}: expected a rate from 1 to 100000 Hz"
            )));
        }
        s.dt_s = 1.0 / f;
    }
    if let Some(n) = horizon {
        s.controller.horizon = n;
    }
    if let Some(d) = duration_s {
        if !(d.is_finite() && d > 0.0) {
            return Err(Failure::usage(format!(
                "--duration {d}: expected a number of seconds > 0"
            )));
        }
        s.duration_s = d;
    }
    s.validate(&path.display().to_string())?;
    Ok(s)
}

/// Creates the run directory.
pub fn make_run_dir(out: Option<PathBuf>, scenario: &Scenario) -> Result<PathBuf, Failure> {
    let dir = out.unwrap_or_else(|| {
        let secs = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs())
            .unwrap_or(0);
        PathBuf::from("runs").join(format!("{}-{secs}", scenario.name))
    });
    std::fs::create_dir_all(&dir).map_err(|e| {
        Failure::runtime(format!(
            "cannot create run directory {}: {e}",
            dir.display()
        ))
    })?;
    rundir::write_scenario(&dir, scenario)
        .map_err(|e| Failure::runtime(format!("{}: {e}", dir.display())))?;
    Ok(dir)
}

fn describe(status: &ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!(
            "killed by signal {s}{}",
            if s == 9 {
                " (SIGKILL)"
            } else if s == 15 {
                " (SIGTERM)"
            } else {
                ""
            }
        ),
        _ => "unknown status".into(),
    }
}

fn terminate(child: &mut Child) {
    // SAFETY: plain kill(2) on our own child's pid.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
}

fn reap(name: &str, child: &mut Child, grace: Duration) -> ExitStatus {
    let t = Instant::now();
    loop {
        if let Ok(Some(s)) = child.try_wait() {
            return s;
        }
        if t.elapsed() > grace {
            eprintln!(
                "stance: {name} did not stop within {} s of SIGTERM; killing it",
                grace.as_secs()
            );
            let _ = child.kill();
            return child.wait().unwrap_or_else(|_| ExitStatus::from_raw(9));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Runs the loop.
pub fn run(opts: RunOptions) -> Result<(), Failure> {
    let scenario = resolve(&opts.scenario, opts.duration_s, opts.rate_hz, opts.horizon)?;
    let instance = opts
        .instance
        .unwrap_or_else(|| format!("run{}", std::process::id()));
    if instance.is_empty()
        || !instance
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_".contains(c))
    {
        return Err(Failure::usage(format!(
            "--instance {instance:?}: expected letters, digits, '-' or '_'"
        )));
    }
    let node = services::node("launcher", &instance)?;
    let (cleaned, failed) = services::cleanup_dead_nodes_of(&instance);
    if cleaned > 0 || failed > 0 {
        eprintln!(
            "stance: removed the stale iceoryx2 resources of {cleaned} dead node(s){}",
            if failed > 0 {
                format!(" ({failed} could not be removed)")
            } else {
                String::new()
            }
        );
    }
    let live = services::live_nodes_of(&instance);
    if !live.is_empty() {
        let who: Vec<String> = live.iter().map(|(r, p)| format!("{r} (pid {p})")).collect();
        return Err(Failure::usage(format!(
            "instance `{instance}` is in use by a live loop: {}; choose another --instance",
            who.join(", ")
        )));
    }
    drop(node);
    let dir = make_run_dir(opts.out, &scenario)?;
    crate::signals::install();

    let exe = std::env::current_exe()
        .map_err(|e| Failure::runtime(format!("cannot find the stance executable: {e}")))?;
    let resolved = dir.join("scenario.toml");
    let spawn = |role: &str| -> Result<Child, Failure> {
        Command::new(&exe)
            .arg(role)
            .arg(&resolved)
            .args([
                "--instance",
                &instance,
                "--mode",
                opts.mode.as_str(),
                "--out",
            ])
            .arg(&dir)
            .args(if opts.bare { &["--bare"][..] } else { &[][..] })
            .spawn()
            .map_err(|e| Failure::runtime(format!("cannot start {role}: {e}")))
    };
    println!(
        "stance: run {} ({} mode, {} s, instance {instance}) → {}",
        scenario.name,
        opts.mode.as_str(),
        scenario.duration_s,
        dir.display()
    );
    let t_start = Instant::now();
    let mut children: Vec<(&str, Child)> = Vec::new();
    for role in ["estimator", "controller", "plant"] {
        match spawn(role) {
            Ok(c) => children.push((role, c)),
            Err(e) => {
                for (_, c) in children.iter_mut() {
                    terminate(c);
                }
                return Err(e);
            }
        }
    }

    let mut exits: Vec<Option<ExitStatus>> = vec![None; children.len()];
    let mut failure: Option<String> = None;
    let mut interrupted = false;
    loop {
        for (i, (name, c)) in children.iter_mut().enumerate() {
            if exits[i].is_none()
                && let Ok(Some(s)) = c.try_wait()
            {
                exits[i] = Some(s);
                let is_plant = *name == "plant";
                if !s.success() || !is_plant {
                    failure.get_or_insert(format!(
                        "{name} (pid {}) stopped during the run: {}",
                        c.id(),
                        describe(&s)
                    ));
                }
            }
        }
        let plant_done = exits[2].is_some();
        if plant_done || failure.is_some() {
            break;
        }
        if stop_requested() {
            interrupted = true;
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    if let Some(f) = &failure {
        eprintln!("stance: {f}; stopping the others");
    }
    if interrupted {
        eprintln!("stance: interrupted; stopping the loop and writing what was recorded");
    }
    // Plant first (it owns the clock and the trajectory), then the others.
    for order in [2usize, 0, 1] {
        if exits[order].is_none() {
            let (name, c) = &mut children[order];
            terminate(c);
            exits[order] = Some(reap(name, c, Duration::from_secs(10)));
        }
    }
    for (i, (name, _)) in children.iter().enumerate() {
        let s = exits[i].expect("reaped");
        if !s.success() && failure.is_none() && !interrupted {
            failure = Some(format!("{name} did not stop cleanly: {}", describe(&s)));
            eprintln!("stance: {name} did not stop cleanly: {}", describe(&s));
        }
    }
    let mut procs = serde_json::Map::new();
    for (i, (name, c)) in children.iter().enumerate() {
        let s = exits[i].expect("reaped");
        let stats: Value = std::fs::read_to_string(dir.join(format!("{name}.json")))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or(Value::Null);
        procs.insert(
            (*name).into(),
            json!({"pid": c.id(), "exit": describe(&s), "success": s.success(), "stats": stats}),
        );
    }
    let mut processes = Value::Object(procs);
    processes["wall_time_s"] = json!(t_start.elapsed().as_secs_f64());
    if let Some(f) = &failure {
        processes["failure"] = json!(f);
    }
    if interrupted {
        processes["interrupted"] = json!(true);
    }
    let written = match rundir::merge(&dir) {
        Ok(traj) => rundir::summarize(&dir, &scenario, &traj, opts.mode.as_str(), processes.clone()).map(Some),
        Err(e) => {
            eprintln!("stance: no trajectory could be merged ({e}); summary.json records the processes only");
            let v = json!({"scenario": scenario.name, "mode": opts.mode.as_str(), "samples": 0, "processes": processes});
            std::fs::write(dir.join("summary.json"), serde_json::to_string_pretty(&v).expect("plain data")).map(|_| None)
        }
    }
    .map_err(|e| Failure::runtime(format!("{}: {e}", dir.display())))?;
    if let Some(s) = &written {
        rundir::print_summary(s);
        if let Err(e) = crate::report_cmd::report(&dir) {
            eprintln!("stance: the report could not be drawn: {}", e.message);
        }
    }
    println!("run directory: {}", dir.display());
    match (failure, interrupted) {
        (Some(f), _) => Err(Failure::runtime(f)),
        (None, true) => Err(Failure {
            code: 130,
            message: "interrupted".into(),
        }),
        _ => Ok(()),
    }
}
