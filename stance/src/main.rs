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
//! Exit codes: 0 success, 1 a failure while running, 2 bad arguments or a bad scenario, 130 an
//! interrupted run.
//!
//! This binary is argument parsing and presentation: each command is handed to the crate
//! that owns it (`docs/architecture.md`): `stance-lab` (analyses, reports, reproduction),
//! `stance-monitor` (top, record, replay, check-peer), `stance-loop` (run, supervise,
//! simulate, the three processes). `stance tunnel` runs the `stance-tunnel` binary.

mod cli;

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = cli::Cli::parse();
    if !cli.command.is_loop() {
        // A tool's output piped into `head` ends quietly when the reader is gone, as a Unix
        // tool does (Rust ignores SIGPIPE and would panic on the failed write). The loop's
        // commands keep ignoring it: they must write their run directory whatever happens to
        // their terminal.
        // SAFETY: signal(2) with the default disposition, before any thread is started.
        unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    }
    // A bad STANCE_DOMAIN is bad input, said at once (never a silent fall-back to the
    // default domain, where the loop would not meet its other half).
    if let Err(e) = stance_common::wire::services::domain() {
        eprintln!("stance: error: {e}");
        return ExitCode::from(2);
    }
    match cli::execute(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            // Exit code 3 is an outcome (the run ended early), not an error.
            let what = if f.code == 3 { "" } else { "error: " };
            eprintln!("stance: {what}{}", f.message);
            ExitCode::from(f.code)
        }
    }
}
