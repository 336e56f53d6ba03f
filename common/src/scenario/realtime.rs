//! `[realtime]`: the deadline budget, per-process scheduling, the `two-core` profile, the
//! sentinel and idle-poll switches, and how a process's own keys combine with the profile.

use serde::{Deserialize, Serialize};

/// Scheduling of one process (all optional; refused settings are a warning, not a failure).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct ProcessRt {
    /// CPUs to pin the process to.
    #[serde(default)]
    pub cpus: Option<Vec<usize>>,
    /// SCHED_FIFO priority (1-99); none keeps the default scheduler.
    #[serde(default)]
    pub fifo_priority: Option<i32>,
}

/// A named set of real-time settings (`[realtime] profile`); a process's own table
/// (`[realtime.plant]`, ...) overrides the profile key by key.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum RtProfile {
    /// Default scheduling unless the process tables say otherwise.
    #[default]
    None,
    /// The placement measured best on two cores (`docs/realtime.md`): all three processes on
    /// the last CPU under SCHED_FIFO (plant 80, estimator 79, controller 78), memory locked,
    /// `/dev/cpu_dma_latency` held at 0; the other CPU is left to the launcher, helper threads
    /// and the system.
    TwoCore,
}

/// The SCHED_FIFO priorities of the `two-core` profile: plant, estimator, controller.
pub const TWO_CORE_PRIORITIES: [i32; 3] = [80, 79, 78];

/// The CPU the `two-core` profile puts the loop on: the last online CPU.
pub fn loop_cpu() -> usize {
    // SAFETY: plain query.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    (n.clamp(1, 1024) - 1) as usize
}

/// Real-time settings.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RealtimeConfig {
    /// A preset of the settings below (`none` or `two-core`).
    #[serde(default)]
    pub profile: RtProfile,
    /// Run the launcher's sentinel timer beside a real-time loop (host stalls, `docs/realtime.md`).
    #[serde(default = "yes")]
    pub sentinel: bool,
    /// Keep the plant's CPU from halting when idle, as the kernel's `idle=poll` does: the
    /// launcher runs a SCHED_IDLE thread spinning on that CPU for the length of a real-time run
    /// (it yields to every other thread; it costs that CPU's idle time). Off by default.
    #[serde(default)]
    pub idle_poll: bool,
    /// How often each loop process publishes its live statistics on `stance/<instance>/stats`
    /// (`stance top`, `stance record`), Hz; 0 publishes none.
    #[serde(default = "default_stats_hz")]
    pub stats_hz: f64,
    /// The controller's deadline for tick k is `t_{k+1} - margin_ms` (real-time mode).
    #[serde(default = "default_margin_ms")]
    pub margin_ms: f64,
    /// Budget the Newton iterations against that deadline (real-time mode).
    #[serde(default = "yes")]
    pub budget: bool,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)` in every process.
    #[serde(default)]
    pub lock_memory: bool,
    /// Hold `/dev/cpu_dma_latency` at 0 in every process (as cyclictest does).
    #[serde(default)]
    pub dma_latency_zero: bool,
    /// Benchmarking aid: busy work added to every Newton iteration, µs (0 = none).
    #[serde(default)]
    pub synthetic_iteration_load_us: f64,
    /// Plant scheduling.
    #[serde(default)]
    pub plant: ProcessRt,
    /// Estimator scheduling.
    #[serde(default)]
    pub estimator: ProcessRt,
    /// Controller scheduling.
    #[serde(default)]
    pub controller: ProcessRt,
}

fn default_margin_ms() -> f64 {
    0.1
}
fn default_stats_hz() -> f64 {
    2.0
}
fn yes() -> bool {
    true
}

impl Default for RealtimeConfig {
    fn default() -> Self {
        RealtimeConfig {
            profile: RtProfile::None,
            sentinel: true,
            idle_poll: false,
            stats_hz: default_stats_hz(),
            margin_ms: default_margin_ms(),
            budget: true,
            lock_memory: false,
            dma_latency_zero: false,
            synthetic_iteration_load_us: 0.0,
            plant: ProcessRt::default(),
            estimator: ProcessRt::default(),
            controller: ProcessRt::default(),
        }
    }
}

/// The three processes, in the order of [`RealtimeConfig::process`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RtRole {
    /// The plant.
    Plant,
    /// The estimator.
    Estimator,
    /// The controller.
    Controller,
}

impl RealtimeConfig {
    /// What `role` runs with: its own table's keys, else the profile's.
    pub fn process(&self, role: RtRole) -> ProcessRt {
        let (own, rank) = match role {
            RtRole::Plant => (&self.plant, 0),
            RtRole::Estimator => (&self.estimator, 1),
            RtRole::Controller => (&self.controller, 2),
        };
        let two_core = self.profile == RtProfile::TwoCore;
        ProcessRt {
            cpus: own
                .cpus
                .clone()
                .or_else(|| two_core.then(|| vec![loop_cpu()])),
            fifo_priority: own
                .fifo_priority
                .or_else(|| two_core.then_some(TWO_CORE_PRIORITIES[rank])),
        }
    }
    /// Where the launcher's sentinel timer runs: on the plant's (first) CPU with the plant's
    /// SCHED_FIFO priority, so it is delayed by what delays the plant's CPU (the host, the
    /// kernel) and not by the estimator and controller below it.
    pub fn sentinel_placement(&self) -> (Option<usize>, Option<i32>) {
        let p = self.process(RtRole::Plant);
        (
            p.cpus.as_ref().and_then(|c| c.first().copied()),
            p.fifo_priority,
        )
    }
    /// `mlockall` in every process (asked, or by the profile).
    pub fn locks_memory(&self) -> bool {
        self.lock_memory || self.profile == RtProfile::TwoCore
    }
    /// `/dev/cpu_dma_latency` held at 0 (asked, or by the profile).
    pub fn holds_dma_latency(&self) -> bool {
        self.dma_latency_zero || self.profile == RtProfile::TwoCore
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_two_core_profile_resolves_per_process_and_yields_to_their_own_keys() {
        let rt: RealtimeConfig =
            toml::from_str("profile = \"two-core\"\n[plant]\nfifo_priority = 90\n").unwrap();
        let cpu = loop_cpu();
        let plant = rt.process(RtRole::Plant);
        assert_eq!(plant.fifo_priority, Some(90));
        assert_eq!(plant.cpus, Some(vec![cpu]));
        let est = rt.process(RtRole::Estimator);
        assert_eq!((est.cpus, est.fifo_priority), (Some(vec![cpu]), Some(79)));
        assert_eq!(rt.process(RtRole::Controller).fifo_priority, Some(78));
        assert!(rt.locks_memory() && rt.holds_dma_latency());
        assert_eq!(rt.sentinel_placement(), (Some(cpu), Some(90)));
        assert!(rt.sentinel && !rt.idle_poll);
    }

    #[test]
    fn no_profile_asks_for_nothing_and_an_unknown_one_is_refused() {
        let rt = RealtimeConfig::default();
        assert_eq!(rt.process(RtRole::Plant), ProcessRt::default());
        assert!(!rt.locks_memory() && !rt.holds_dma_latency());
        assert_eq!(rt.sentinel_placement(), (None, None));
        let e = toml::from_str::<RealtimeConfig>("profile = \"four-core\"").unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("four-core") && msg.contains("two-core"),
            "{msg}"
        );
    }
}
