//! The launcher's child processes: started with the role's subcommand, told to stop with
//! SIGTERM, reaped, and their exit described.

use crate::core::{Failure, Role};
use stance_common::Mode;
use std::os::unix::process::ExitStatusExt;
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus};
use std::time::{Duration, Instant};

/// How to start the loop's processes.
pub struct Spawner {
    /// The `stance` executable.
    pub exe: PathBuf,
    /// The resolved scenario in the run directory.
    pub scenario: PathBuf,
    /// The instance name.
    pub instance: String,
    /// Pacing.
    pub mode: Mode,
    /// The run directory.
    pub dir: PathBuf,
    /// The bare chain.
    pub bare: bool,
    /// Arguments added to every process's command line.
    pub extra_args: Vec<std::ffi::OsString>,
    /// Arguments added to the plant's only (`--fmu MODEL.fmu`).
    pub plant_args: Vec<std::ffi::OsString>,
}

impl Spawner {
    /// For the running `stance` executable.
    pub fn new(
        scenario: PathBuf,
        instance: String,
        mode: Mode,
        dir: PathBuf,
        bare: bool,
    ) -> Result<Self, Failure> {
        let exe = std::env::current_exe()
            .map_err(|e| Failure::runtime(format!("cannot find the stance executable: {e}")))?;
        Ok(Spawner {
            exe,
            scenario,
            instance,
            mode,
            dir,
            bare,
            extra_args: Vec::new(),
            plant_args: Vec::new(),
        })
    }

    /// Starts the `incarnation`-th process of `role`. It gets SIGTERM when the launcher dies
    /// (killed, or a panic on a closed stdout), so a loop never outlives its launcher and
    /// each process still writes what it recorded.
    pub fn spawn(&self, role: Role, incarnation: u32) -> Result<Child, Failure> {
        use std::os::unix::process::CommandExt;
        let mut c = Command::new(&self.exe);
        c.arg(role.as_str())
            .args(["--incarnation", &incarnation.to_string()])
            .arg(&self.scenario)
            .args([
                "--instance",
                &self.instance,
                "--mode",
                self.mode.as_str(),
                "--out",
            ])
            .arg(&self.dir)
            .args(if self.bare { &["--bare"][..] } else { &[][..] })
            .args(&self.extra_args);
        if role == Role::Plant {
            c.args(&self.plant_args);
        }
        // SAFETY: the closure calls only prctl(2), which is async-signal-safe.
        unsafe {
            c.pre_exec(|| {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                Ok(())
            });
        }
        c.spawn()
            .map_err(|e| Failure::runtime(format!("cannot start {role}: {e}")))
    }
}

/// `exit code 3`, `killed by signal 9 (SIGKILL)`, ...
pub fn describe(status: &ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!(
            "killed by signal {s}{}",
            match s {
                9 => " (SIGKILL)",
                15 => " (SIGTERM)",
                _ => "",
            }
        ),
        _ => "unknown status".into(),
    }
}

/// Asks a child to stop (SIGTERM: it writes its files and exits).
pub fn terminate(child: &mut Child) {
    // SAFETY: plain kill(2) on our own child's pid.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
}

/// Waits for a child asked to stop; kills it after `grace`.
pub fn reap(role: Role, child: &mut Child, grace: Duration) -> ExitStatus {
    let t = Instant::now();
    loop {
        if let Ok(Some(s)) = child.try_wait() {
            return s;
        }
        if t.elapsed() > grace {
            eprintln!(
                "stance: {role} did not stop within {} s of SIGTERM; killing it",
                grace.as_secs()
            );
            let _ = child.kill();
            return child.wait().unwrap_or_else(|_| ExitStatus::from_raw(9));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}
