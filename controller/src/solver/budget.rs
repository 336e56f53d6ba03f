//! The deadline gate consulted between Newton iterations.
//!
//! [`Deadline`] predicts the next iteration's cost from a running estimate (the larger of an
//! exponential average and the last measured iteration, so one slow iteration makes it
//! careful at once) and allows an iteration only if `now + estimate ≤ deadline`. Each refusal
//! shrinks the estimate a little, so an outlier cannot close the gate for good.
//! The clock is injected so the logic is tested without real time.

/// Asked by the solver between iterations.
pub trait Budget {
    /// Called once when the iterations start.
    fn start(&mut self) {}
    /// May iteration number `done` (0-based) start?
    fn allows_iteration(&mut self, done: usize) -> bool;
    /// Iteration `index` has finished.
    fn iteration_done(&mut self, _index: usize) {}
}

/// No deadline.
pub struct Unlimited;

impl Budget for Unlimited {
    fn allows_iteration(&mut self, _done: usize) -> bool {
        true
    }
}

/// Exactly `0` iterations at most: a recorded budget decision replayed without the clock
/// (a solve the deadline stopped after k iterations is stopped after k again, with the same
/// status: `Fallback` for k = 0, `BudgetExhausted` otherwise).
pub struct IterationCap(pub usize);

impl Budget for IterationCap {
    fn allows_iteration(&mut self, done: usize) -> bool {
        done < self.0
    }
}

pub use stance_common::clock::{Clock, MonotonicClock};

/// Allows an iteration only if it is predicted to finish by `deadline_ns`.
pub struct Deadline<C: Clock> {
    /// The clock.
    pub clock: C,
    /// Absolute deadline on the clock's time base, ns.
    pub deadline_ns: u64,
    /// Running estimate of one iteration, ns (kept across solves).
    pub estimate_ns: f64,
    last_ns: f64,
    started_ns: u64,
}

/// The deadline of the solve answering the sample of tick time `t_sample_ns`: the next tick,
/// `t_sample + δ`, less the margin the torque needs to reach the plant (`[realtime]
/// margin_ms`). On the plant's clock; saturating, so any time stamp on the wire is safe.
pub fn tick_deadline_ns(t_sample_ns: u64, dt_ns: u64, margin_ns: u64) -> u64 {
    t_sample_ns.saturating_add(dt_ns).saturating_sub(margin_ns)
}

impl<C: Clock> Deadline<C> {
    /// A gate with an initial per-iteration estimate (e.g. from a warm-up solve).
    pub fn new(clock: C, initial_estimate_ns: f64) -> Self {
        Deadline {
            clock,
            deadline_ns: 0,
            estimate_ns: initial_estimate_ns,
            last_ns: initial_estimate_ns,
            started_ns: 0,
        }
    }
    /// Predicted cost of the next iteration, ns.
    pub fn predicted_ns(&self) -> f64 {
        self.estimate_ns.max(self.last_ns)
    }
}

impl<C: Clock> Budget for Deadline<C> {
    fn start(&mut self) {
        self.started_ns = self.clock.now_ns();
    }
    fn allows_iteration(&mut self, _done: usize) -> bool {
        let now = self.clock.now_ns();
        let ok = (now as f64 + self.predicted_ns()) <= self.deadline_ns as f64;
        if !ok {
            // Forget a little on every refusal: the estimate only learns from iterations that
            // run, so one outlier (a preempted iteration) must not close the gate for good.
            self.last_ns *= 0.5;
            self.estimate_ns *= 0.9;
        }
        ok
    }
    fn iteration_done(&mut self, _index: usize) {
        let now = self.clock.now_ns();
        let took = now.saturating_sub(self.started_ns) as f64;
        self.started_ns = now;
        self.last_ns = took;
        self.estimate_ns = 0.8 * self.estimate_ns + 0.2 * took;
    }
}

/// Benchmarking aid (`[realtime] synthetic_iteration_load_us`): busy work at the end of every
/// iteration, counted as iteration cost by the budget it wraps (or by nothing, without one).
pub struct SyntheticLoad<'a, B: Budget> {
    inner: &'a mut B,
    spin_ns: u64,
}

impl<'a, B: Budget> SyntheticLoad<'a, B> {
    /// Wraps `inner`, adding `spin_ns` of busy work per iteration (0: none).
    pub fn new(inner: &'a mut B, spin_ns: u64) -> Self {
        SyntheticLoad { inner, spin_ns }
    }
}

impl<B: Budget> Budget for SyntheticLoad<'_, B> {
    fn start(&mut self) {
        self.inner.start()
    }
    fn allows_iteration(&mut self, done: usize) -> bool {
        self.inner.allows_iteration(done)
    }
    fn iteration_done(&mut self, index: usize) {
        if self.spin_ns > 0 {
            let until = stance_common::clock::monotonic_ns() + self.spin_ns;
            while stance_common::clock::monotonic_ns() < until {
                std::hint::spin_loop();
            }
        }
        self.inner.iteration_done(index)
    }
}
