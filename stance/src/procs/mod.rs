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
    /// 0 for the first process of a role, i for its i-th restart (`stance run --restart`).
    pub incarnation: u32,
}

impl ProcArgs {
    /// The stem of the role's files: `controller`, or `controller.r2` for a second restart.
    pub fn file_stem(&self, role: &str) -> String {
        if self.incarnation == 0 {
            role.to_string()
        } else {
            format!("{role}.r{}", self.incarnation)
        }
    }
}

/// How often each process's table is spooled to `<role>.csv.partial` while the loop runs.
pub const SPOOL_PERIOD: std::time::Duration = std::time::Duration::from_millis(500);

/// The role's table, `rows` rows reserved, spooled into the run directory while the loop
/// runs (file `<role>.csv`, or `<role>.r<i>.csv` for the i-th restart).
pub fn live_table(
    args: &ProcArgs,
    role: &str,
    header: Vec<String>,
    rows: usize,
) -> Result<stance_common::table::LiveTable, Failure> {
    let path = args.out.join(format!("{}.csv", args.file_stem(role)));
    stance_common::table::LiveTable::create(header, rows, &path, SPOOL_PERIOD).map_err(|e| {
        Failure::runtime(format!(
            "{}: cannot start the table: {e}",
            stance_common::table::partial_path(&path).display()
        ))
    })
}

/// Finishes a live table: `Err` says which rows could not be written (the process still writes
/// its statistics and histograms, then fails).
pub fn finish_table(t: stance_common::table::LiveTable) -> Result<(), String> {
    let dropped = t.dropped();
    t.finish()
        .map(|_| ())
        .map_err(|e| e.to_string())
        .and_then(|()| {
            if dropped > 0 {
                Err(format!(
                    "{dropped} rows beyond the reserved capacity were not recorded"
                ))
            } else {
                Ok(())
            }
        })
}

/// The end of a process: every error of the run and of writing its files, each on its own line
/// (one failed write does not hide the others).
pub fn outcome(
    role: &str,
    failure: Option<String>,
    table: Result<(), String>,
    histograms: Result<(), Failure>,
    stats: Result<(), Failure>,
) -> Result<(), Failure> {
    let mut errors: Vec<String> = failure.into_iter().collect();
    errors.extend(table.err().map(|w| format!("{role}: {w}")));
    errors.extend(histograms.err().map(|e| e.message));
    errors.extend(stats.err().map(|e| e.message));
    if errors.is_empty() {
        Ok(())
    } else {
        Err(Failure::runtime(errors.join("\n")))
    }
}

/// Saves histograms into the run directory.
pub fn save_histograms(
    args: &ProcArgs,
    role: &str,
    hs: &[&stance_common::histograms::Recorder],
) -> Result<(), Failure> {
    for h in hs {
        let role = &args.file_stem(role);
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
pub fn write_json(args: &ProcArgs, role: &str, v: &serde_json::Value) -> Result<(), Failure> {
    let path = args.out.join(format!("{}.json", args.file_stem(role)));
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
