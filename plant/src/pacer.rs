//! The plant's clock: when tick `k` starts, which torque answers it, and what happens when
//! none does.
//!
//! Realtime mode: tick `k` starts at the absolute time `t_k = t_0 + kδ` (`t_0` is 20 ms after
//! [`Pacer::new`]). Before `t_k` the plant waits on torque events (no spinning) until
//! [`EARLY_NS`] before `t_k`, so an arrival time is known, then sleeps to `t_k` exactly. The
//! torque answering tick `k-1` is on time if it was taken by then, or if it is found just
//! after the wake-up with `t_publish_ns ≤ t_k` (its arrival is then taken as its publish
//! time); otherwise tick `k` is a **deadline miss**. Lockstep mode: the plant waits for the
//! answer however long it takes, up to [`LOCKSTEP_TIMEOUT`]; there are no misses.
//!
//! On a miss the plant holds the last torque for `[fallback] after_misses` consecutive
//! misses, then applies its [`MissPolicy`] (hold, zero, or `-K y` on its last measurement).
//! Every torque taken is checked ([`Torque::check`]): a refused one is counted by kind and
//! never applied; a valid one that answers another tick is counted as stale.
//!
//! The clock and the channel are parameters ([`Sleep`], [`TorqueSource`]), so these rules are
//! tested without iceoryx2 or real time (the tests below).

use crate::miss_policy::MissPolicy;
use nalgebra::SVector;
use stance_common::Mode;
use stance_common::clock::Sleep;
use stance_common::wire::messages::{RejectCounts, SeqTracker, Torque};
use std::time::Duration;

/// How long before `t_k` the realtime plant stops waiting on torque events and sleeps to `t_k`.
pub const EARLY_NS: u64 = 200_000;
/// In lockstep, how long the plant waits for one torque before giving up.
pub const LOCKSTEP_TIMEOUT: Duration = Duration::from_secs(10);
/// In lockstep, the longest single wait on the torque channel (a stop request is seen
/// within it).
pub const LOCKSTEP_WAIT_SLICE: Duration = Duration::from_millis(50);
/// From [`Pacer::new`] to `t_0`: time for the first measurement's subscribers to settle.
pub const START_DELAY_NS: u64 = 20_000_000;

/// The torque channel as the pacer sees it.
pub trait TorqueSource {
    /// What the channel fails with.
    type Error;
    /// Blocks until a torque event or until `timeout` has passed.
    fn wait(&mut self, timeout: Duration) -> Result<(), Self::Error>;
    /// The next buffered torque, if any.
    fn take(&mut self) -> Result<Option<Torque>, Self::Error>;
}

/// What the plant does at a tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickPlan<const NU: usize> {
    /// The command to apply from this tick (`None`: hold the last one).
    pub command: Option<SVector<f64, NU>>,
    /// The answer to the previous tick did not arrive in time.
    pub miss: bool,
    /// The answering torque's `t_publish_ns - t_sample_ns` (NaN on a miss and at tick 0).
    pub latency_ns: f64,
    /// Timing of the answer, for the histograms.
    pub timing: Timing,
}

/// Timing facts of one tick, ns (`None` where they do not apply).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Timing {
    /// Wake-up after `t_k` (realtime, tick > 0).
    pub wake_lateness: Option<u64>,
    /// The torque's publish to its arrival at the plant.
    pub hop: Option<u64>,
    /// `t_sample` of the answered tick to the torque's arrival.
    pub end_to_end: Option<u64>,
    /// `t_k` minus the torque's arrival (realtime, on time).
    pub slack: Option<u64>,
}

/// What waiting for tick `k` came to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Next<const NU: usize> {
    /// Run the tick with this plan.
    Tick(TickPlan<NU>),
    /// A stop was requested while waiting (lockstep); the run ends before the tick.
    Stop,
    /// Lockstep: no answer to `tick` within [`LOCKSTEP_TIMEOUT`].
    TimedOut {
        /// The tick whose answer never came.
        tick: u64,
    },
}

/// What the pacer counted over a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PaceCounts {
    /// Deadline misses.
    pub misses: u64,
    /// The first missed tick.
    pub first_miss: Option<u64>,
    /// The last missed tick.
    pub last_miss: Option<u64>,
    /// Valid torques that answered another tick than the one awaited.
    pub stale: u64,
    /// Ticks on which the fallback law (not the held torque) was applied.
    pub fallback_ticks: u64,
    /// Refused torques, by kind.
    pub rejected: RejectCounts,
}

/// The plant's clock and tick accountant for `NX` states and `NU` inputs.
pub struct Pacer<const NX: usize, const NU: usize, C: Sleep> {
    clock: C,
    mode: Mode,
    t0_ns: u64,
    dt_ns: u64,
    miss_policy: MissPolicy<NX, NU>,
    seq: SeqTracker,
    consecutive_misses: u32,
    counts: PaceCounts,
}

impl<const NX: usize, const NU: usize, C: Sleep> Pacer<NX, NU, C> {
    /// A pacer whose tick 0 is [`START_DELAY_NS`] from now, ticking every `dt_ns`.
    pub fn new(clock: C, mode: Mode, dt_ns: u64, miss_policy: MissPolicy<NX, NU>) -> Self {
        let t0_ns = clock.now_ns() + START_DELAY_NS;
        Pacer {
            clock,
            mode,
            t0_ns,
            dt_ns,
            miss_policy,
            seq: SeqTracker::default(),
            consecutive_misses: 0,
            counts: PaceCounts::default(),
        }
    }

    /// What was counted so far.
    pub fn counts(&self) -> &PaceCounts {
        &self.counts
    }

    /// The clock.
    pub fn clock(&self) -> &C {
        &self.clock
    }

    /// `t_k` in realtime mode; the clock's now in lockstep (there is no schedule).
    pub fn t_sample_ns(&self, k: u64) -> u64 {
        match self.mode {
            Mode::Realtime => self.deadline_ns(k),
            Mode::Lockstep => self.clock.now_ns(),
        }
    }

    /// The start of tick `k`, `t_0 + kδ`.
    pub fn deadline_ns(&self, k: u64) -> u64 {
        self.t0_ns + k * self.dt_ns
    }

    /// Waits for tick `k` and decides what it applies. `last_y` is the plant's last
    /// measurement (the `lqr` fallback's input); `stop` is asked between waits.
    pub fn next_tick<S: TorqueSource>(
        &mut self,
        k: u64,
        source: &mut S,
        last_y: &SVector<f64, NX>,
        stop: impl Fn() -> bool,
    ) -> Result<Next<NU>, S::Error> {
        if k == 0 {
            if self.mode == Mode::Realtime {
                self.clock.sleep_until(self.t0_ns);
            }
            return Ok(Next::Tick(TickPlan {
                command: None,
                miss: false,
                latency_ns: f64::NAN,
                timing: Timing::default(),
            }));
        }
        let deadline = self.deadline_ns(k);
        let mut timing = Timing::default();
        let got = match self.mode {
            Mode::Realtime => {
                let mut got = None;
                loop {
                    let now = self.clock.now_ns();
                    if got.is_some() || now + EARLY_NS >= deadline || stop() {
                        break;
                    }
                    source.wait(Duration::from_nanos(deadline - now - EARLY_NS))?;
                    if let Some(g) = self.drain(k - 1, source)? {
                        got = Some(g);
                    }
                }
                self.clock.sleep_until(deadline);
                timing.wake_lateness = Some(self.clock.now_ns().saturating_sub(deadline));
                if got.is_none() {
                    // Published by t_k counts as on time (arrival ≤ publish + the hop).
                    got = self
                        .drain(k - 1, source)?
                        .filter(|(t, _)| t.t_publish_ns <= deadline)
                        .map(|(t, _)| (t, t.t_publish_ns));
                }
                got
            }
            Mode::Lockstep => {
                let start = self.clock.now_ns();
                loop {
                    if let Some(t) = self.drain(k - 1, source)? {
                        break Some(t);
                    }
                    if stop() {
                        return Ok(Next::Stop);
                    }
                    if self.clock.now_ns().saturating_sub(start)
                        > LOCKSTEP_TIMEOUT.as_nanos() as u64
                    {
                        return Ok(Next::TimedOut { tick: k - 1 });
                    }
                    source.wait(LOCKSTEP_WAIT_SLICE)?;
                }
            }
        };
        Ok(Next::Tick(match got {
            Some((t, arrival)) => {
                self.consecutive_misses = 0;
                timing.hop = Some(arrival.saturating_sub(t.t_publish_ns));
                timing.end_to_end = Some(arrival.saturating_sub(t.t_sample_ns));
                if self.mode == Mode::Realtime {
                    timing.slack = Some(deadline.saturating_sub(arrival));
                }
                TickPlan {
                    command: Some(SVector::from_fn(|i, _| t.torque_nm[i])),
                    miss: false,
                    latency_ns: t.t_publish_ns.saturating_sub(t.t_sample_ns) as f64,
                    timing,
                }
            }
            None => {
                let c = &mut self.counts;
                c.misses += 1;
                c.first_miss.get_or_insert(k);
                c.last_miss = Some(k);
                self.consecutive_misses = self.consecutive_misses.saturating_add(1);
                let command = self.miss_policy.command(self.consecutive_misses, last_y);
                if command.is_some() {
                    c.fallback_ticks += 1;
                }
                TickPlan {
                    command,
                    miss: true,
                    latency_ns: f64::NAN,
                    timing,
                }
            }
        }))
    }

    /// The newest valid torque answering `want` with its arrival time, taking everything
    /// buffered (refused ones counted by kind, valid ones for other ticks counted as stale).
    fn drain<S: TorqueSource>(
        &mut self,
        want: u64,
        source: &mut S,
    ) -> Result<Option<(Torque, u64)>, S::Error> {
        let mut found = None;
        while let Some(t) = source.take()? {
            let now = self.clock.now_ns();
            let checked = t.check(NU, self.seq.last(), now);
            if !self.seq.admit(t.seq, checked, &mut self.counts.rejected) {
                continue;
            }
            if t.seq == want {
                found = Some((t, now));
            } else {
                self.counts.stale += 1;
            }
        }
        Ok(found)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use stance_common::clock::Clock;
    use stance_common::scenario::{FallbackConfig, FallbackKind};
    use stance_common::wire::messages::{MAX_INPUTS, Reject};
    use std::cell::Cell;
    use std::collections::VecDeque;
    use std::convert::Infallible;
    use std::rc::Rc;

    const DT: u64 = 1_000_000; // 1 kHz

    /// A clock that moves only when slept on or waited with; every sleep wakes `late` ns late.
    #[derive(Clone)]
    struct FakeClock {
        now: Rc<Cell<u64>>,
        late: u64,
    }
    impl Clock for FakeClock {
        fn now_ns(&self) -> u64 {
            self.now.get()
        }
    }
    impl Sleep for FakeClock {
        fn sleep_until(&mut self, deadline_ns: u64) {
            self.now.set(self.now.get().max(deadline_ns + self.late));
        }
    }

    /// Torques that become available at given times; a wait returns at the next arrival or
    /// at its timeout, whichever is first.
    struct FakeChannel {
        now: Rc<Cell<u64>>,
        queue: VecDeque<(u64, Torque)>,
        waits: usize,
    }
    impl TorqueSource for FakeChannel {
        type Error = Infallible;
        fn wait(&mut self, timeout: Duration) -> Result<(), Infallible> {
            self.waits += 1;
            let limit = self.now.get() + timeout.as_nanos() as u64;
            let next = self.queue.front().map_or(u64::MAX, |(at, _)| *at);
            self.now.set(self.now.get().max(next.min(limit)));
            Ok(())
        }
        fn take(&mut self) -> Result<Option<Torque>, Infallible> {
            match self.queue.front() {
                Some((at, _)) if *at <= self.now.get() => Ok(self.queue.pop_front().map(|q| q.1)),
                _ => Ok(None),
            }
        }
    }

    fn torque(seq: u64, t_sample: u64, t_publish: u64, u: f64) -> Torque {
        let mut torque_nm = [0.0; MAX_INPUTS];
        torque_nm[0] = u;
        Torque {
            seq,
            t_sample_ns: t_sample,
            t_publish_ns: t_publish,
            n_inputs: 1,
            status: 0,
            torque_nm,
            iterations: 1,
            reserved: 0,
            solve_ns: 0,
            objective: 0.0,
        }
    }

    fn policy(kind: FallbackKind, after: u32, k: f64) -> MissPolicy<2, 1> {
        let cfg = FallbackConfig {
            kind,
            after_misses: after,
            lqr: None,
        };
        MissPolicy::new(&cfg, nalgebra::SMatrix::<f64, 1, 2>::new(k, 0.0))
    }

    /// A pacer at 1 kHz starting at t = 1 s (so t_0 = 1.02 s), and its channel.
    fn setup(mode: Mode, p: MissPolicy<2, 1>, late: u64) -> (Pacer<2, 1, FakeClock>, FakeChannel) {
        let now = Rc::new(Cell::new(1_000_000_000));
        let clock = FakeClock {
            now: now.clone(),
            late,
        };
        let ch = FakeChannel {
            now,
            queue: VecDeque::new(),
            waits: 0,
        };
        (Pacer::new(clock, mode, DT, p), ch)
    }

    fn plan(n: Next<1>) -> TickPlan<1> {
        match n {
            Next::Tick(p) => p,
            other => panic!("expected a tick, got {other:?}"),
        }
    }

    const Y: SVector<f64, 2> = SVector::<f64, 2>::new(0.5, 0.0);

    #[test]
    fn tick_zero_sleeps_to_t0_and_holds_with_no_miss() {
        let (mut p, mut ch) = setup(Mode::Realtime, policy(FallbackKind::Zero, 0, 0.0), 0);
        let t0 = p.deadline_ns(0);
        assert_eq!(t0, 1_000_000_000 + START_DELAY_NS);
        let first = plan(p.next_tick(0, &mut ch, &Y, || false).unwrap());
        assert_eq!(p.clock().now_ns(), t0);
        assert_eq!((first.command, first.miss), (None, false));
        assert_eq!(p.t_sample_ns(0), t0);
        assert_eq!(p.t_sample_ns(3), t0 + 3 * DT);
    }

    #[test]
    fn an_answer_before_the_deadline_is_applied_with_its_timing() {
        let (mut p, mut ch) = setup(Mode::Realtime, policy(FallbackKind::Zero, 0, 0.0), 7_000);
        p.next_tick(0, &mut ch, &Y, || false).unwrap();
        let t0 = p.deadline_ns(0);
        // Published 300 µs after t_0 (sampled at t_0), taken at 300 µs.
        ch.queue
            .push_back((t0 + 300_000, torque(0, t0, t0 + 290_000, 4.0)));
        let pl = plan(p.next_tick(1, &mut ch, &Y, || false).unwrap());
        assert_eq!(pl.command, Some(SVector::from([4.0])));
        assert!(!pl.miss);
        assert_eq!(pl.latency_ns, 290_000.0);
        assert_eq!(pl.timing.hop, Some(10_000));
        assert_eq!(pl.timing.end_to_end, Some(300_000));
        assert_eq!(pl.timing.slack, Some(DT - 300_000));
        assert_eq!(pl.timing.wake_lateness, Some(7_000));
        assert_eq!(p.counts().misses, 0);
    }

    #[test]
    fn an_answer_published_by_the_deadline_but_taken_after_it_is_on_time() {
        let (mut p, mut ch) = setup(Mode::Realtime, policy(FallbackKind::Zero, 0, 0.0), 0);
        p.next_tick(0, &mut ch, &Y, || false).unwrap();
        let t1 = p.deadline_ns(1);
        // Inside the last EARLY_NS before t_1: the plant is already asleep when it arrives.
        ch.queue
            .push_back((t1 - 50_000, torque(0, p.deadline_ns(0), t1 - 60_000, 2.0)));
        let pl = plan(p.next_tick(1, &mut ch, &Y, || false).unwrap());
        assert!(!pl.miss);
        assert_eq!(pl.command, Some(SVector::from([2.0])));
        // Arrival is taken as the publish time.
        assert_eq!(pl.timing.hop, Some(0));
        assert_eq!(pl.timing.slack, Some(60_000));
    }

    #[test]
    fn a_late_answer_is_a_miss_then_stale_and_never_applied() {
        let (mut p, mut ch) = setup(Mode::Realtime, policy(FallbackKind::Hold, 1, 0.0), 0);
        p.next_tick(0, &mut ch, &Y, || false).unwrap();
        let (t0, t1) = (p.deadline_ns(0), p.deadline_ns(1));
        ch.queue
            .push_back((t1 + 100_000, torque(0, t0, t1 + 90_000, 9.0)));
        let pl = plan(p.next_tick(1, &mut ch, &Y, || false).unwrap());
        assert!(pl.miss);
        assert_eq!(pl.command, None, "hold the last torque");
        assert!(pl.latency_ns.is_nan());
        assert_eq!(pl.timing.hop, None);
        // Tick 2 awaits the answer to tick 1; the late answer to tick 0 is stale.
        ch.queue
            .push_back((t1 + 200_000, torque(1, t1, t1 + 190_000, 3.0)));
        let pl = plan(p.next_tick(2, &mut ch, &Y, || false).unwrap());
        assert_eq!(pl.command, Some(SVector::from([3.0])));
        let c = p.counts();
        assert_eq!(
            (c.misses, c.first_miss, c.last_miss, c.stale),
            (1, Some(1), Some(1), 1)
        );
    }

    #[test]
    fn the_fallback_takes_over_after_the_stated_number_of_misses() {
        // after_misses = 2: misses 1 and 2 hold, from the third on u = -K y.
        let (mut p, mut ch) = setup(Mode::Realtime, policy(FallbackKind::Lqr, 2, 10.0), 0);
        p.next_tick(0, &mut ch, &Y, || false).unwrap();
        let cmds: Vec<_> = (1..=4)
            .map(|k| plan(p.next_tick(k, &mut ch, &Y, || false).unwrap()).command)
            .collect();
        assert_eq!(
            cmds,
            vec![
                None,
                None,
                Some(SVector::from([-5.0])),
                Some(SVector::from([-5.0]))
            ]
        );
        let c = p.counts();
        assert_eq!(
            (c.misses, c.fallback_ticks, c.first_miss, c.last_miss),
            (4, 2, Some(1), Some(4))
        );
        // An answer resets the count: the next miss holds again.
        let t4 = p.deadline_ns(4);
        ch.queue
            .push_back((t4 + 10_000, torque(4, t4, t4 + 10_000, 1.0)));
        assert!(!plan(p.next_tick(5, &mut ch, &Y, || false).unwrap()).miss);
        assert_eq!(
            plan(p.next_tick(6, &mut ch, &Y, || false).unwrap()).command,
            None
        );
    }

    #[test]
    fn zero_fallback_from_the_first_miss() {
        let (mut p, mut ch) = setup(Mode::Realtime, policy(FallbackKind::Zero, 0, 0.0), 0);
        p.next_tick(0, &mut ch, &Y, || false).unwrap();
        let pl = plan(p.next_tick(1, &mut ch, &Y, || false).unwrap());
        assert_eq!((pl.miss, pl.command), (true, Some(SVector::zeros())));
    }

    #[test]
    fn refused_torques_are_counted_by_kind_and_not_applied() {
        let (mut p, mut ch) = setup(Mode::Realtime, policy(FallbackKind::Hold, 1, 0.0), 0);
        p.next_tick(0, &mut ch, &Y, || false).unwrap();
        let t0 = p.deadline_ns(0);
        let mut nan = torque(0, t0, t0 + 1_000, f64::NAN);
        nan.torque_nm[0] = f64::NAN;
        let mut wide = torque(0, t0, t0 + 2_000, 1.0);
        wide.n_inputs = 3;
        ch.queue.push_back((t0 + 1_000, nan));
        ch.queue.push_back((t0 + 2_000, wide));
        let pl = plan(p.next_tick(1, &mut ch, &Y, || false).unwrap());
        assert!(pl.miss);
        let r = p.counts().rejected;
        let at = |k: Reject| r.0[Reject::ALL.iter().position(|x| *x == k).unwrap()];
        assert_eq!((at(Reject::NonFinite), at(Reject::BadLength)), (1, 1));
    }

    #[test]
    fn lockstep_waits_for_the_answer_however_late_with_no_miss() {
        let (mut p, mut ch) = setup(Mode::Lockstep, policy(FallbackKind::Zero, 0, 0.0), 0);
        let before = p.clock().now_ns();
        p.next_tick(0, &mut ch, &Y, || false).unwrap();
        assert_eq!(p.clock().now_ns(), before, "lockstep does not sleep to t_0");
        // 3 s later, far beyond any deadline.
        ch.queue.push_back((
            before + 3_000_000_000,
            torque(0, before, before + 3_000_000_000, 6.0),
        ));
        let pl = plan(p.next_tick(1, &mut ch, &Y, || false).unwrap());
        assert_eq!((pl.miss, pl.command), (false, Some(SVector::from([6.0]))));
        assert_eq!(pl.timing.slack, None);
        assert_eq!(pl.timing.wake_lateness, None);
        assert!(ch.waits >= 1);
        assert_eq!(p.t_sample_ns(1), p.clock().now_ns());
    }

    #[test]
    fn lockstep_gives_up_after_its_timeout_and_stops_on_request() {
        let (mut p, mut ch) = setup(Mode::Lockstep, policy(FallbackKind::Zero, 0, 0.0), 0);
        p.next_tick(0, &mut ch, &Y, || false).unwrap();
        let start = p.clock().now_ns();
        assert_eq!(
            p.next_tick(1, &mut ch, &Y, || false).unwrap(),
            Next::TimedOut { tick: 0 }
        );
        let waited = p.clock().now_ns() - start;
        assert!(waited > LOCKSTEP_TIMEOUT.as_nanos() as u64);
        assert!(waited <= (LOCKSTEP_TIMEOUT + LOCKSTEP_WAIT_SLICE).as_nanos() as u64);
        assert_eq!(p.next_tick(1, &mut ch, &Y, || true).unwrap(), Next::Stop);
    }
}
