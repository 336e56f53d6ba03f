//! The host's own timing, measured beside the loop: a lone timer thread, cyclictest-style
//! (absolute `clock_nanosleep` on CLOCK_MONOTONIC every period, wake-up lateness into an
//! HdrHistogram), on the plant's CPU with the plant's SCHED_FIFO priority.
//!
//! `stance run` starts one in its launcher for the length of a real-time run (the **sentinel**):
//! a wake-up later than [`Sentinel::stall_ns`] is a **host stall**, kept with its time stamp,
//! and a loop miss whose window holds one is attributed to the host (`core::timeline`).
//! `stance timer` runs the same thread alone, on the plant's CPU: the host's limit, the third
//! arm of `loop-bench`.
//!
//! Everything the thread records is reserved before it starts (the histogram, room for
//! [`MAX_STALLS`] stalls); it allocates nothing while it runs.

use serde_json::{Value, json};
use stance_common::clock::{Clock, MonotonicClock, Sleep};
use stance_common::measures::histograms::Recorder;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Stalls kept with their time stamps (the histogram counts every wake-up).
pub const MAX_STALLS: usize = 100_000;

/// Where and how the timer thread runs.
#[derive(Clone, Debug)]
pub struct TimerSettings {
    /// Period, ns.
    pub period_ns: u64,
    /// CPU to pin the thread to (`None`: any).
    pub cpu: Option<usize>,
    /// SCHED_FIFO priority (`None`: default scheduling).
    pub fifo_priority: Option<i32>,
    /// A wake-up later than this is a stall, ns.
    pub stall_ns: u64,
}

impl TimerSettings {
    /// The stall threshold for a period: a quarter period, at least 100 µs.
    pub fn stall_threshold_ns(period_ns: u64) -> u64 {
        (period_ns / 4).max(100_000)
    }
}

/// What the timer recorded.
pub struct TimerRecord {
    /// Wake-up lateness after each absolute deadline, ns.
    pub lateness: Recorder,
    /// `(deadline_ns, lateness_ns)` of each stall, CLOCK_MONOTONIC (first [`MAX_STALLS`]).
    pub stalls: Vec<(u64, u64)>,
    /// Wake-ups in all.
    pub wakes: u64,
    /// Deadlines skipped because a wake-up came later than the next one.
    pub skipped: u64,
    /// The settings asked and what was granted.
    pub settings: Value,
}

impl TimerRecord {
    /// Writes `<stem>.lateness.hgrm/.hdr`, `<stem>.stalls.csv` (`deadline_ns,lateness_ns`)
    /// and returns the summary for the run's statistics.
    pub fn save(&self, dir: &Path, stem: &str) -> std::io::Result<Value> {
        self.lateness.save(dir, stem)?;
        let mut text = String::from("deadline_ns,lateness_ns\n");
        for (t, l) in &self.stalls {
            text.push_str(&format!("{t},{l}\n"));
        }
        std::fs::write(dir.join(format!("{stem}.stalls.csv")), text)?;
        Ok(json!({
            "wakes": self.wakes,
            "stalls": self.stalls.len(),
            "skipped_deadlines": self.skipped,
            "lateness_ns": stance_common::measures::histograms::summary(&self.lateness.hist),
            "settings": self.settings,
        }))
    }
}

/// A running timer thread; [`Sentinel::finish`] stops it and returns its record.
pub struct Sentinel {
    stop: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<TimerRecord>,
}

impl Sentinel {
    /// Starts the timer thread.
    pub fn start(s: TimerSettings) -> std::io::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::Builder::new()
            .name("sentinel".into())
            .spawn(move || run(&s, &flag))?;
        Ok(Sentinel { stop, thread })
    }

    /// Stops the thread at its next wake-up and returns what it recorded.
    pub fn finish(self) -> TimerRecord {
        self.stop.store(true, Ordering::Relaxed);
        self.thread
            .join()
            .expect("the sentinel thread does not panic")
    }
}

fn run(s: &TimerSettings, stop: &AtomicBool) -> TimerRecord {
    let settings = schedule(s);
    let mut lateness = Recorder::new(
        "lateness",
        "timer wake-up lateness after its absolute deadline, ns",
        "ns",
    );
    // Reserved and written once here, so the pages are resident from the start: the
    // launcher's resident set does not grow as stalls are kept (it is not `mlockall`ed).
    let mut stalls = vec![(u64::MAX, u64::MAX); MAX_STALLS];
    stalls.clear();
    let (mut wakes, mut skipped) = (0u64, 0u64);
    let mut clock = MonotonicClock;
    let mut deadline = clock.now_ns() + s.period_ns;
    while !stop.load(Ordering::Relaxed) {
        clock.sleep_until(deadline);
        let now = clock.now_ns();
        let late = now.saturating_sub(deadline);
        lateness.record(late);
        wakes += 1;
        if late > s.stall_ns && stalls.len() < MAX_STALLS {
            stalls.push((deadline, late));
        }
        deadline += s.period_ns;
        while deadline <= now {
            deadline += s.period_ns;
            skipped += 1;
        }
    }
    TimerRecord {
        lateness,
        stalls,
        wakes,
        skipped,
        settings,
    }
}

/// The rate from which the host's idle state shows in a real-time loop's misses, Hz: at
/// 500 Hz and above a lone timer on this VM already misses deadlines (docs/realtime.md).
pub const HOST_LIMIT_RATE_HZ: f64 = 500.0;

/// How this machine's CPUs idle, as the kernel says (`/sys/devices/system/cpu/cpuidle`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct HostIdle {
    /// The cpuidle driver (`none`: no driver, so an idle CPU halts, and a virtual CPU exits to
    /// its host; `intel_idle`, `acpi_idle`, `haltpoll`, ... choose shallower states or poll
    /// first); `None` when the kernel does not say.
    pub driver: Option<String>,
}

impl HostIdle {
    /// Reads it.
    pub fn read() -> Self {
        let driver = std::fs::read_to_string("/sys/devices/system/cpu/cpuidle/current_driver")
            .ok()
            .map(|d| d.trim().to_string());
        HostIdle { driver }
    }
    /// Whether an idle CPU halts outright (no cpuidle driver): waking from it costs a real-time
    /// loop deadlines of its own, the host's, not the loop's.
    pub fn halts(&self) -> bool {
        self.driver.as_deref() == Some("none")
    }
    /// The line a real-time run at `rate_hz` prints at its start, when the host's idle state
    /// will show in its misses and `idle_poll` is off.
    pub fn warning(&self, rate_hz: f64, idle_poll: bool) -> Option<String> {
        (self.halts() && !idle_poll && rate_hz >= HOST_LIMIT_RATE_HZ).then(|| {
            format!(
                "stance: note: this host's CPUs halt when idle (cpuidle driver `none`: a virtual CPU then exits to its host), so at {rate_hz} Hz some deadlines are missed by the host itself, with or without the loop (a lone timer here misses 0.56 % of 1 kHz wake-ups: docs/realtime.md). The summary counts them apart (`host_stall`). `--idle-poll` (or `[realtime] idle_poll = true`) keeps the loop's CPU awake, at the price of one CPU spinning."
            )
        })
    }
}

/// A SCHED_IDLE thread spinning on one CPU (`[realtime] idle_poll`): that CPU never halts, so
/// a wake-up on it never waits for the (virtual) CPU to come out of its idle state. It runs only
/// when nothing else on the CPU wants to.
pub struct IdlePoll {
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl IdlePoll {
    /// Starts spinning on `cpu`.
    pub fn start(cpu: usize) -> std::io::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::Builder::new()
            .name("idle-poll".into())
            .spawn(move || {
                // SAFETY: plain syscalls on the calling thread with plain-data arguments.
                unsafe {
                    let mut set: libc::cpu_set_t = std::mem::zeroed();
                    libc::CPU_SET(cpu.min(1023), &mut set);
                    libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
                    let param = libc::sched_param { sched_priority: 0 };
                    libc::sched_setscheduler(0, libc::SCHED_IDLE, &param);
                }
                while !flag.load(Ordering::Relaxed) {
                    std::hint::spin_loop();
                }
            })?;
        Ok(IdlePoll {
            stop,
            thread: Some(thread),
        })
    }
}

impl Drop for IdlePoll {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// `stance timer`: the timer alone for `duration_s`, on the plant's CPU with the plant's
/// priority, memory lock and dma-latency request of `scenario`; writes `timer.lateness.*`,
/// `timer.stalls.csv` and `timer.json` into `out` and prints the lateness percentiles.
pub fn timer_command(
    scenario: &stance_common::Scenario,
    duration_s: f64,
    out: &Path,
) -> Result<(), crate::core::Failure> {
    use crate::core::Failure;
    let rt = &scenario.realtime;
    let plant = rt.process(stance_common::scenario::RtRole::Plant);
    std::fs::create_dir_all(out).map_err(Failure::io(out))?;
    // SAFETY: plain syscall.
    let locked =
        rt.locks_memory() && unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0;
    let _dma = rt
        .holds_dma_latency()
        .then(|| {
            use std::io::Write;
            std::fs::OpenOptions::new()
                .write(true)
                .open("/dev/cpu_dma_latency")
                .and_then(|mut f| f.write_all(&0i32.to_ne_bytes()).map(|_| f))
                .ok()
        })
        .flatten();
    let period_ns = (scenario.dt_s * 1e9).round() as u64;
    let cpu = plant.cpus.as_ref().and_then(|c| c.first().copied());
    // The same idle policy as a run of the scenario.
    let _idle_poll = rt
        .idle_poll
        .then(|| IdlePoll::start(cpu.unwrap_or_else(stance_common::scenario::loop_cpu)).ok())
        .flatten();
    let t = Sentinel::start(TimerSettings {
        period_ns,
        cpu,
        fifo_priority: plant.fifo_priority,
        stall_ns: TimerSettings::stall_threshold_ns(period_ns),
    })
    .map_err(|e| Failure::runtime(format!("timer thread: {e}")))?;
    std::thread::sleep(std::time::Duration::from_secs_f64(duration_s));
    let r = t.finish();
    let mut v = r.save(out, "timer").map_err(Failure::io(out))?;
    let h = &r.lateness.hist;
    let beyond = h.count_between(period_ns + 1, h.max().max(period_ns + 1));
    v["late_beyond_period"] = json!(beyond + r.skipped);
    v["lock_memory"] = json!(locked);
    v["idle_poll"] = json!(_idle_poll.is_some());
    v["dma_latency_zero"] = json!(_dma.is_some());
    let path = out.join("timer.json");
    std::fs::write(&path, serde_json::to_string_pretty(&v).expect("plain data"))
        .map_err(Failure::io(&path))?;
    let us = |q: f64| h.value_at_quantile(q) as f64 / 1e3;
    println!(
        "timer: {} wake-ups at {:.0} Hz, lateness p50 {:.1} µs, p99 {:.1}, p99.9 {:.1}, max {:.1}; {} later than a period, {} stalls (> {} µs); settings {}",
        r.wakes,
        1e9 / period_ns as f64,
        us(0.5),
        us(0.99),
        us(0.999),
        h.max() as f64 / 1e3,
        beyond + r.skipped,
        r.stalls.len(),
        TimerSettings::stall_threshold_ns(period_ns) / 1000,
        r.settings["granted"]
    );
    Ok(())
}

/// Pins and schedules the calling thread; what was asked and granted.
fn schedule(s: &TimerSettings) -> Value {
    let mut granted = serde_json::Map::new();
    if let Some(cpu) = s.cpu {
        // SAFETY: cpu_set_t is plain data; CPU_SET stays within its size (cpu < 1024).
        let ok = cpu < 1024
            && unsafe {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                libc::CPU_SET(cpu, &mut set);
                libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0
            };
        if ok {
            granted.insert("cpu".into(), json!(cpu));
        }
    }
    if let Some(p) = s.fifo_priority {
        let param = libc::sched_param { sched_priority: p };
        // SAFETY: a valid sched_param for the calling thread.
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0 {
            granted.insert("fifo_priority".into(), json!(p));
        }
    }
    json!({
        "period_ns": s.period_ns,
        "stall_ns": s.stall_ns,
        "asked": {"cpu": s.cpu, "fifo_priority": s.fifo_priority},
        "granted": granted,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_timer_wakes_once_per_period_and_keeps_what_it_measured() {
        let period_ns = 2_000_000;
        let t0 = std::time::Instant::now();
        let t = Sentinel::start(TimerSettings {
            period_ns,
            cpu: None,
            fifo_priority: None,
            stall_ns: 0,
        })
        .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(200));
        let r = t.finish();
        // One deadline per period of the time it ran (absolute deadlines: a late wake-up skips
        // the deadlines it overran, it never adds any); 10 ms allowed for the thread's start.
        let periods = (t0.elapsed().as_nanos() / period_ns as u128) as u64;
        let seen = r.wakes + r.skipped;
        assert!(
            seen <= periods + 1 && seen + 5 >= periods,
            "{seen} deadlines in {periods} periods"
        );
        assert_eq!(r.lateness.hist.len(), r.wakes);
        // A zero threshold keeps every wake-up later than 0 ns as a stall, in time order, one
        // period apart at least.
        assert!(!r.stalls.is_empty());
        assert!(r.stalls.windows(2).all(|w| w[1].0 >= w[0].0 + period_ns));
    }

    #[test]
    fn the_stall_threshold_is_a_quarter_period_and_at_least_100_us() {
        assert_eq!(TimerSettings::stall_threshold_ns(1_000_000), 250_000);
        assert_eq!(TimerSettings::stall_threshold_ns(200_000), 100_000);
    }
}
