//! `stance`: the command-line front of the stance control loop.
//!
//! * `stance model SCENARIO [--json]`: the body model, its linearisation and discretisation;
//! * `stance solve SCENARIO [--x0 v,...] [--horizon N] [--repeat K] [--json]`: one MPC problem,
//!   exactly as solved, and its solution.
//!
//! Exit codes: 0 success, 1 a failure while running, 2 bad arguments or a bad scenario.

mod dispatch;
mod model_cmd;
mod solve_cmd;

use clap::{Parser, Subcommand};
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
        Command::Solve {
            scenario,
            x0,
            horizon,
            repeat,
            json,
        } => solve_cmd::run(&scenario, x0, horizon, repeat, json),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("stance: error: {}", f.message);
            ExitCode::from(f.code)
        }
    }
}
