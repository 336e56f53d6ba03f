//! The three loop processes, as wiring: each opens its services, builds its library objects
//! (the plant's [`stance_plant::Pacer`] and [`stance_plant::Simulator`], the estimator's
//! [`stance_estimator::StateEstimator`], the controller's
//! [`stance_controller::policy::ControlLaw`]), loops, and writes its table, histograms and
//! statistics into the run directory on exit (end of run, SIGINT or SIGTERM). The bare chain
//! (`--bare`, the benchmark baseline) is the same wiring around the libraries' no-work
//! implementations.

pub mod controller;
pub mod estimator;
mod files;
pub mod plant;
mod progress;
pub mod rt;
mod stats;

use crate::core::sizes::with_sizes;
use crate::core::{Failure, Role};
use stance_common::{Mode, Scenario};
use std::path::PathBuf;

pub use files::ProcessFiles;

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
    /// The controller's recorded budget decisions (`stance replay`): `seq,iterations` lines.
    pub iteration_caps: Option<PathBuf>,
    /// The plant is on another host: stamp and check times on its clock
    /// ([`stance_common::clock::PlantClock`]).
    pub remote_plant: bool,
    /// Estimator and controller: stop once the scenario's last tick is answered (the plant
    /// is not the launcher's own, so it may run on: `stance run --external plant`,
    /// `--remote-plant`). `ended_at_last_tick` in the role's JSON says it did.
    pub last_tick_ends: bool,
    /// Plant: the body is this FMI 2.0 co-simulation FMU (`[plant.fmu]` maps it).
    pub fmu: Option<PathBuf>,
}

/// How long the estimator and controller block on their listener before looking at the
/// subscriber anyway. A sample found after a wait that reported no event means a wake-up
/// was lost or late; each process counts those (`late_wakeups` in its JSON), and this bound
/// caps what one costs. Blocking, not polling: at most 200 idle wake-ups per second.
pub const WAIT_SLICE: std::time::Duration = std::time::Duration::from_millis(5);

/// Runs the process of `role` on `scenario` until its end (the plant) or a stop request.
pub fn run(role: Role, args: &ProcArgs, scenario: &Scenario) -> Result<(), Failure> {
    std::fs::create_dir_all(&args.out).map_err(Failure::io(&args.out))?;
    stance_common::signals::install();
    let model = scenario.model();
    with_sizes!(model, |NX, NU| match role {
        Role::Plant => plant::run::<NX, NU>(args, scenario),
        Role::Estimator => estimator::run::<NX, NU>(args, scenario),
        Role::Controller => controller::run::<NX, NU>(args, scenario),
    })
}
