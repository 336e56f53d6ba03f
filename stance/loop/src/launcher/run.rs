//! `stance run`: starts estimator, controller and plant as child processes, supervises them,
//! and writes the run directory (also when a process fails or the run is interrupted).

use super::Overrides;
use super::children::Spawner;
use super::sentinel::{HostIdle, IdlePoll, Sentinel, TimerSettings};
use super::supervise::{Ending, ExternalWatch, Supervision, Supervisor};
use crate::core::rundir::{self, Summarised};
use crate::core::{Failure, Role};
use serde_json::{Value, json};
use stance_common::wire::services;
use stance_common::{Mode, Scenario};
use std::path::{Path, PathBuf};

/// Options of `stance run`.
pub struct RunOptions {
    /// Scenario file.
    pub scenario: PathBuf,
    /// Pacing.
    pub mode: Mode,
    /// Duration, rate and horizon overrides.
    pub overrides: Overrides,
    /// Instance name (default `run<pid>`).
    pub instance: Option<String>,
    /// Run directory (default `runs/<scenario>-<unix seconds>`).
    pub out: Option<PathBuf>,
    /// Bare chain (no work): the benchmark baseline.
    pub bare: bool,
    /// A role left to an external program.
    pub external: Option<Role>,
    /// Keep the loop's CPU awake (`--idle-poll`: `[realtime] idle_poll = true`).
    pub idle_poll: bool,
    /// The plant's body as an FMU (`--fmu MODEL.fmu`, mapped by `[plant.fmu]`).
    pub fmu: Option<PathBuf>,
    /// The plant is on another host, reached through a tunnel (`--remote-plant`).
    pub remote_plant: bool,
    /// What to do when the estimator or controller dies.
    pub supervision: Supervision,
    /// Record the run's channels (`--record`): started once the run directory exists and
    /// before the processes (so it sees tick 0), finished after they have stopped. The loop
    /// knows no recorder; the binary passes `stance-monitor`'s in.
    pub record: Option<StartRecorder>,
}

/// Starts a recorder of `instance` into the run directory `dir`; returns once it is subscribed.
pub type StartRecorder = fn(instance: &str, dir: &Path) -> Result<Box<dyn RunHook>, Failure>;

/// Something running beside the loop for the whole run (`stance run --record`'s recorder).
pub trait RunHook {
    /// Stops it once the loop's processes have ended; what it did, for `summary.json`'s
    /// `processes.recording` (it prints its own one-line summary).
    fn finish(self: Box<Self>) -> Result<Value, Failure>;
}

/// A finished run: its directory, what was merged and summarised (`None` when no table
/// could be merged), and how it ended.
pub struct Finished {
    /// The run directory.
    pub dir: PathBuf,
    /// The merged trajectory and `summary.json`.
    pub summarised: Option<Summarised>,
    /// `Err` when a process failed or the run was interrupted (the directory is written).
    pub result: Result<(), Failure>,
}

/// Runs the loop. `Err` only when the run could not start (bad input, an instance in use);
/// after that, every outcome is a [`Finished`] with its run directory.
pub fn run(opts: RunOptions) -> Result<Finished, Failure> {
    let mut scenario = opts.overrides.resolve(&opts.scenario)?;
    scenario.realtime.idle_poll |= opts.idle_poll;
    super::preflight::check(&scenario, &opts.scenario)?;
    if let Some(f) = &opts.fmu {
        // Before anything is written or started: a mismatch is bad input (exit 2).
        super::preflight::check_fmu(&scenario, f)?;
    }
    let instance = opts
        .instance
        .clone()
        .unwrap_or_else(|| format!("run{}", std::process::id()));
    claim_instance(&instance)?;
    let dir = rundir::create(opts.out.clone(), &scenario)?;
    stance_common::signals::install();
    let mut spawner = Spawner::new(
        dir.join("scenario.toml"),
        instance.clone(),
        opts.mode,
        dir.clone(),
        opts.bare,
    )?;
    println!(
        "stance: run {} ({} mode, {} s, instance {instance}) → {}",
        scenario.name,
        opts.mode,
        scenario.duration_s,
        dir.display()
    );
    process_args(&opts, &mut spawner);
    let (host, host_note) = host_note(&scenario, opts.mode);
    let recorder = opts
        .record
        .map(|start| start(&instance, &dir))
        .transpose()?;
    let sentinel = start_sentinel(&scenario, opts.mode);
    let idle_poll = start_idle_poll(&scenario, opts.mode);
    let left_out = if opts.remote_plant {
        Some(Role::Plant)
    } else {
        opts.external
    };
    let mut sup = Supervisor::start(&spawner, left_out, opts.supervision)?;
    let mut external = if opts.remote_plant {
        Some(ExternalWatch::remote_plant(&instance)?)
    } else {
        opts.external
            .map(|r| ExternalWatch::new(r, &instance))
            .transpose()?
    };
    let mut ending = sup.watch(scenario.fallback.kind, external.as_mut())?;
    if let Some(f) = &ending.failure {
        eprintln!("stance: {f}; stopping the others");
    }
    if ending.interrupted {
        eprintln!("stance: interrupted; stopping the loop and writing what was recorded");
    }
    sup.stop_all(&mut ending);
    let mut processes = sup.processes_json(&dir, &ending);
    if let Some(x) = &external {
        processes["external"] = x.to_json();
    }
    processes["host"] = json!({
        "cpuidle_driver": host.driver,
        "halts_when_idle": host.halts(),
        "idle_poll": scenario.realtime.idle_poll,
        "noted": host_note.is_some(),
    });
    if left_out == Some(Role::Plant)
        && let Some(k) = processes["estimator"]["stats"]["fell_at_tick"].as_u64()
    {
        let t = k as f64 * scenario.dt_s;
        eprintln!(
            "stance: the body fell at tick {k} (t = {t:.2} s): a measured joint angle beyond 90° (if it fell at once, check the plant's sign of torque: docs/protocol.md)"
        );
        processes["fell_at_s"] = serde_json::json!(t);
    }
    drop(external);
    drop(idle_poll);
    if let Some(r) = recorder {
        match r.finish() {
            Ok(rec) => processes["recording"] = rec,
            Err(e) => eprintln!("stance: the recording: {}", e.message),
        }
    }
    if let Some(s) = sentinel {
        match s.finish().save(&dir, "sentinel") {
            Ok(v) => processes["sentinel"] = v,
            Err(e) => eprintln!("stance: the sentinel's files: {}: {e}", dir.display()),
        }
    }
    let summarised = summarise(&dir, &scenario, opts.mode, processes)?;
    let Ending {
        failure,
        unrecovered,
        interrupted,
    } = ending;
    let result = match (failure.or(unrecovered), interrupted) {
        (Some(f), _) => Err(Failure::runtime(f)),
        (None, true) => Err(Failure::interrupted()),
        _ => summarised.as_ref().map_or(Ok(()), |s| {
            ended_early(&s.summary, left_out == Some(Role::Plant))
        }),
    };
    Ok(Finished {
        dir,
        summarised,
        result,
    })
}

/// The processes' arguments the run's options add: the plant on another host, the FMU body,
/// the last tick that ends a run around a plant not the launcher's own.
fn process_args(opts: &RunOptions, spawner: &mut Spawner) {
    if opts.remote_plant {
        spawner.extra_args.push("--remote-plant".into());
    }
    if let Some(f) = &opts.fmu {
        spawner.plant_args = vec!["--fmu".into(), f.clone().into()];
    }
    if opts.remote_plant || opts.external == Some(Role::Plant) {
        // The plant is not ours: it may run past this run's last tick.
        spawner.extra_args.push("--last-tick-ends".into());
    }
}

/// The host's idle state, and the line a real-time run prints at its start when the host's
/// own limit will show in its misses (printed here).
fn host_note(scenario: &Scenario, mode: Mode) -> (HostIdle, Option<String>) {
    let host = HostIdle::read();
    let note = (mode == Mode::Realtime)
        .then(|| host.warning(1.0 / scenario.dt_s, scenario.realtime.idle_poll))
        .flatten();
    if let Some(line) = &note {
        eprintln!("{line}");
    }
    (host, note)
}

/// `Err` (exit code 3) when the plant did not reach the scenario's last tick: the body fell,
/// or the plant (an external one) stopped early.
fn ended_early(summary: &serde_json::Value, external_plant: bool) -> Result<(), Failure> {
    let (samples, expected) = (
        summary["samples"].as_u64().unwrap_or(0),
        summary["expected_samples"].as_u64().unwrap_or(0),
    );
    // Ticks the plant reached: its last tick's, even when samples were lost on the way.
    let reached = summary["last_tick"].as_u64().map_or(samples, |k| k + 1);
    if reached >= expected {
        return Ok(());
    }
    let why = if summary["processes"]["fell_at_s"].is_f64()
        || summary["processes"]["plant"]["stats"]["fell_at_tick"].is_u64()
    {
        "the body fell"
    } else if external_plant {
        "the external plant stopped early"
    } else {
        "the plant stopped early"
    };
    Err(Failure::ended_early(format!(
        "the run ended after {reached} of {expected} ticks: {why} (exit code 3; the run directory is written)"
    )))
}

/// The sentinel timer for a real-time run (`[realtime] sentinel`), at the sampling period.
fn start_sentinel(scenario: &Scenario, mode: Mode) -> Option<Sentinel> {
    if mode != Mode::Realtime || !scenario.realtime.sentinel {
        return None;
    }
    let (cpu, fifo_priority) = scenario.realtime.sentinel_placement();
    let period_ns = (scenario.dt_s * 1e9).round() as u64;
    Sentinel::start(TimerSettings {
        period_ns,
        cpu,
        fifo_priority,
        stall_ns: TimerSettings::stall_threshold_ns(period_ns),
    })
    .map_err(|e| {
        eprintln!("stance: warning: no sentinel timer ({e}); host stalls are not told apart")
    })
    .ok()
}

/// The idle-poll thread of a real-time run that asks for it, on the plant's CPU (the loop
/// CPU when the plant is not pinned).
fn start_idle_poll(scenario: &Scenario, mode: Mode) -> Option<IdlePoll> {
    if mode != Mode::Realtime || !scenario.realtime.idle_poll {
        return None;
    }
    let cpu = scenario
        .realtime
        .sentinel_placement()
        .0
        .unwrap_or_else(stance_common::scenario::loop_cpu);
    IdlePoll::start(cpu)
        .map_err(|e| eprintln!("stance: warning: no idle-poll thread ({e})"))
        .ok()
}

/// Checks the instance name, removes the stale resources of its dead nodes, and refuses an
/// instance a live loop is using.
fn claim_instance(instance: &str) -> Result<(), Failure> {
    if instance.is_empty()
        || !instance
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_".contains(c))
    {
        return Err(Failure::usage(format!(
            "--instance {instance:?}: expected letters, digits, '-' or '_'"
        )));
    }
    let node = services::node("launcher", instance)?;
    let (cleaned, failed) = services::cleanup_dead_nodes_of(instance);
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
    let live = services::live_nodes_of(instance);
    drop(node);
    if !live.is_empty() {
        let who: Vec<String> = live.iter().map(|(r, p)| format!("{r} (pid {p})")).collect();
        return Err(Failure::usage(format!(
            "instance `{instance}` is in use by a live loop: {}; choose another --instance",
            who.join(", ")
        )));
    }
    Ok(())
}

/// Merges the tables and writes `summary.json`, once; when no table could be merged,
/// `summary.json` records the processes only.
fn summarise(
    dir: &std::path::Path,
    scenario: &Scenario,
    mode: Mode,
    mut processes: Value,
) -> Result<Option<Summarised>, Failure> {
    match rundir::merge(dir) {
        Ok((trajectory, recovered)) => {
            if !recovered.is_empty() {
                eprintln!(
                    "stance: recovered from .partial spools: {}",
                    Value::Array(recovered.clone())
                );
                processes["recovered_tables"] = Value::Array(recovered);
            }
            let summary = rundir::summarize(dir, scenario, &trajectory, mode.as_str(), processes)
                .map_err(Failure::io(dir))?;
            Ok(Some(Summarised {
                trajectory,
                summary,
            }))
        }
        Err(e) => {
            eprintln!(
                "stance: no trajectory could be merged ({e}); summary.json records the processes only"
            );
            let v = json!({"scenario": scenario.name, "mode": mode.as_str(), "samples": 0, "processes": processes});
            std::fs::write(
                dir.join("summary.json"),
                serde_json::to_string_pretty(&v).expect("plain data"),
            )
            .map_err(Failure::io(dir))?;
            Ok(None)
        }
    }
}
