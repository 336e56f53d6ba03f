//! The three loop processes. Each wires the loop's channels to a pure library (plant,
//! estimator, controller) and writes its table and statistics into the run directory on exit
//! (end of run, SIGINT or SIGTERM).

pub mod controller;
pub mod estimator;
pub mod plant;

use crate::Failure;
use stance_common::services::IpcError;
use std::path::PathBuf;

/// How the plant paces the loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Mode {
    /// Absolute-deadline ticks on CLOCK_MONOTONIC; a late torque is a deadline miss.
    Realtime,
    /// The plant waits for the torque answering each tick; no wall clock.
    Lockstep,
}

impl Mode {
    /// `realtime` or `lockstep`.
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Realtime => "realtime",
            Mode::Lockstep => "lockstep",
        }
    }
}

/// What every process is started with.
#[derive(Clone, Debug)]
pub struct ProcArgs {
    /// Instance name (part of every service name).
    pub instance: String,
    /// Pacing.
    pub mode: Mode,
    /// Run directory to write into.
    pub out: PathBuf,
    /// Bare chain: the same channels and wake-ups, no work (the benchmark baseline).
    pub bare: bool,
}

/// Saves histograms into the run directory.
pub fn save_histograms(
    args: &ProcArgs,
    role: &str,
    hs: &[&stance_common::histograms::Recorder],
) -> Result<(), Failure> {
    for h in hs {
        h.save(&args.out, role).map_err(|e| {
            Failure::runtime(format!("{}: {role}.{}: {e}", args.out.display(), h.name))
        })?;
    }
    Ok(())
}

impl From<IpcError> for Failure {
    fn from(e: IpcError) -> Self {
        Failure::runtime(format!("iceoryx2: {e}"))
    }
}

/// Writes a JSON value into the run directory.
pub fn write_json(args: &ProcArgs, name: &str, v: &serde_json::Value) -> Result<(), Failure> {
    let path = args.out.join(name);
    std::fs::write(&path, serde_json::to_string_pretty(v).expect("plain data"))
        .map_err(|e| Failure::runtime(format!("{}: {e}", path.display())))
}

/// Sleeps until `deadline_ns` on CLOCK_MONOTONIC (absolute, so sleeps do not drift).
pub fn sleep_until(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: valid timespec; a null remainder is allowed with TIMER_ABSTIME.
        let r = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if r != libc::EINTR || crate::signals::stop_requested() {
            break;
        }
    }
}

/// How long the estimator and controller block on their listener before looking at the
/// subscriber anyway. A sample found after a wait that reported no event means a wake-up
/// was lost or late; each process counts those (`late_wakeups` in its JSON), and this bound
/// caps what one costs. Blocking, not polling: at most 200 idle wake-ups per second.
pub const WAIT_SLICE: std::time::Duration = std::time::Duration::from_millis(5);
