//! `stance`: the command-line front of the stance control loop.
//!
//! * `stance model SCENARIO [--json]`: the body model, its linearisation and discretisation;
//! * `stance solve SCENARIO [--x0 v,...] [--horizon N] [--repeat K] [--json]`: one MPC problem,
//!   exactly as solved, and its solution;
//! * `stance run SCENARIO [--mode realtime|lockstep] [--duration S] [--instance NAME] [--out DIR]`:
//!   the three-process loop over iceoryx2;
//! * `stance simulate SCENARIO [--duration S] [--out DIR]`: the same step code in one process;
//! * `stance plant|estimator|controller SCENARIO --instance NAME --out DIR [--mode M]`: one
//!   process of the loop, started by hand.
//!
//! Exit codes: 0 success, 1 a failure while running, 2 bad arguments or a bad scenario.

mod analyze_cmd;
mod dispatch;
mod model_cmd;
mod plots;
mod procs;
mod records;
mod report_cmd;
mod reproduce_cmd;
mod rt;
mod run_cmd;
mod rundir;
mod signals;
mod simulate_cmd;
mod solve_cmd;
mod torque_map_cmd;

use clap::{Parser, Subcommand};
use stance_common::Scenario;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "stance",
    version,
    about = "Optimal-control model of human quiet standing as a real-time loop"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Print the scenario's body model: parameters, linearisation, discretisation.
    Model {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Machine-readable JSON on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Solve the scenario's open-loop MPC problem once and print problem and solution.
    Solve {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Initial state, SI units (rad, rad/s), comma-separated; default: the scenario's.
        #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
        x0: Option<Vec<f64>>,
        /// Horizon in stages, overriding the scenario's.
        #[arg(long)]
        horizon: Option<usize>,
        /// Also time K cold solves and report median and p99.
        #[arg(long)]
        repeat: Option<usize>,
        /// Machine-readable JSON on stdout.
        #[arg(long)]
        json: bool,
    },
    /// Run the three-process loop (plant, estimator, controller) over iceoryx2.
    Run {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Real-time ticks with deadlines, or lockstep (deterministic, as fast as possible).
        #[arg(long, value_enum, default_value = "realtime")]
        mode: procs::Mode,
        /// Duration in seconds, overriding the scenario's.
        #[arg(long)]
        duration: Option<f64>,
        /// Instance name: part of every service name, so loops run side by side.
        #[arg(long)]
        instance: Option<String>,
        /// Run directory (default runs/<scenario>-<unix time>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Run at this sampling rate instead of the scenario's (re-discretised; delays kept in ms).
        #[arg(long)]
        rate_hz: Option<f64>,
        /// Horizon in stages, overriding the scenario's.
        #[arg(long)]
        horizon: Option<usize>,
        /// Bare chain: the same three processes, channels and wake-ups doing no work.
        #[arg(long)]
        bare: bool,
        /// Leave this role to an external program (docs/protocol.md): start the other two
        /// and wait for it.
        #[arg(long, value_enum)]
        external: Option<run_cmd::Role>,
        /// When the estimator or controller dies mid-run: stop the loop (default), continue
        /// (the plant keeps its clock on its `[fallback]` law), or restart it.
        #[arg(long, value_enum, default_value = "stop")]
        on_death: run_cmd::OnDeath,
        /// Shorthand for `--on-death restart`.
        #[arg(long)]
        restart: bool,
        /// With restarts: how often each role may be restarted in one run.
        #[arg(long, default_value_t = 3)]
        max_restarts: u32,
        /// With restarts: how soon after the death, ms.
        #[arg(long, default_value_t = 200)]
        restart_delay_ms: u64,
    },
    /// The thesis's measures of a run: torque energy windows, sway, SDF with the Collins-De
    /// Luca fit, motion shares (writes analysis.json and sdf.svg into the run directory).
    Analyze {
        /// A run directory (from `stance run` or `stance simulate`).
        run_dir: PathBuf,
        /// Print the whole analysis as JSON.
        #[arg(long)]
        json: bool,
    },
    /// The first torque u0(x1, x2) of the open-loop problem over the thesis's grid (Fig. 4.4):
    /// CSV and SVG.
    TorqueMap {
        /// A SIP scenario (TOML).
        scenario: PathBuf,
        /// Take every n-th grid point per axis (1: the full 201 × 601 grid of Table 4.2).
        #[arg(long, default_value_t = 1)]
        coarsen: usize,
        /// Output directory.
        #[arg(long, default_value = "runs/torque-map")]
        out: PathBuf,
    },
    /// Run every experiment of the dissertation (scenarios/thesis), analyse, draw the figures
    /// and write docs/EXPERIMENTS.md with a verdict per table and figure.
    Reproduce {
        /// Coarse torque maps (every 10th grid point per axis); the runs are the same.
        #[arg(long)]
        quick: bool,
        /// Where the runs and the torque-map CSVs go.
        #[arg(long, default_value = "runs/reproduce")]
        out: PathBuf,
        /// Where EXPERIMENTS.md and figures/ go.
        #[arg(long, default_value = "docs")]
        doc: PathBuf,
        /// The folder of the thesis scenarios.
        #[arg(long, default_value = "scenarios/thesis")]
        scenarios: PathBuf,
    },
    /// Run plant, estimator and controller step code in one process, no IPC.
    Simulate {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Duration in seconds, overriding the scenario's.
        #[arg(long)]
        duration: Option<f64>,
        /// Run directory (default runs/<scenario>-<unix time>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Run at this sampling rate instead of the scenario's.
        #[arg(long)]
        rate_hz: Option<f64>,
        /// Horizon in stages, overriding the scenario's.
        #[arg(long)]
        horizon: Option<usize>,
    },
    /// Regenerate a run directory's summary and draw its report (SVG pictures, report.md).
    Report {
        /// Run directory written by `stance run` or `stance simulate`.
        run_dir: PathBuf,
    },
    /// Remove the stale iceoryx2 resources of every dead node on this machine.
    Cleanup,
    /// The plant process (owns the clock).
    Plant(ProcCli),
    /// The estimator process.
    Estimator(ProcCli),
    /// The controller process.
    Controller(ProcCli),
}

/// Arguments of a single loop process.
#[derive(clap::Args)]
struct ProcCli {
    /// Scenario file (TOML); all three processes of a loop must use the same one.
    scenario: PathBuf,
    /// Instance name shared by the three processes.
    #[arg(long)]
    instance: String,
    /// Pacing (read by the plant).
    #[arg(long, value_enum, default_value = "realtime")]
    mode: procs::Mode,
    /// Run directory to write the process's table and statistics into.
    #[arg(long)]
    out: PathBuf,
    /// Bare chain: same channels and wake-ups, no work (benchmark baseline).
    #[arg(long)]
    bare: bool,
    /// Restart number (set by `stance run --restart`): files are named `<role>.r<N>.*`.
    #[arg(long, default_value_t = 0)]
    incarnation: u32,
}

fn simulate(
    scenario: &std::path::Path,
    duration: Option<f64>,
    out: Option<PathBuf>,
    rate_hz: Option<f64>,
    horizon: Option<usize>,
) -> Result<(), Failure> {
    let s = run_cmd::resolve(scenario, duration, rate_hz, horizon)?;
    let dir = run_cmd::make_run_dir(out, &s)?;
    let model = s.model();
    dispatch::with_sizes!(model, |NX, NU| simulate_cmd::simulate::<NX, NU>(
        &s, &dir, true
    ))?;
    println!("run directory: {}", dir.display());
    Ok(())
}

fn run_process(role: &str, p: ProcCli) -> Result<(), Failure> {
    let scenario = Scenario::load(&p.scenario)?;
    std::fs::create_dir_all(&p.out)
        .map_err(|e| Failure::runtime(format!("{}: {e}", p.out.display())))?;
    signals::install();
    let args = procs::ProcArgs {
        instance: p.instance,
        mode: p.mode,
        out: p.out,
        bare: p.bare,
        incarnation: p.incarnation,
    };
    let model = scenario.model();
    dispatch::with_sizes!(model, |NX, NU| match role {
        "plant" => procs::plant::run::<NX, NU>(&args, &scenario),
        "estimator" => procs::estimator::run::<NX, NU>(&args, &scenario),
        _ => procs::controller::run::<NX, NU>(&args, &scenario),
    })
}

/// A failure with the exit code it maps to.
pub struct Failure {
    /// 2 for bad input, 1 otherwise.
    pub code: u8,
    /// What to tell the user.
    pub message: String,
}

impl Failure {
    /// Bad arguments or a bad scenario (exit code 2).
    pub fn usage(message: impl Into<String>) -> Self {
        Failure {
            code: 2,
            message: message.into(),
        }
    }
    /// A failure while running (exit code 1).
    pub fn runtime(message: impl Into<String>) -> Self {
        Failure {
            code: 1,
            message: message.into(),
        }
    }
}

impl From<stance_common::ScenarioError> for Failure {
    fn from(e: stance_common::ScenarioError) -> Self {
        Failure::usage(e.to_string())
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Model { scenario, json } => model_cmd::run(&scenario, json),
        Command::Analyze { run_dir, json } => analyze_cmd::analyze(&run_dir).map(|v| {
            if json {
                println!("{}", serde_json::to_string_pretty(&v).expect("plain data"));
            } else {
                analyze_cmd::print(&v);
            }
        }),
        Command::TorqueMap {
            scenario,
            coarsen,
            out,
        } => Scenario::load(&scenario)
            .map_err(Failure::from)
            .and_then(|s| {
                let stem = format!("torque-map-{}", s.name);
                torque_map_cmd::torque_map(&s, coarsen, &out, &stem).map(|i| {
                    println!(
                        "torque map: {} solves ({} not converged) in {:.1} s → {}/{stem}.csv, .svg",
                        i.solves,
                        i.not_converged,
                        i.seconds,
                        out.display()
                    )
                })
            }),
        Command::Reproduce {
            quick,
            out,
            doc,
            scenarios,
        } => reproduce_cmd::reproduce(&reproduce_cmd::ReproduceOptions {
            quick,
            out,
            doc,
            scenarios,
        }),
        Command::Solve {
            scenario,
            x0,
            horizon,
            repeat,
            json,
        } => solve_cmd::run(&scenario, x0, horizon, repeat, json),
        Command::Run {
            scenario,
            mode,
            duration,
            instance,
            out,
            rate_hz,
            horizon,
            bare,
            external,
            on_death,
            restart,
            max_restarts,
            restart_delay_ms,
        } => run_cmd::run(run_cmd::RunOptions {
            supervision: run_cmd::Supervision {
                on_death: if restart {
                    run_cmd::OnDeath::Restart
                } else {
                    on_death
                },
                max_restarts,
                restart_delay: std::time::Duration::from_millis(restart_delay_ms),
            },
            scenario,
            mode,
            duration_s: duration,
            instance,
            out,
            rate_hz,
            horizon,
            bare,
            external,
        }),
        Command::Simulate {
            scenario,
            duration,
            out,
            rate_hz,
            horizon,
        } => simulate(&scenario, duration, out, rate_hz, horizon),
        Command::Report { run_dir } => report_cmd::report(&run_dir)
            .map(|_| println!("report: {}", run_dir.join("report.md").display())),
        Command::Cleanup => (|| {
            let node =
                stance_common::services::node("cleanup", &format!("c{}", std::process::id()))?;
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
        })(),
        Command::Plant(p) => run_process("plant", p),
        Command::Estimator(p) => run_process("estimator", p),
        Command::Controller(p) => run_process("controller", p),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("stance: error: {}", f.message);
            ExitCode::from(f.code)
        }
    }
}
