//! Time for the loop: `CLOCK_MONOTONIC` in nanoseconds (the time base of every `t_sample_ns`,
//! `t_publish_ns` and deadline on the wire) and absolute sleeps on it.
//!
//! The rules that depend on time (the controller's iteration budget, the plant's pacing and
//! deadline misses) take a clock as a parameter, so they are tested with a fake one.

/// `CLOCK_MONOTONIC` now, ns.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// A monotonic clock in nanoseconds.
pub trait Clock {
    /// Now, ns, on the same time base as the deadlines.
    fn now_ns(&self) -> u64;
}

/// A clock that can also sleep to an absolute time (the plant's ticks).
pub trait Sleep: Clock {
    /// Returns at `deadline_ns` or later (or early, when a stop was requested).
    fn sleep_until(&mut self, deadline_ns: u64);
}

/// `CLOCK_MONOTONIC`, ns.
#[derive(Default, Clone, Copy, Debug)]
pub struct MonotonicClock;

impl Clock for MonotonicClock {
    fn now_ns(&self) -> u64 {
        monotonic_ns()
    }
}

impl Sleep for MonotonicClock {
    /// `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`: absolute, so ticks do not drift;
    /// resumed after a signal unless it asked the process to stop ([`crate::signals`]).
    fn sleep_until(&mut self, deadline_ns: u64) {
        while sleep_until_once(deadline_ns) == libc::EINTR && !crate::signals::stop_requested() {}
    }
}

/// One `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)` until `deadline_ns`: 0 at the
/// deadline (at once when it has passed), `EINTR` when a signal came first, another errno on
/// a bad time.
pub fn sleep_until_once(deadline_ns: u64) -> i32 {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: valid timespec; a null remainder is allowed with TIMER_ABSTIME.
    unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        )
    }
}

/// The plant's clock, read on another host (`stance run --remote-plant`): this host's
/// `CLOCK_MONOTONIC` plus an offset learned from the samples that cross.
///
/// Every time on the wire is on the plant's clock (`t_sample_ns` is its tick), and the
/// receivers' checks compare a sample's times with their own clock (a `t_publish_ns` more than
/// 1 s ahead is refused; a torque published before the tick it answers is refused). Two hosts'
/// monotonic clocks count from their own boots, so across a tunnel the processes away from the
/// plant stamp and check on the plant's clock instead: `now = local + offset`, with `offset`
/// the largest `t_publish - t_received` seen (the sample that travelled fastest), let down by
/// [`DRIFT_PPM`] of the time since, so a drift of the hosts' crystals is followed. The stamps
/// are then behind the plant's true time by the link's shortest latency, never ahead, so a
/// torque is never stamped before its tick; hop latencies measured on it are the link's
/// latency beyond its shortest.
///
/// `PlantClock::new(false)` (one host) is `CLOCK_MONOTONIC` itself: offset 0, nothing learned.
#[derive(Debug, Clone, Copy)]
pub struct PlantClock {
    remote: bool,
    /// `(offset_ns, local_ns of the last observation)`.
    offset: Option<(i64, u64)>,
}

/// When a sample arrived: this host's clock, and the plant's.
#[derive(Debug, Clone, Copy)]
pub struct Arrival {
    /// `CLOCK_MONOTONIC` here, ns.
    pub local: u64,
    /// The same instant on the plant's clock, ns.
    pub at: u64,
}

/// How fast the learned offset is let down, parts per million of the time elapsed: above a
/// crystal's drift (tens of ppm).
pub const DRIFT_PPM: i64 = 200;

impl PlantClock {
    /// Another host's plant, its offset learned from the samples (`remote = true`), or one
    /// host's (`false`: `CLOCK_MONOTONIC` itself).
    pub fn new(remote: bool) -> Self {
        PlantClock {
            remote,
            offset: None,
        }
    }

    /// The offset learned so far, ns (0 before any sample, and always on one host).
    pub fn offset_ns(&self) -> i64 {
        self.offset.map_or(0, |(o, _)| o)
    }

    /// `local_ns` on the plant's clock.
    pub fn at(&self, local_ns: u64) -> u64 {
        local_ns.saturating_add_signed(self.offset_ns())
    }

    /// `plant_ns` (the plant's clock) on this host's clock.
    pub fn local_of(&self, plant_ns: u64) -> u64 {
        plant_ns.saturating_add_signed(-self.offset_ns())
    }

    /// Now on the plant's clock.
    pub fn now_ns(&self) -> u64 {
        self.at(monotonic_ns())
    }

    /// A sample stamped `t_publish_ns` (plant's clock) arrives now: its arrival, on both
    /// clocks. The first sample from a remote plant sets the offset (else nothing could pass
    /// the checks made with [`Arrival::at`]); call [`Self::accepted`] once it passed them.
    pub fn arrived(&mut self, t_publish_ns: u64) -> Arrival {
        let local = monotonic_ns();
        if self.learning() {
            self.observe(t_publish_ns, local);
        }
        Arrival {
            local,
            at: self.at(local),
        }
    }

    /// The sample of `arrival`, stamped `t_publish_ns`, passed the checks: learn from it.
    pub fn accepted(&mut self, t_publish_ns: u64, arrival: Arrival) {
        self.observe(t_publish_ns, arrival.local);
    }

    /// Learns from a sample stamped `t_publish_ns` that arrived at `local_ns` (no-op on one
    /// host).
    fn observe(&mut self, t_publish_ns: u64, local_ns: u64) {
        if !self.remote {
            return;
        }
        let seen = t_publish_ns as i64 - local_ns as i64;
        let offset = match self.offset {
            None => seen,
            Some((o, since)) => {
                let elapsed = local_ns.saturating_sub(since) as i64;
                seen.max(o - elapsed * DRIFT_PPM / 1_000_000)
            }
        };
        self.offset = Some((offset, local_ns));
    }

    /// Whether the offset is still to be learned (remote, no sample yet).
    pub fn learning(&self) -> bool {
        self.remote && self.offset.is_none()
    }
}

#[cfg(test)]
mod plant_clock_tests {
    use super::PlantClock;

    #[test]
    fn one_host_is_the_monotonic_clock() {
        let mut c = PlantClock::new(false);
        c.observe(5_000_000_000, 1);
        assert_eq!(c.offset_ns(), 0);
        assert_eq!(c.at(123), 123);
        assert!(!c.learning());
    }

    #[test]
    fn the_offset_is_the_fastest_sample_and_stamps_never_run_ahead_of_the_plant() {
        // The plant's host booted 1000 s after this one: its clock is 1000 s behind.
        let true_offset: i64 = -1_000_000_000_000;
        let mut c = PlantClock::new(true);
        assert!(c.learning());
        let local0: u64 = 2_000_000_000_000;
        for (k, latency_us) in [900u64, 400, 650, 300, 1200, 500].into_iter().enumerate() {
            let local_pub = local0 + k as u64 * 20_000_000; // 50 Hz
            let t_publish = (local_pub as i64 + true_offset) as u64;
            c.observe(t_publish, local_pub + latency_us * 1000);
        }
        // The learned offset is the true one less the shortest latency (300 µs), up to the
        // let-down of 200 ppm over the 60 ms since that sample (12 µs).
        let err = c.offset_ns() - (true_offset - 300_000);
        assert!((-12_000..=0).contains(&err), "offset error {err} ns");
        // A stamp made now is behind the plant's true time, by about the shortest latency.
        let local_now = local0 + 5 * 20_000_000 + 700_000;
        let true_now = (local_now as i64 + true_offset) as u64;
        let stamped = c.at(local_now);
        assert!(stamped < true_now && true_now - stamped <= 312_000);
    }

    #[test]
    fn a_drifting_plant_clock_is_followed() {
        // The plant's clock runs 50 ppm slow: over 100 s its offset falls by 5 ms.
        let mut c = PlantClock::new(true);
        let latency: u64 = 200_000;
        let mut worst: i64 = 0;
        for k in 0..5_000u64 {
            let local_pub = 1_000_000_000 + k * 20_000_000;
            let drift = (k * 20_000_000 / 1_000_000 * 50) as i64;
            let t_publish = local_pub as i64 - drift;
            c.observe(t_publish as u64, local_pub + latency);
            let true_offset = -drift;
            worst = worst.max(c.offset_ns() - (true_offset - latency as i64));
        }
        // Never more than a sample's let-down ahead of the truth, whatever the drift.
        assert!(worst <= 20_000, "ran {worst} ns ahead of the plant's clock");
    }
}
