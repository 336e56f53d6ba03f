//! Each command, handed to its room; what a finished run or simulation prints.

use super::{Cli, Command, FitCli, ProcCli, RunCli, SimulateCli};
use stance_common::Scenario;
use stance_lab::{analyze, fit, human, model, recording, report, reproduce, solve, torque_map};
use stance_loop::core::rundir::{self, Summarised};
use stance_loop::core::{Failure, Role};
use stance_loop::launcher::preflight;
use stance_loop::launcher::run::{RunOptions, run};
use stance_loop::launcher::simulate::simulate;
use stance_loop::launcher::supervise::{OnDeath, Supervision};
use stance_loop::procs::{self, ProcArgs};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Runs the command: each one handed to the crate that owns it.
pub fn execute(cli: Cli) -> Result<(), Failure> {
    match cli.command {
        Command::Model(a) => model::run(&a.overrides.resolve(&a.scenario)?, a.json),
        Command::Solve(a) => solve::run(
            &a.scenario,
            a.x0,
            a.horizon,
            a.repeat,
            a.line_search,
            a.json,
        ),
        Command::Tunnel(a) => tunnel(&a.args),
        Command::Run(a) => run_loop(a),
        Command::Simulate(a) => simulate_loop(a),
        Command::Fit(a) => fit_recording(a),
        Command::Human(a) => {
            let work = a.work.unwrap_or_else(|| rundir::default_dir("human"));
            human::human(
                &a.data,
                &a.thesis,
                &a.template,
                &a.out,
                &work,
                a.max_evaluations,
                a.fits.as_deref(),
            )?;
            println!("{}", a.out.join("HUMAN.md").display());
            Ok(())
        }
        Command::Analyze(a) => analyze::command(&a.run_dir, a.json),
        Command::TorqueMap(a) => {
            let mut s = Scenario::load(&a.scenario)?;
            if let Some(l) = a.line_search {
                s.controller.line_search = l;
            }
            let stem = format!("torque-map-{}", s.name);
            let info = torque_map::torque_map(&s, a.coarsen, &a.out, &stem)?;
            torque_map::print(&info, &s, &a.out, &stem);
            Ok(())
        }
        Command::Reproduce(a) => {
            let o = reproduce::ReproduceOptions {
                quick: a.quick,
                out: a.out,
                doc: a.doc,
                scenarios: a.scenarios,
                data: a.data,
            };
            if a.sweep {
                reproduce::sweep(&o, &reproduce::SweepOptions { only: a.only })
            } else {
                reproduce::reproduce(&o)
            }
        }
        Command::Report(a) => report_dir(&a.run_dir),
        Command::Top(a) if a.once => stance_monitor::top::once(a.instance.as_deref(), a.json),
        Command::Top(a) => stance_monitor::tui::run(a.instance.as_deref()),
        Command::Record(a) => {
            stance_monitor::record::record(&a.instance, &a.out, a.duration, a.scenario.as_deref())
                .map(|_| ())
        }
        Command::Replay(a) => {
            let v = stance_monitor::replay::replay(&a.file, a.role, a.scenario.as_deref(), a.out)?;
            stance_monitor::replay::tell(&v, a.role, a.json)
        }
        Command::CheckPeer(a) => {
            stance_monitor::check_peer::run(a.role, &a.instance, &a.scenario, a.seconds)
        }
        Command::Timer(a) => {
            let s = a.overrides.resolve(&a.scenario)?;
            stance_loop::launcher::sentinel::timer_command(&s, s.duration_s, &a.out)
        }
        Command::Cleanup => cleanup(),
        Command::Plant(p) => process(Role::Plant, p),
        Command::FmuPlant(f) => process(
            Role::Plant,
            ProcCli {
                scenario: f.scenario,
                instance: f.instance,
                mode: f.mode,
                out: f.out,
                bare: false,
                incarnation: 0,
                iteration_caps: None,
                remote_plant: false,
                last_tick_ends: false,
                fmu: Some(f.model),
            },
        ),
        Command::Estimator(p) => process(Role::Estimator, p),
        Command::Controller(p) => process(Role::Controller, p),
    }
}

/// `stance run`: the loop, its summary and report, the run directory whatever happened.
fn run_loop(a: RunCli) -> Result<(), Failure> {
    let finished = run(RunOptions {
        scenario: a.scenario,
        mode: a.mode,
        overrides: a.overrides,
        instance: a.instance,
        out: a.out,
        bare: a.bare,
        idle_poll: a.idle_poll,
        fmu: a.fmu,
        external: a.external,
        remote_plant: a.remote_plant,
        record: a.record.then_some(
            stance_monitor::record::start_run_recorder as stance_loop::launcher::run::StartRecorder,
        ),
        supervision: Supervision {
            on_death: if a.restart {
                OnDeath::Restart
            } else {
                a.on_death
            },
            max_restarts: a.max_restarts,
            restart_delay: Duration::from_millis(a.restart_delay_ms),
        },
    })?;
    if let Some(s) = &finished.summarised {
        finish(&finished.dir, s);
    }
    println!("run directory: {}", finished.dir.display());
    finished.result
}

/// `stance simulate`: the same step code in one process.
fn simulate_loop(a: SimulateCli) -> Result<(), Failure> {
    let s = a.overrides.resolve(&a.scenario)?;
    preflight::check(&s, &a.scenario)?;
    let dir = rundir::create(a.out, &s)?;
    let summarised = simulate(&s, &dir, true)?;
    rundir::print_summary(&summarised.summary);
    report::draw(&dir, &s, &summarised)?;
    println!("run directory: {}", dir.display());
    Ok(())
}

/// `stance fit`.
fn fit_recording(a: FitCli) -> Result<(), Failure> {
    let Some(recording) = a.recording.clone() else {
        return collect_population(&a);
    };
    if recording.is_dir() {
        return fit_population(a, recording);
    }
    let out = a.out.unwrap_or_else(|| {
        let stem = recording::Recording::stem_of(&recording);
        rundir::default_dir(&format!("fit-{stem}"))
    });
    let req = fit::FitRequest {
        recording: &recording,
        template: &a.template,
        out: &out,
        body: (a.mass_kg, a.height_m),
        seeds: a.seeds,
        max_evaluations: a.max_evaluations,
        start: a.start,
        progress: !a.json && std::io::IsTerminal::is_terminal(&std::io::stderr()),
    };
    let (r, whittle) = match a.method {
        fit::Method::Measures => (fit::fit(&req)?, None),
        fit::Method::Whittle => {
            let (r, w) = fit::whittle::fit(&req)?;
            (r, Some(w))
        }
    };
    if a.json {
        let mut v = serde_json::to_value(&r).expect("plain data");
        if let Some(w) = &whittle {
            v["whittle"] = serde_json::to_value(w).expect("plain data");
        }
        println!("{}", serde_json::to_string_pretty(&v).expect("plain data"));
    } else {
        fit::print(&r);
        if let Some(w) = &whittle {
            fit::whittle::print(w);
        }
        println!("fit directory: {}", out.display());
    }
    Ok(())
}

/// `stance fit DIR`: the population (stance_lab::population).
fn fit_population(a: FitCli, data: PathBuf) -> Result<(), Failure> {
    use stance_lab::population::{self, Outcome, PopulationRequest, Settings, slurm};
    if let (Some(seeds), Some(table)) = (&a.stand_seeds, &a.table) {
        let t = population::Table::load(table)?;
        let all = population::stands(&t, &data, a.trials.as_deref(), seeds, a.jobs)?;
        let fell: Vec<&population::Stand> = all.iter().filter(|s| !s.stood).collect();
        for s in &fell {
            println!("{}: seed {} fell", s.trial, s.seed);
        }
        println!(
            "{} of {} simulations stood ({} fitted models of {}, seeds {:?})",
            all.len() - fell.len(),
            all.len(),
            all.len() / seeds.len().max(1),
            table.display(),
            seeds
        );
        return if fell.is_empty() {
            Ok(())
        } else {
            Err(Failure::runtime(format!(
                "{} of {} simulations fell",
                fell.len(),
                all.len()
            )))
        };
    }
    let from_table = a.table.clone();
    let out = a
        .out
        .or_else(|| {
            from_table
                .as_ref()
                .and_then(|t| t.parent().map(Path::to_path_buf))
        })
        .unwrap_or_else(|| rundir::default_dir("population"));
    let outcome = population::run(&PopulationRequest {
        settings: Settings {
            data,
            template: a.template,
            seeds: a.seeds,
            max_evaluations: a.max_evaluations,
            method: a.method,
            start: a.start,
        },
        only: a.trials,
        out: out.clone(),
        jobs: a.jobs,
        fits_only: a.fits_only,
        table: a.table,
        report: a.report.clone(),
        slurm: a.slurm.then_some(slurm::SlurmOptions {
            partition: a.partition,
            time: a.time,
            cpus_per_task: a.cpus_per_task,
            chunk: a.chunk,
            submit: a.submit,
        }),
        compare: a.compare,
        whittle: a.whittle,
        refits: a.refit,
    })?;
    match outcome {
        Outcome::Table(t) => print_population(&t, &out, a.report.as_deref()),
        Outcome::Fitted(n) => println!("{n} trials fitted into {}", out.join("trials").display()),
        Outcome::Submitted { script, job } => match job {
            Some(j) => println!(
                "submitted job {j} ({}); when it is done: stance fit --collect {}",
                script.display(),
                out.display()
            ),
            None => println!(
                "wrote {}; submit it with `sbatch {}`, then: stance fit --collect {}",
                script.display(),
                script.display(),
                out.display()
            ),
        },
    }
    Ok(())
}

/// `stance fit --collect OUT [--resubmit-failed]`.
fn collect_population(a: &FitCli) -> Result<(), Failure> {
    use stance_lab::population::{self, slurm};
    let out = a
        .collect
        .clone()
        .expect("clap: --collect when no RECORDING");
    let c = population::collect_dir(
        &out,
        a.report.as_deref(),
        &a.compare,
        a.whittle.as_deref(),
        &a.refit,
    )?;
    if c.missing.is_empty() {
        print_population(&c.table, &out, a.report.as_deref());
        return Ok(());
    }
    let said = population::describe_missing(&out, &c);
    if !a.resubmit_failed {
        return Err(Failure::runtime(said));
    }
    eprintln!("{said}");
    let ids: Vec<String> = c.missing.iter().map(|(t, _)| t.clone()).collect();
    let (job, tasks) = slurm::resubmit(&out, &ids)?;
    println!(
        "resubmitted tasks {tasks:?} as job {job}; when it is done: stance fit --collect {}",
        out.display()
    );
    Ok(())
}

fn print_population(t: &stance_lab::population::Table, out: &Path, report: Option<&Path>) {
    let within = t.rows.iter().filter(|r| r.all_within()).count();
    println!(
        "{within} of {} trials fitted within every target; table: {}; report: {}",
        t.rows.len(),
        out.join("population.json").display(),
        report
            .map_or_else(|| out.join("POPULATION.md"), Path::to_path_buf)
            .display()
    );
}

/// `stance report`: a run directory's report, or a `loop-bench` directory's.
fn report_dir(run_dir: &Path) -> Result<(), Failure> {
    if stance_lab::bench_report::is_bench_dir(run_dir) {
        stance_lab::bench_report::draw(run_dir)?;
        println!("report: {}", run_dir.join("bench.md").display());
    } else {
        report::regenerate(run_dir)?;
        println!("report: {}", run_dir.join("report.md").display());
    }
    Ok(())
}

/// The end of a run with a merged trajectory: the summary table, then the report.
fn finish(dir: &Path, s: &Summarised) {
    rundir::print_summary(&s.summary);
    let drawn = Scenario::load(dir.join("scenario.toml"))
        .map_err(Failure::from)
        .and_then(|scenario| report::draw(dir, &scenario, s));
    if let Err(e) = drawn {
        eprintln!("stance: the report could not be drawn: {}", e.message);
    }
}

/// `stance tunnel ARGS`: the `stance-tunnel` binary beside this one, in this process's place.
/// It is a package of its own (it links Zenoh, which nothing else needs), so a `stance` built
/// alone has none beside it: then say the one command that builds it.
fn tunnel(args: &[String]) -> Result<(), Failure> {
    use std::os::unix::process::CommandExt;
    let exe = std::env::current_exe()
        .map_err(|e| Failure::runtime(format!("this binary's path: {e}")))?;
    let bin = exe.with_file_name("stance-tunnel");
    let release = exe.parent().and_then(Path::file_name) == Some("release".as_ref());
    let build = if release {
        "cargo build --release -p stance-tunnel"
    } else {
        "cargo build -p stance-tunnel"
    };
    if !bin.is_file() {
        return Err(Failure::runtime(format!(
            "the tunnel is not built: {} does not exist; build it with `{build}` (it brings Zenoh, a few minutes)",
            bin.display()
        )));
    }
    let err = std::process::Command::new(&bin).args(args).exec();
    Err(Failure::runtime(format!(
        "cannot start {} ({err}); rebuild it with `{build}`",
        bin.display()
    )))
}

/// One process of the loop, started by hand or by `stance run`.
fn process(role: Role, p: ProcCli) -> Result<(), Failure> {
    let scenario = Scenario::load(&p.scenario)?;
    let args = ProcArgs {
        instance: p.instance,
        mode: p.mode,
        out: p.out,
        bare: p.bare,
        incarnation: p.incarnation,
        iteration_caps: p.iteration_caps,
        remote_plant: p.remote_plant,
        last_tick_ends: p.last_tick_ends,
        fmu: p.fmu,
    };
    procs::run(role, &args, &scenario)
}

/// `stance cleanup`.
fn cleanup() -> Result<(), Failure> {
    let node = stance_common::wire::services::node("cleanup", &format!("c{}", std::process::id()))?;
    let (c, f) = stance_common::wire::services::cleanup_all_dead_nodes(&node);
    println!(
        "removed the stale iceoryx2 resources of {c} dead node(s){}",
        if f > 0 {
            format!("; {f} could not be removed")
        } else {
            String::new()
        }
    );
    Ok(())
}
