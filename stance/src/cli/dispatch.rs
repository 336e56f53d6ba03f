//! Each command, handed to its room; what a finished run or simulation prints.

use super::{Cli, Command, ProcCli};
use crate::core::rundir::{self, Summarised};
use crate::core::{Failure, Role};
use crate::lab::{
    analyze, check_peer, fit, human, model, recording, report, reproduce, solve, torque_map,
};
use crate::launcher::preflight;
use crate::launcher::run::{RunOptions, run};
use crate::launcher::simulate::simulate;
use crate::launcher::supervise::{OnDeath, Supervision};
use crate::procs::{self, ProcArgs};
use stance_common::Scenario;
use std::path::Path;
use std::time::Duration;

/// Runs the command.
pub fn execute(cli: Cli) -> Result<(), Failure> {
    match cli.command {
        Command::Model { scenario, json } => model::run(&scenario, json),
        Command::Solve {
            scenario,
            x0,
            horizon,
            repeat,
            line_search,
            json,
        } => solve::run(&scenario, x0, horizon, repeat, line_search, json),
        Command::Tunnel { args } => tunnel(&args),
        Command::Run {
            scenario,
            mode,
            overrides,
            instance,
            out,
            bare,
            external,
            remote_plant,
            on_death,
            restart,
            max_restarts,
            restart_delay_ms,
            record,
        } => {
            let finished = run(RunOptions {
                scenario,
                mode,
                overrides,
                instance,
                out,
                bare,
                external,
                remote_plant,
                record,
                supervision: Supervision {
                    on_death: if restart { OnDeath::Restart } else { on_death },
                    max_restarts,
                    restart_delay: Duration::from_millis(restart_delay_ms),
                },
            })?;
            if let Some(s) = &finished.summarised {
                finish(&finished.dir, s);
            }
            println!("run directory: {}", finished.dir.display());
            finished.result
        }
        Command::Simulate {
            scenario,
            overrides,
            out,
        } => {
            let s = overrides.resolve(&scenario)?;
            preflight::check(&s, &scenario)?;
            let dir = rundir::create(out, &s)?;
            let summarised = simulate(&s, &dir, true)?;
            rundir::print_summary(&summarised.summary);
            report::draw(&dir, &s, &summarised)?;
            println!("run directory: {}", dir.display());
            Ok(())
        }
        Command::Fit {
            recording,
            template,
            out,
            mass_kg,
            height_m,
            seeds,
            max_evaluations,
            json,
        } => {
            let out = out.unwrap_or_else(|| {
                let stem = recording::Recording::stem_of(&recording);
                rundir::default_dir(&format!("fit-{stem}"))
            });
            let r = fit::fit(&fit::FitRequest {
                recording: &recording,
                template: &template,
                out: &out,
                body: (mass_kg, height_m),
                seeds,
                max_evaluations,
                progress: !json && std::io::IsTerminal::is_terminal(&std::io::stderr()),
            })?;
            if json {
                println!("{}", serde_json::to_string_pretty(&r).expect("plain data"));
            } else {
                fit::print(&r);
                println!("fit directory: {}", out.display());
            }
            Ok(())
        }
        Command::Human {
            data,
            thesis,
            template,
            out,
            work,
            max_evaluations,
        } => {
            let work = work.unwrap_or_else(|| rundir::default_dir("human"));
            human::human(&data, &thesis, &template, &out, &work, max_evaluations)?;
            println!("{}", out.join("HUMAN.md").display());
            Ok(())
        }
        Command::Analyze { run_dir, json } if run_dir.is_file() => {
            let rec = recording::load(&run_dir)?;
            let m = analyze::recording_measures(&rec);
            if json {
                println!("{}", serde_json::to_string_pretty(&m).expect("plain data"));
            } else {
                analyze::print_measures(&run_dir.display().to_string(), &m);
            }
            Ok(())
        }
        Command::Analyze { run_dir, json } => analyze::analyze(&run_dir).map(|v| {
            if json {
                println!("{}", serde_json::to_string_pretty(&v).expect("plain data"));
            } else {
                analyze::print(&v);
            }
        }),
        Command::TorqueMap {
            scenario,
            coarsen,
            line_search,
            out,
        } => {
            let mut s = Scenario::load(&scenario)?;
            if let Some(l) = line_search {
                s.controller.line_search = l;
            }
            let stem = format!("torque-map-{}", s.name);
            let i = torque_map::torque_map(&s, coarsen, &out, &stem)?;
            println!(
                "torque map: {} solves ({} not converged; {} line search, Newton iterations median {}, p99 {}, max {}) in {:.1} s → {}/{stem}.csv, .svg",
                i.solves,
                i.not_converged,
                s.controller.line_search.as_str(),
                i.iterations.median,
                i.iterations.p99,
                i.iterations.max,
                i.seconds,
                out.display()
            );
            Ok(())
        }
        Command::Reproduce {
            quick,
            out,
            doc,
            scenarios,
            data,
            sweep,
            only,
        } => {
            let o = reproduce::ReproduceOptions {
                quick,
                out,
                doc,
                scenarios,
                data,
            };
            if sweep {
                reproduce::sweep(&o, &reproduce::SweepOptions { only })
            } else {
                reproduce::reproduce(&o)
            }
        }
        Command::Report { run_dir } if crate::lab::bench_report::is_bench_dir(&run_dir) => {
            crate::lab::bench_report::draw(&run_dir)?;
            println!("report: {}", run_dir.join("bench.md").display());
            Ok(())
        }
        Command::Report { run_dir } => {
            report::regenerate(&run_dir)?;
            println!("report: {}", run_dir.join("report.md").display());
            Ok(())
        }
        Command::Top {
            instance,
            once,
            json,
        } => {
            if once {
                crate::monitor::top::once(instance.as_deref(), json)
            } else {
                crate::monitor::tui::run(instance.as_deref())
            }
        }
        Command::Record {
            instance,
            out,
            duration,
            scenario,
        } => crate::monitor::record::record(&instance, &out, duration, scenario.as_deref())
            .map(|_| ()),
        Command::Replay {
            file,
            role,
            scenario,
            out,
            json,
        } => {
            let v = crate::monitor::replay::replay(&file, role, scenario.as_deref(), out)?;
            if json {
                println!(
                    "{}",
                    serde_json::to_string_pretty(&v.to_json()).expect("JSON")
                );
            }
            if v.identical() {
                let say = |line: String| {
                    if json {
                        eprintln!("{line}")
                    } else {
                        println!("{line}")
                    }
                };
                say(format!(
                    "replay: {} of {} recorded {} answers equal bit for bit ({} inputs fed)",
                    v.equal,
                    v.compared,
                    role.as_str(),
                    v.fed
                ));
                Ok(())
            } else {
                let first = v.first_difference.as_ref().map_or_else(
                    || "nothing to compare".to_string(),
                    |(seq, field, a, b)| {
                        format!("first at seq {seq}: {field} recorded {a}, replayed {b}")
                    },
                );
                Err(Failure::runtime(format!(
                    "replay: {} of {} recorded {} answers differ; {first}; largest difference {}",
                    v.compared - v.equal,
                    v.compared,
                    role.as_str(),
                    v.largest
                        .map_or("—".to_string(), |(d, seq)| format!("{d:e} at seq {seq}"))
                )))
            }
        }
        Command::CheckPeer {
            scenario,
            role,
            instance,
            seconds,
        } => check_peer::run(role, &instance, &scenario, seconds),
        Command::Timer {
            scenario,
            overrides,
            out,
        } => {
            let s = overrides.resolve(&scenario)?;
            crate::launcher::sentinel::timer_command(&s, s.duration_s, &out)
        }
        Command::Cleanup => cleanup(),
        Command::Plant(p) => process(Role::Plant, p),
        Command::Estimator(p) => process(Role::Estimator, p),
        Command::Controller(p) => process(Role::Controller, p),
    }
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

/// One process of the loop, started by hand or by `stance run`.
/// `stance tunnel ARGS`: the `stance-tunnel` binary beside this one, in this process's place
/// (it links Zenoh, which the loop processes never need).
fn tunnel(args: &[String]) -> Result<(), Failure> {
    use std::os::unix::process::CommandExt;
    let exe = std::env::current_exe()
        .map_err(|e| Failure::runtime(format!("this binary's path: {e}")))?;
    let bin = exe.with_file_name("stance-tunnel");
    let err = std::process::Command::new(&bin).args(args).exec();
    Err(Failure::runtime(format!(
        "cannot start {} ({err}): it is built beside `stance` (cargo build --release)",
        bin.display()
    )))
}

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
    };
    procs::run(role, &args, &scenario)
}

/// `stance cleanup`.
fn cleanup() -> Result<(), Failure> {
    let node = stance_common::services::node("cleanup", &format!("c{}", std::process::id()))?;
    let (c, f) = stance_common::services::cleanup_all_dead_nodes(&node);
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
