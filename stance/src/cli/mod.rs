//! The command line: argument structs (clap) and the dispatch of each command to its room
//! (`launcher` for run / simulate, `procs` for one loop process, `lab` for the rest).

mod dispatch;

pub use dispatch::execute;

use clap::{Parser, Subcommand};
use stance_common::Mode;
use stance_common::scenario::LineSearchKind;
use stance_lab::fit;
use stance_loop::core::Role;
use stance_loop::launcher::Overrides;
use stance_loop::launcher::supervise::OnDeath;
use std::path::PathBuf;

/// The `stance` command.
#[derive(Parser)]
#[command(
    name = "stance",
    version,
    about = "Optimal-control model of human quiet standing as a real-time loop"
)]
pub struct Cli {
    /// The command.
    #[command(subcommand)]
    pub command: Command,
}

/// A value parser for one of `all`, spelled by `name` (the scenario files' spelling; clap lists
/// the names in help and errors): `Mode`, `LineSearchKind`.
fn one_of<T, const N: usize>(
    all: [T; N],
    name: fn(T) -> &'static str,
) -> impl clap::builder::TypedValueParser<Value = T>
where
    T: Copy + Send + Sync + 'static,
{
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(all.map(name)).map(move |s| {
        *all.iter()
            .find(|v| name(**v) == s)
            .expect("one of the possible values")
    })
}

/// `--mode realtime|lockstep`.
fn mode_parser() -> impl clap::builder::TypedValueParser<Value = Mode> {
    one_of(Mode::ALL, Mode::as_str)
}

/// `--role plant|estimator|controller` (and `--external ROLE`).
fn role_parser() -> impl clap::builder::TypedValueParser<Value = Role> {
    one_of(Role::ALL, Role::as_str)
}

/// `--line-search armijo|exact`.
fn line_search_parser() -> impl clap::builder::TypedValueParser<Value = LineSearchKind> {
    one_of(LineSearchKind::ALL, LineSearchKind::as_str)
}

/// The commands.
#[derive(Subcommand)]
#[allow(
    clippy::large_enum_variant,
    reason = "parsed once per process and matched at once: boxing `fit`'s arguments buys nothing"
)]
pub enum Command {
    /// Print the scenario's body model: parameters, linearisation, discretisation.
    Model(ModelCli),
    /// Solve the scenario's open-loop MPC problem once and print problem and solution.
    Solve(SolveCli),
    /// One side of a loop split across two hosts: iceoryx2's Zenoh tunnel for one instance
    /// (`stance tunnel --instance X --listen tcp/0.0.0.0:7447` on one host, `--connect
    /// tcp/<that host>:7447` on the other; `stance tunnel --help` for the rest;
    /// docs/cross-host.md).
    #[command(disable_help_flag = true)]
    Tunnel(TunnelCli),
    /// Run the three-process loop (plant, estimator, controller) over iceoryx2.
    Run(RunCli),
    /// The thesis's measures of a run: torque energy windows, sway, SDF with the Collins-De
    /// Luca fit, motion shares (writes analysis.json and sdf.svg into the run directory).
    /// Given a recording (CSV / CSV.gz with `t_s` and e.g. `cop_ap_mm`, or the Santos &
    /// Duarte data set's text), prints its sway measures and writes nothing.
    Analyze(AnalyzeCli),
    /// Fit a scenario's free parameters (external disturbance and its time constant, the
    /// feedback's stiffness, motor noise, activation) to a recording's steady sway; writes
    /// fitted.toml, fit.json and sdf-overlay.svg.
    Fit(FitCli),
    /// The model's sway against the shared recordings of quiet standing: measures the 12
    /// trials, runs the quiet-standing scenario, fits each trial; writes HUMAN.md, human.json
    /// and figures/human-*.svg into --out.
    Human(HumanCli),
    /// The first torque u0(x1, x2) of the open-loop problem over the thesis's grid (Fig. 4.4):
    /// CSV and SVG.
    TorqueMap(TorqueMapCli),
    /// Run every experiment of the dissertation (scenarios/thesis), analyse, draw the figures
    /// and write docs/EXPERIMENTS.md with a verdict per table and figure.
    Reproduce(ReproduceCli),
    /// Run plant, estimator and controller step code in one process, no IPC.
    Simulate(SimulateCli),
    /// Regenerate a run directory's summary and draw its report (SVG pictures, report.md); on a
    /// `loop-bench` output directory, draw its miss causes and percentile distributions
    /// (bench.md).
    Report(ReportCli),
    /// A live view of the running loops: per process its rate, misses, hop percentiles,
    /// solver statuses and restarts (from the stats each process publishes), with a sparkline.
    Top(TopCli),
    /// Record every sample of a running loop's measurement, estimate, torque and stats
    /// channels into an MCAP file (JSON messages, JSON Schemas; opens in Foxglove), until the
    /// loop ends, --duration, or Ctrl-C.
    Record(RecordCli),
    /// Feed a recording's inputs of one role to a fresh process of it (lockstep) and compare
    /// its answers with the recorded ones, bit for bit; exit 1 on a difference.
    Replay(ReplayCli),
    /// Watch a running program's samples on its role's channel and say what is wrong with
    /// them (rate, sequence, time stamps, lengths, values, a plant's sign of torque).
    CheckPeer(CheckPeerCli),
    /// The host's own limit: a lone timer thread (cyclictest-style, absolute sleeps) at the
    /// scenario's rate with its plant's CPU, priority and memory settings; writes timer.json,
    /// timer.lateness.hgrm/.hdr and timer.stalls.csv into --out.
    Timer(TimerCli),
    /// Remove the stale iceoryx2 resources of every dead node on this machine.
    Cleanup,
    /// The plant process (owns the clock).
    Plant(ProcCli),
    /// The plant process with an FMI 2.0 co-simulation FMU as the body (`stance plant
    /// --fmu`): start it by hand beside `stance run SCENARIO --external plant`, or on the
    /// plant's host of a remote run (docs/fmu.md).
    FmuPlant(FmuPlantCli),
    /// The estimator process.
    Estimator(ProcCli),
    /// The controller process.
    Controller(ProcCli),
}

impl Command {
    /// `run`, `simulate` and the three processes: the commands that write a run directory.
    pub fn is_loop(&self) -> bool {
        matches!(
            self,
            Command::Run(_)
                | Command::Simulate(_)
                | Command::Plant(_)
                | Command::FmuPlant(_)
                | Command::Estimator(_)
                | Command::Controller(_)
        )
    }
}

/// Arguments of a single loop process.
#[derive(clap::Args)]
pub struct ProcCli {
    /// Scenario file (TOML); all three processes of a loop must use the same one.
    pub scenario: PathBuf,
    /// Instance name shared by the three processes.
    #[arg(long)]
    pub instance: String,
    /// Pacing (read by the plant).
    #[arg(long, default_value = "realtime", value_parser = mode_parser())]
    pub mode: Mode,
    /// Run directory to write the process's table and statistics into.
    #[arg(long)]
    pub out: PathBuf,
    /// Bare chain: same channels and wake-ups, no work (benchmark baseline).
    #[arg(long)]
    pub bare: bool,
    /// Restart number (set by `stance run --restart`): files are named `<role>.r<N>.*`.
    #[arg(long, default_value_t = 0)]
    pub incarnation: u32,
    /// Controller, as `stance replay` starts it: a CSV of `seq,iterations` giving the solves
    /// a recording's deadline cut short, each allowed exactly that many Newton iterations
    /// (the recorded budget decision, reproduced without the clock).
    #[arg(long)]
    pub iteration_caps: Option<PathBuf>,
    /// Estimator and controller, as `stance run --remote-plant` starts them: the plant is on
    /// another host, so times are stamped and checked on its clock, learned from its samples.
    #[arg(long)]
    pub remote_plant: bool,
    /// Estimator and controller, as `stance run` starts them around a plant not its own
    /// (`--external plant`, `--remote-plant`): stop once the scenario's last tick is answered.
    #[arg(long)]
    pub last_tick_ends: bool,
    /// Plant: the body is this FMI 2.0 co-simulation FMU (`[plant.fmu]` maps it).
    #[arg(long)]
    pub fmu: Option<PathBuf>,
}

/// The arguments of `stance fmu-plant`.
#[derive(clap::Args)]
pub struct FmuPlantCli {
    /// Scenario file (TOML) with a `[plant.fmu]` table mapping the FMU's variables.
    pub scenario: PathBuf,
    /// The FMU (FMI 2.0, co-simulation).
    pub model: PathBuf,
    /// Instance name shared with the estimator and controller.
    #[arg(long)]
    pub instance: String,
    /// Run directory to write the plant's table and statistics into.
    #[arg(long)]
    pub out: PathBuf,
    /// Pacing.
    #[arg(long, default_value = "realtime", value_parser = mode_parser())]
    pub mode: Mode,
}

/// The arguments of `stance model`.
#[derive(clap::Args)]
pub struct ModelCli {
    /// Scenario file (TOML).
    pub scenario: PathBuf,
    /// Machine-readable JSON on stdout (its keys: docs/protocol.md).
    #[arg(long)]
    pub json: bool,
    /// The overrides `stance run` takes, applied as it applies them.
    #[command(flatten)]
    pub overrides: Overrides,
}

/// The arguments of `stance solve`.
#[derive(clap::Args)]
pub struct SolveCli {
    /// Scenario file (TOML).
    pub scenario: PathBuf,
    /// Initial state, SI units (rad, rad/s), comma-separated; default: the scenario's.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub x0: Option<Vec<f64>>,
    /// Horizon in stages, overriding the scenario's.
    #[arg(long)]
    pub horizon: Option<usize>,
    /// Also time K cold solves and report median and p99.
    #[arg(long)]
    pub repeat: Option<usize>,
    /// The Newton iterations' line search, overriding the scenario's
    /// `[controller] line_search`.
    #[arg(long, value_parser = line_search_parser())]
    pub line_search: Option<LineSearchKind>,
    /// Machine-readable JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

/// The arguments of `stance tunnel`.
#[derive(clap::Args)]
pub struct TunnelCli {
    /// The tunnel's arguments (see `stance tunnel --help`).
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    pub args: Vec<String>,
}

/// The arguments of `stance run`.
#[derive(clap::Args)]
pub struct RunCli {
    /// Scenario file (TOML).
    pub scenario: PathBuf,
    /// Real-time ticks with deadlines, or lockstep (deterministic, as fast as possible).
    #[arg(long, default_value = "realtime", value_parser = mode_parser())]
    pub mode: Mode,
    /// Duration, rate and horizon.
    #[command(flatten)]
    pub overrides: Overrides,
    /// Instance name: part of every service name, so loops run side by side.
    #[arg(long)]
    pub instance: Option<String>,
    /// Run directory (default runs/<scenario>-<unix time>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Bare chain: the same three processes, channels and wake-ups doing no work.
    #[arg(long)]
    pub bare: bool,
    /// Keep the loop's CPU awake (`[realtime] idle_poll = true`): a SCHED_IDLE thread spins
    /// on it, so a wake-up never waits for a halted (virtual) CPU; it busy-waits a CPU.
    #[arg(long)]
    pub idle_poll: bool,
    /// The plant's body is this FMI 2.0 co-simulation FMU, its variables mapped by the
    /// scenario's `[plant.fmu]` table (docs/fmu.md); checked before the loop starts.
    #[arg(long, conflicts_with_all = ["external", "remote_plant"])]
    pub fmu: Option<PathBuf>,
    /// Leave this role to an external program (docs/protocol.md): start the other two
    /// and wait for it.
    #[arg(long, value_parser = role_parser())]
    pub external: Option<Role>,
    /// The plant is on another host: start the estimator and controller here and reach
    /// the plant through `stance tunnel` (docs/cross-host.md). The run ends when the
    /// plant's does; a link outage is recorded and waited out (up to 60 s).
    #[arg(long, conflicts_with = "external")]
    pub remote_plant: bool,
    /// When the estimator or controller dies mid-run: stop the loop (default), continue
    /// (the plant keeps its clock on its `[fallback]` law), or restart it.
    #[arg(long, value_enum, default_value = "stop")]
    pub on_death: OnDeath,
    /// Shorthand for `--on-death restart`.
    #[arg(long)]
    pub restart: bool,
    /// With restarts: how often each role may be restarted in one run.
    #[arg(long, default_value_t = 3)]
    pub max_restarts: u32,
    /// With restarts: how soon after the death, ms.
    #[arg(long, default_value_t = 200)]
    pub restart_delay_ms: u64,
    /// Record every sample of the run's channels into `<run dir>/recording.mcap` (as
    /// `stance record`, with the scenario inside, for `stance replay`).
    #[arg(long)]
    pub record: bool,
}

/// The arguments of `stance analyze`.
#[derive(clap::Args)]
pub struct AnalyzeCli {
    /// A run directory (from `stance run` or `stance simulate`), or a recording file.
    pub run_dir: PathBuf,
    /// Print the whole analysis as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The arguments of `stance fit`.
#[derive(clap::Args)]
pub struct FitCli {
    /// A recording (CSV / CSV.gz with `t_s` and e.g. `cop_ap_mm`, or the Santos & Duarte
    /// data set's text), or a data set: a directory with trials.csv and TRIAL.csv.gz files
    /// (every trial fitted, the population's table and POPULATION.md; docs/POPULATION.md).
    #[arg(required_unless_present = "collect")]
    pub recording: Option<PathBuf>,
    /// The template scenario.
    #[arg(long, default_value = "scenarios/quiet-standing.toml")]
    pub template: PathBuf,
    /// Output directory (default runs/fit-<recording>-<unix time>).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The subject's mass, kg (the template's otherwise; inertias scale with M L²).
    #[arg(long)]
    pub mass_kg: Option<f64>,
    /// The subject's height, m.
    #[arg(long)]
    pub height_m: Option<f64>,
    /// Seeds per evaluation (common random numbers, run in parallel).
    #[arg(long, default_value_t = 2)]
    pub seeds: usize,
    /// Most objective evaluations (about; Nelder-Mead iterations are capped at half).
    #[arg(long, default_value_t = fit::DEFAULT_EVALUATIONS)]
    pub max_evaluations: usize,
    /// How the model is matched: `measures` (the six sway measures and the SDF, by
    /// simulation) or `whittle` (the likelihood of the COP's power spectrum in closed form,
    /// with standard errors and refits; lqg and lqr templates; docs/POPULATION.md).
    #[arg(long, default_value = "measures")]
    pub method: fit::Method,
    /// The measures fit's start: 0 the template's values and seeds; K ≥ 1 a refit, from the
    /// template's values with every log parameter moved by ±1 (a fixed design of 14 starts;
    /// K = 2j − 1 and 2j mirror each other) and seeds from the template's + 1000 K (docs/POPULATION.md's refits).
    #[arg(long, default_value_t = 0)]
    pub start: usize,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
    /// A data set (RECORDING a directory with trials.csv): fits at a time, each fit's seeds
    /// in threads of their own.
    #[arg(long, default_value_t = 2)]
    pub jobs: usize,
    /// A data set: only these trials (comma-separated ids).
    #[arg(long, value_delimiter = ',')]
    pub trials: Option<Vec<String>>,
    /// Fit nothing: the table and report of the fits in this output directory of a
    /// `stance fit DIR` (its request.json), naming the trials without a fit (with their
    /// Slurm task and log).
    #[arg(long, value_name = "OUT", conflicts_with = "recording")]
    pub collect: Option<PathBuf>,
    /// With --collect: submit again the Slurm tasks of the trials without a fit.
    #[arg(long, requires = "collect")]
    pub resubmit_failed: bool,
    /// A data set: fit, and write no table (what each Slurm task runs).
    #[arg(long)]
    pub fits_only: bool,
    /// A data set: write a Slurm job array (OUT/slurm/fit.sbatch, one task per trial or per
    /// --chunk trials) instead of fitting here (docs/cluster.md).
    #[arg(long)]
    pub slurm: bool,
    /// --slurm: the partition.
    #[arg(long, requires = "slurm")]
    pub partition: Option<String>,
    /// --slurm: each task's time limit (Slurm's format, e.g. 00:30:00).
    #[arg(long, requires = "slurm")]
    pub time: Option<String>,
    /// --slurm: CPUs per task (also the task's --jobs).
    #[arg(long, default_value_t = 1)]
    pub cpus_per_task: usize,
    /// --slurm: trials per task.
    #[arg(long, default_value_t = 1)]
    pub chunk: usize,
    /// --slurm: submit the array with sbatch and print its job id.
    #[arg(long, requires = "slurm")]
    pub submit: bool,
    /// A data set: fit nothing, write the report of this population.json.
    #[arg(long)]
    pub table: Option<PathBuf>,
    /// A data set: where POPULATION.md goes, with population.json / .csv and figures/ beside
    /// it (default: in --out).
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// A data set: the population.json of another template's fits (of some of the same
    /// trials) to set beside these in the report (repeat for several templates: with two or
    /// more, the report also sets every template side by side).
    #[arg(long)]
    pub compare: Vec<PathBuf>,
    /// With --table: fit and report nothing; simulate every fitted model of the table (or of
    /// --trials) with each of these seeds (comma-separated; seeds its fit never saw) for its
    /// recording's duration, and name those that fell (exit 1 if any did).
    #[arg(long, value_delimiter = ',', requires = "table")]
    pub stand_seeds: Option<Vec<u64>>,
    /// A data set: the population.json of `--method whittle` fits of the same trials, for
    /// the report's section on how well one minute pins each parameter.
    #[arg(long)]
    pub whittle: Option<PathBuf>,
    /// A data set: the population.json of a `--start K` fit of the same trials, for the
    /// report's section on the measures fit's refits (repeat for several K).
    #[arg(long)]
    pub refit: Vec<PathBuf>,
}

/// The arguments of `stance human`.
#[derive(clap::Args)]
pub struct HumanCli {
    /// The recordings: a directory with trials.csv and TRIAL.csv.gz files.
    #[arg(long, default_value = "data/human-sway")]
    pub data: PathBuf,
    /// The thesis's scenarios (their steady runs are measured beside the recordings).
    #[arg(long, default_value = "scenarios/thesis")]
    pub thesis: PathBuf,
    /// The template scenario (also the scenario checked against the recordings' range).
    #[arg(long, default_value = "scenarios/quiet-standing.toml")]
    pub template: PathBuf,
    /// Where HUMAN.md, human.json and figures/ go.
    #[arg(long, default_value = "docs")]
    pub out: PathBuf,
    /// Where the fits' own directories go (default runs/human-<unix time>).
    #[arg(long)]
    pub work: Option<PathBuf>,
    /// Most objective evaluations per fit.
    #[arg(long, default_value_t = fit::DEFAULT_EVALUATIONS)]
    pub max_evaluations: usize,
    /// Take the fits from this human.json (of an earlier `stance human` on the same data)
    /// instead of fitting again: the same document from the same fits, every other number
    /// computed anew (what the test of docs/HUMAN.md runs; one fit is refitted there).
    #[arg(long)]
    pub fits: Option<PathBuf>,
}

/// The arguments of `stance torque-map`.
#[derive(clap::Args)]
pub struct TorqueMapCli {
    /// A SIP scenario (TOML).
    pub scenario: PathBuf,
    /// Take every n-th grid point per axis (1: the full 201 × 601 grid of Table 4.2).
    #[arg(long, default_value_t = 1)]
    pub coarsen: usize,
    /// The Newton iterations' line search, overriding the scenario's
    /// `[controller] line_search`.
    #[arg(long, value_parser = line_search_parser())]
    pub line_search: Option<LineSearchKind>,
    /// Output directory.
    #[arg(long, default_value = "runs/torque-map")]
    pub out: PathBuf,
}

/// The arguments of `stance reproduce`.
#[derive(clap::Args)]
pub struct ReproduceCli {
    /// Coarse torque maps (every 10th grid point per axis); the runs are the same.
    #[arg(long)]
    pub quick: bool,
    /// Where the runs and the torque-map CSVs go.
    #[arg(long, default_value = "runs/reproduce")]
    pub out: PathBuf,
    /// Where EXPERIMENTS.md and figures/ go.
    #[arg(long, default_value = "docs")]
    pub doc: PathBuf,
    /// The folder of the thesis scenarios.
    #[arg(long, default_value = "scenarios/thesis")]
    pub scenarios: PathBuf,
    /// The recordings of quiet standing Fig. 7.9 is compared with.
    #[arg(long, default_value = "data/human-sway")]
    pub data: PathBuf,
    /// Instead: re-judge every claim not plainly reproduced over the settings the thesis
    /// leaves open and write SENSITIVITY.md (into --doc).
    #[arg(long)]
    pub sweep: bool,
    /// With --sweep: only the claims whose id contains this (e.g. "6.3.3").
    #[arg(long, requires = "sweep")]
    pub only: Option<String>,
}

/// The arguments of `stance simulate`.
#[derive(clap::Args)]
pub struct SimulateCli {
    /// Scenario file (TOML).
    pub scenario: PathBuf,
    /// Duration, rate and horizon.
    #[command(flatten)]
    pub overrides: Overrides,
    /// Run directory (default runs/<scenario>-<unix time>).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// The arguments of `stance report`.
#[derive(clap::Args)]
pub struct ReportCli {
    /// Run directory written by `stance run` or `stance simulate`, or by `loop-bench`.
    pub run_dir: PathBuf,
}

/// The arguments of `stance top`.
#[derive(clap::Args)]
pub struct TopCli {
    /// Only this instance.
    #[arg(long)]
    pub instance: Option<String>,
    /// One look (after two stats windows) printed, instead of the live view.
    #[arg(long)]
    pub once: bool,
    /// With --once: JSON on stdout.
    #[arg(long, requires = "once")]
    pub json: bool,
}

/// The arguments of `stance record`.
#[derive(clap::Args)]
pub struct RecordCli {
    /// The loop's instance name.
    #[arg(long)]
    pub instance: String,
    /// The MCAP file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Stop after this many seconds.
    #[arg(long)]
    pub duration: Option<f64>,
    /// The scenario the loop runs, stored in the file for `stance replay`.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
}

/// The arguments of `stance replay`.
#[derive(clap::Args)]
pub struct ReplayCli {
    /// An MCAP file from `stance record` or `stance run --record`.
    pub file: PathBuf,
    /// The role to replay.
    #[arg(long, value_parser = role_parser())]
    pub role: Role,
    /// The scenario to run it on (default: the one stored in the recording).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Where the replayed process writes its files (default FILE.replay/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The verdict as JSON on stdout.
    #[arg(long)]
    pub json: bool,
}

/// The arguments of `stance check-peer`.
#[derive(clap::Args)]
pub struct CheckPeerCli {
    /// The scenario the loop runs (TOML).
    pub scenario: PathBuf,
    /// The role of the program to check.
    #[arg(long, value_parser = role_parser())]
    pub role: Role,
    /// The loop's instance name.
    #[arg(long)]
    pub instance: String,
    /// How long to watch, s.
    #[arg(long, default_value_t = 3.0)]
    pub seconds: f64,
}

/// The arguments of `stance timer`.
#[derive(clap::Args)]
pub struct TimerCli {
    /// Scenario file (TOML).
    pub scenario: PathBuf,
    /// Duration (the timer runs that long) and rate (the horizon is ignored).
    #[command(flatten)]
    pub overrides: Overrides,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
}
