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
    /// A role left to an external program.
    pub external: Option<Role>,
    /// What to do when the estimator or controller dies.
    pub supervision: Supervision,
}

/// What `stance run` does when the estimator or controller dies mid-run (the plant owns the
/// clock and the trajectory: its death always ends the run).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum OnDeath {
    /// Stop the loop and write the run directory.
    Stop,
    /// Keep the plant running to the end on its `[fallback]` law.
    Continue,
    /// Start a new process of that role, which resumes from the live measurements.
    Restart,
}

/// The supervision policy.
#[derive(Clone, Copy, Debug)]
pub struct Supervision {
    /// What to do on a death.
    pub on_death: OnDeath,
    /// Restarts allowed per role and run.
    pub max_restarts: u32,
    /// Delay between a death and its restart.
    pub restart_delay: Duration,
}

impl Default for Supervision {
    fn default() -> Self {
        Supervision {
            on_death: OnDeath::Stop,
            max_restarts: 3,
            restart_delay: Duration::from_millis(200),
        }
    }
}

/// One of the loop's three processes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Role {
    /// The plant (owns the clock).
    Plant,
    /// The estimator.
    Estimator,
    /// The controller.
    Controller,
}

impl Role {
    /// The subcommand name.
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Plant => "plant",
            Role::Estimator => "estimator",
            Role::Controller => "controller",
        }
    }
}

/// How long `stance run --external` waits for the external program.
pub const EXTERNAL_TIMEOUT: Duration = Duration::from_secs(60);

/// Publishers on the channel an external `role` publishes on (no port is created, so the
/// count is not disturbed).
fn external_publishers(
    node: &stance_common::services::NodeHandle,
    instance: &str,
    role: Role,
) -> Result<usize, Failure> {
    use iceoryx2::prelude::PortFactory;
    use stance_common::messages::{Estimate, Measurement, Torque};
    Ok(match role {
        Role::Plant => services::open::<Measurement>(node, instance)?
            .0
            .dynamic_config()
            .number_of_publishers(),
        Role::Estimator => services::open::<Estimate>(node, instance)?
            .0
            .dynamic_config()
            .number_of_publishers(),
        Role::Controller => services::open::<Torque>(node, instance)?
            .0
            .dynamic_config()
            .number_of_publishers(),
    })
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

/// Children get SIGTERM when the launcher dies (killed, or a panic on a closed stdout), so a
/// loop never outlives its launcher and each process still writes what it recorded.
trait PreExecHook {
    fn pre_exec_hook(&mut self) -> &mut Self;
}

impl PreExecHook for Command {
    fn pre_exec_hook(&mut self) -> &mut Self {
        use std::os::unix::process::CommandExt;
        // SAFETY: the closure calls only prctl(2), which is async-signal-safe.
        unsafe {
            self.pre_exec(|| {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                Ok(())
            })
        }
    }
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
    let spawn = |role: &str, incarnation: u32| -> Result<Child, Failure> {
        Command::new(&exe)
            .arg(role)
            .args(["--incarnation", &incarnation.to_string()])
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
            .pre_exec_hook()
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
    let external = opts.external.map(|r| r.as_str());
    for role in ["estimator", "controller", "plant"] {
        if Some(role) == external {
            continue;
        }
        match spawn(role, 0) {
            Ok(c) => children.push((role, c)),
            Err(e) => {
                for (_, c) in children.iter_mut() {
                    terminate(c);
                }
                return Err(e);
            }
        }
    }
    // The role that ends the run: our plant, or an external plant's publisher going away.
    let ext_node = match opts.external {
        Some(r) => {
            eprintln!(
                "stance: waiting for an external {} on instance `{instance}` (stance/{instance}/{}; up to {} s; see docs/protocol.md)",
                r.as_str(),
                match r {
                    Role::Plant => "measurement",
                    Role::Estimator => "estimate",
                    Role::Controller => "torque",
                },
                EXTERNAL_TIMEOUT.as_secs()
            );
            Some(services::node("launcher", &instance)?)
        }
        None => None,
    };
    let mut external_seen = false;

    let mut exits: Vec<Option<ExitStatus>> = vec![None; children.len()];
    let mut incarnations: Vec<u32> = vec![0; children.len()];
    let mut deaths: Vec<Value> = Vec::new();
    let mut unrecovered: Option<String> = None;
    let mut failure: Option<String> = None;
    let mut interrupted = false;
    let plant_idx = children.iter().position(|(n, _)| *n == "plant");
    let sup = opts.supervision;
    loop {
        for i in 0..children.len() {
            let (name, c) = &mut children[i];
            let name = *name;
            if exits[i].is_some() {
                continue;
            }
            let Ok(Some(s)) = c.try_wait() else { continue };
            let pid = c.id();
            exits[i] = Some(s);
            if name == "plant" {
                if !s.success() {
                    failure.get_or_insert(format!(
                        "plant (pid {pid}) stopped during the run: {}",
                        describe(&s)
                    ));
                }
                continue;
            }
            let what = format!(
                "{name} (pid {pid}) stopped during the run: {}",
                describe(&s)
            );
            let t_s = t_start.elapsed().as_secs_f64();
            eprintln!("\nstance: {what} at {t_s:.2} s");
            let mut event = json!({"role": name, "pid": pid, "exit": describe(&s), "at_s": t_s, "incarnation": incarnations[i]});
            match sup.on_death {
                OnDeath::Stop => {
                    failure.get_or_insert(what);
                }
                OnDeath::Continue => {
                    eprintln!(
                        "stance: continuing without the {name}; the plant applies its fallback ({:?})",
                        scenario.fallback.kind
                    );
                    unrecovered.get_or_insert(format!(
                        "{what}; the run continued on the plant's fallback"
                    ));
                    event["action"] = json!("continued");
                }
                OnDeath::Restart if incarnations[i] >= sup.max_restarts => {
                    failure.get_or_insert(format!(
                        "{what}; not restarted: {} restarts of the {name} already (--max-restarts)",
                        incarnations[i]
                    ));
                    event["action"] = json!("gave up");
                }
                OnDeath::Restart => {
                    std::thread::sleep(sup.restart_delay);
                    let (cleaned, _) = services::cleanup_dead_nodes_of(&instance);
                    let n = incarnations[i] + 1;
                    match spawn(name, n) {
                        Ok(new) => {
                            eprintln!(
                                "stance: restarted the {name} (restart {n} of at most {}, pid {}; {cleaned} dead node(s) cleaned up)",
                                sup.max_restarts,
                                new.id()
                            );
                            event["action"] = json!("restarted");
                            event["restarted_at_s"] = json!(t_start.elapsed().as_secs_f64());
                            event["new_pid"] = json!(new.id());
                            children[i].1 = new;
                            exits[i] = None;
                            incarnations[i] = n;
                        }
                        Err(e) => {
                            failure.get_or_insert(format!(
                                "{what}; the restart failed: {}",
                                e.message
                            ));
                            event["action"] = json!("restart failed");
                        }
                    }
                }
            }
            deaths.push(event);
        }
        if let (Some(r), Some(node)) = (opts.external, &ext_node) {
            let n = external_publishers(node, &instance, r)?;
            if n > 0 && !external_seen {
                external_seen = true;
                eprintln!("stance: the external {} is connected", r.as_str());
            }
            if r == Role::Plant && external_seen && n == 0 {
                break;
            }
            if !external_seen && t_start.elapsed() > EXTERNAL_TIMEOUT {
                failure.get_or_insert(format!(
                    "no external {} appeared on instance `{instance}` within {} s",
                    r.as_str(),
                    EXTERNAL_TIMEOUT.as_secs()
                ));
            }
        }
        let plant_done = plant_idx.is_some_and(|i| exits[i].is_some());
        if plant_done || failure.is_some() {
            break;
        }
        if stop_requested() {
            interrupted = true;
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    drop(ext_node);
    if let Some(f) = &failure {
        eprintln!("stance: {f}; stopping the others");
    }
    if interrupted {
        eprintln!("stance: interrupted; stopping the loop and writing what was recorded");
    }
    // Plant first (it owns the clock and the trajectory), then the others.
    let mut order: Vec<usize> = plant_idx.into_iter().collect();
    order.extend((0..children.len()).filter(|i| Some(*i) != plant_idx));
    for i in order {
        if exits[i].is_none() {
            let (name, c) = &mut children[i];
            terminate(c);
            exits[i] = Some(reap(name, c, Duration::from_secs(10)));
        }
    }
    for (i, (name, _)) in children.iter().enumerate() {
        let s = exits[i].expect("reaped");
        if !s.success() && failure.is_none() && unrecovered.is_none() && !interrupted {
            failure = Some(format!("{name} did not stop cleanly: {}", describe(&s)));
            eprintln!("stance: {name} did not stop cleanly: {}", describe(&s));
        }
    }
    let mut procs = serde_json::Map::new();
    for (i, (name, c)) in children.iter().enumerate() {
        let s = exits[i].expect("reaped");
        let stem = if incarnations[i] == 0 {
            name.to_string()
        } else {
            format!("{name}.r{}", incarnations[i])
        };
        let stats: Value = std::fs::read_to_string(dir.join(format!("{stem}.json")))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or(Value::Null);
        procs.insert(
            (*name).into(),
            json!({"pid": c.id(), "exit": describe(&s), "success": s.success(), "restarts": incarnations[i], "stats": stats}),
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
    if !deaths.is_empty() {
        processes["deaths"] = Value::Array(deaths);
        processes["on_death"] = json!(format!("{:?}", sup.on_death).to_lowercase());
    }
    if let Some(r) = opts.external {
        processes["external"] = json!({"role": r.as_str(), "connected": external_seen});
    }
    let written = match rundir::merge(&dir) {
        Ok((traj, recovered)) => {
            if !recovered.is_empty() {
                eprintln!("stance: recovered from .partial spools: {}", Value::Array(recovered.clone()));
                processes["recovered_tables"] = Value::Array(recovered);
            }
            rundir::summarize(&dir, &scenario, &traj, opts.mode.as_str(), processes.clone()).map(Some)
        }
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
    match (failure.or(unrecovered), interrupted) {
        (Some(f), _) => Err(Failure::runtime(f)),
        (None, true) => Err(Failure {
            code: 130,
            message: "interrupted".into(),
        }),
        _ => Ok(()),
    }
}
