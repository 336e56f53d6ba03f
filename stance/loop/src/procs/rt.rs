//! Real-time setup of one process: CPU affinity, SCHED_FIFO, `mlockall`, and holding
//! `/dev/cpu_dma_latency` at 0. What was asked and what was granted is printed once and
//! returned for the process's statistics; a refused setting is one warning, not a failure.

use crate::core::Role;
use serde_json::{Value, json};
use stance_common::scenario::RealtimeConfig;
use std::io::Write;

/// Keeps the dma-latency request alive (the kernel drops it when the file is closed).
pub struct RtGuard {
    _dma: Option<std::fs::File>,
}

fn os_err() -> String {
    std::io::Error::last_os_error().to_string()
}

/// Applies the settings for `role` (its own table over the profile's); returns the guard and
/// `{asked, granted, warnings}`.
pub fn apply(role: Role, cfg: &RealtimeConfig) -> (RtGuard, Value) {
    let p = &cfg.process(match role {
        Role::Plant => stance_common::scenario::RtRole::Plant,
        Role::Estimator => stance_common::scenario::RtRole::Estimator,
        Role::Controller => stance_common::scenario::RtRole::Controller,
    });
    let (lock_memory, dma_latency_zero) = (cfg.locks_memory(), cfg.holds_dma_latency());
    let mut granted = serde_json::Map::new();
    let mut warnings: Vec<String> = Vec::new();
    if let Some(cpus) = &p.cpus {
        // SAFETY: cpu_set_t is plain data; CPU_SET stays within its fixed size (cpus < 1024,
        // checked by the scenario).
        let r = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            for &c in cpus {
                libc::CPU_SET(c, &mut set);
            }
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
        };
        if r == 0 {
            granted.insert("cpus".into(), json!(cpus));
        } else {
            warnings.push(format!("CPU affinity {cpus:?} refused: {}", os_err()));
        }
    }
    if let Some(prio) = p.fifo_priority {
        let param = libc::sched_param {
            sched_priority: prio,
        };
        // SAFETY: valid sched_param for this process.
        let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if r == 0 {
            granted.insert("fifo_priority".into(), json!(prio));
        } else {
            warnings.push(format!("SCHED_FIFO priority {prio} refused: {}", os_err()));
        }
    }
    if lock_memory {
        // SAFETY: plain syscall.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
            granted.insert("lock_memory".into(), json!(true));
        } else {
            warnings.push(format!("mlockall refused: {}", os_err()));
        }
    }
    let mut dma = None;
    if dma_latency_zero {
        match std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/cpu_dma_latency")
            .and_then(|mut f| f.write_all(&0i32.to_ne_bytes()).map(|_| f))
        {
            Ok(f) => {
                granted.insert("dma_latency_zero".into(), json!(true));
                dma = Some(f);
            }
            Err(e) => warnings.push(format!("holding /dev/cpu_dma_latency at 0 refused: {e}")),
        }
    }
    let asked = json!({"profile": cfg.profile, "cpus": p.cpus, "fifo_priority": p.fifo_priority, "lock_memory": lock_memory, "dma_latency_zero": dma_latency_zero});
    let any_asked =
        p.cpus.is_some() || p.fifo_priority.is_some() || lock_memory || dma_latency_zero;
    if any_asked {
        eprintln!(
            "{role}: real-time settings asked {asked}, granted {}",
            Value::Object(granted.clone())
        );
    }
    if !warnings.is_empty() {
        eprintln!(
            "{role}: warning: {}; continuing with the default settings for those",
            warnings.join("; ")
        );
    }
    (
        RtGuard { _dma: dma },
        json!({"asked": asked, "granted": granted, "warnings": warnings}),
    )
}
