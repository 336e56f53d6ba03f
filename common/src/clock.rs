//! Time for the loop: `CLOCK_MONOTONIC` in nanoseconds (the time base of every `t_sample_ns`,
//! `t_publish_ns` and deadline on the wire) and absolute sleeps on it.
//!
//! The rules that depend on time (the controller's iteration budget, the plant's pacing and
//! deadline misses) take a clock as a parameter, so they are tested with a fake one.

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
        crate::messages::monotonic_ns()
    }
}

impl Sleep for MonotonicClock {
    /// `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`: absolute, so ticks do not drift;
    /// resumed after a signal unless it asked the process to stop ([`crate::signals`]).
    fn sleep_until(&mut self, deadline_ns: u64) {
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
}
