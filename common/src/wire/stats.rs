//! Live statistics: what each loop process publishes about itself, ~2 Hz
//! (`[realtime] stats_hz`), on `stance/<instance>/stats` for `stance top` and `stance record`.
//!
//! One [`Stats`] sample per process per window: counts since the process started (samples
//! handled, deadline misses and miss events where the role sees them, refused samples, solver
//! statuses) and, over the last window only, the rate and the p50 / p99 / max of each of the
//! process's hops. [`StatsWindow`] makes them from the process's own histograms, which keep a
//! window beside their totals ([`Recorder::windowed`], made at start-up, reset in place): no
//! allocation in the loop. `docs/protocol.md` has the layout.

use crate::clock::monotonic_ns;
use crate::measures::histograms::Recorder;
use crate::wire::role::Role;
use iceoryx2::prelude::ZeroCopySend;

/// Hops a [`Stats`] sample holds.
pub const MAX_HOPS: usize = 4;
/// Solver statuses a [`Stats`] sample counts (by `stance_controller::Status::code`).
pub const MAX_STATUSES: usize = 8;
/// Bytes of a hop's name (ASCII, zero-padded).
pub const HOP_NAME_LEN: usize = 24;
/// A count the publishing role does not know (the controller never sees deadline misses).
pub const UNKNOWN: u64 = u64::MAX;

/// One hop's last window.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
pub struct HopWindow {
    /// The hop's histogram name (`end_to_end`, `measurement_hop`, `solve`, ...), ASCII,
    /// zero-padded; empty for an unused slot.
    pub name: [u8; HOP_NAME_LEN],
    /// Values recorded in the window.
    pub count: u64,
    /// Median over the window, ns (0 when `count` is 0).
    pub p50_ns: u64,
    /// 99th percentile over the window, ns.
    pub p99_ns: u64,
    /// Largest value in the window, ns.
    pub max_ns: u64,
}

impl HopWindow {
    /// An unused slot.
    pub const EMPTY: HopWindow = HopWindow {
        name: [0; HOP_NAME_LEN],
        count: 0,
        p50_ns: 0,
        p99_ns: 0,
        max_ns: 0,
    };
    /// The hop's name.
    pub fn name(&self) -> &str {
        let n = self
            .name
            .iter()
            .position(|b| *b == 0)
            .unwrap_or(HOP_NAME_LEN);
        std::str::from_utf8(&self.name[..n]).unwrap_or("?")
    }
}

/// A process's live statistics (protocol v3, `stance.v3.Stats`).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("stance.v3.Stats")]
pub struct Stats {
    /// Sample number of this process's stats, from 0.
    pub seq: u64,
    /// When the sample was published, ns (CLOCK_MONOTONIC).
    pub t_publish_ns: u64,
    /// The publishing process.
    pub pid: u32,
    /// [`Role`] code.
    pub role: u32,
    /// 0 for the first process of its role, i for its i-th restart (`stance run --restart`).
    pub incarnation: u32,
    /// Number of valid entries in `hops`.
    pub n_hops: u32,
    /// Samples handled since start: ticks (plant), measurements (estimator), solves
    /// (controller).
    pub samples: u64,
    /// Samples handled in the last window.
    pub window_samples: u64,
    /// Length of the last window, ns.
    pub window_ns: u64,
    /// Deadline misses since start (the plant's count; the estimator's from the measurements'
    /// `answered_seq`), or [`UNKNOWN`].
    pub misses: u64,
    /// Miss events since start (a run of consecutive missed ticks is one), or [`UNKNOWN`].
    pub miss_events: u64,
    /// Received samples refused since start (any reason, foreign publishers included).
    pub rejected: u64,
    /// Solver statuses since start, indexed by status code (controller; zeros otherwise).
    pub statuses: [u64; MAX_STATUSES],
    /// Median Newton iterations per solve over the last window (controller; 0 otherwise).
    pub iterations_p50: u32,
    /// Most Newton iterations of one solve in the last window.
    pub iterations_max: u32,
    /// The process's hops over the last window.
    pub hops: [HopWindow; MAX_HOPS],
}

impl Stats {
    /// Samples per second over the last window.
    pub fn rate_hz(&self) -> f64 {
        if self.window_ns == 0 {
            0.0
        } else {
            self.window_samples as f64 * 1e9 / self.window_ns as f64
        }
    }
    /// The valid hops.
    pub fn hops(&self) -> &[HopWindow] {
        &self.hops[..(self.n_hops as usize).min(MAX_HOPS)]
    }
    /// The publishing role, if the code is known.
    pub fn role(&self) -> Option<Role> {
        Role::from_code(self.role)
    }
}

/// What a process counts since its start, handed to [`StatsWindow::take`].
#[derive(Clone, Copy, Debug, Default)]
pub struct Totals {
    /// Samples handled.
    pub samples: u64,
    /// Deadline misses, if the role sees them.
    pub misses: Option<u64>,
    /// Miss events, if the role sees them.
    pub miss_events: Option<u64>,
    /// Refused samples.
    pub rejected: u64,
    /// Solver statuses by code.
    pub statuses: [u64; MAX_STATUSES],
}

/// The loop side of the statistics: a sample made from the process's own histograms'
/// windows ([`Recorder::windowed`]) and its totals when a window is due; no allocation.
pub struct StatsWindow {
    role: Role,
    incarnation: u32,
    period_ns: u64,
    window_start_ns: u64,
    /// `Totals::samples` when the window started: the window's count is derived from it.
    samples_at_start: u64,
    seq: u64,
}

impl StatsWindow {
    /// A window for `role` publishing at `rate_hz` (`None` when 0: the process publishes no
    /// statistics).
    pub fn new(role: Role, incarnation: u32, rate_hz: f64) -> Option<Self> {
        if rate_hz <= 0.0 || !rate_hz.is_finite() {
            return None;
        }
        Some(StatsWindow {
            role,
            incarnation,
            period_ns: (1e9 / rate_hz).round() as u64,
            window_start_ns: monotonic_ns(),
            samples_at_start: 0,
            seq: 0,
        })
    }
    /// Whether a sample is due at `now_ns`.
    #[inline]
    pub fn due(&self, now_ns: u64) -> bool {
        now_ns.saturating_sub(self.window_start_ns) >= self.period_ns
    }
    /// The sample of the window ending at `now_ns`: `hops` (at most [`MAX_HOPS`], the main
    /// one first) and `iterations` (a solver's) read from their windows, which are reset;
    /// then a new window starts. No allocation.
    pub fn take(
        &mut self,
        now_ns: u64,
        totals: &Totals,
        hops: &mut [&mut Recorder],
        iterations: Option<&mut Recorder>,
    ) -> Stats {
        let mut out = [HopWindow::EMPTY; MAX_HOPS];
        let n_hops = hops.len().min(MAX_HOPS);
        for (h, r) in out.iter_mut().zip(hops.iter_mut()) {
            let src = r.name.as_bytes();
            let n = src.len().min(HOP_NAME_LEN);
            h.name[..n].copy_from_slice(&src[..n]);
            if let Some(w) = &mut r.window {
                h.count = w.len();
                if h.count > 0 {
                    h.p50_ns = w.value_at_quantile(0.5);
                    h.p99_ns = w.value_at_quantile(0.99);
                    h.max_ns = w.max();
                }
                w.reset();
            }
        }
        let (mut iterations_p50, mut iterations_max) = (0, 0);
        if let Some(w) = iterations.and_then(|r| r.window.as_mut()) {
            if !w.is_empty() {
                iterations_p50 = w.value_at_quantile(0.5) as u32;
                iterations_max = w.max() as u32;
            }
            w.reset();
        }
        let s = Stats {
            seq: self.seq,
            t_publish_ns: monotonic_ns(),
            pid: std::process::id(),
            role: self.role as u32,
            incarnation: self.incarnation,
            n_hops: n_hops as u32,
            samples: totals.samples,
            window_samples: totals.samples.saturating_sub(self.samples_at_start),
            window_ns: now_ns.saturating_sub(self.window_start_ns),
            misses: totals.misses.unwrap_or(UNKNOWN),
            miss_events: totals.miss_events.unwrap_or(UNKNOWN),
            rejected: totals.rejected,
            statuses: totals.statuses,
            iterations_p50,
            iterations_max,
            hops: out,
        };
        self.seq += 1;
        self.samples_at_start = totals.samples;
        self.window_start_ns = now_ns;
        s
    }
}

/// Counts miss events: a run of consecutive missed ticks is one event.
#[derive(Clone, Copy, Debug, Default)]
pub struct MissEvents {
    last_missed: bool,
    /// Missed ticks.
    pub misses: u64,
    /// Events.
    pub events: u64,
}

impl MissEvents {
    /// Counts a tick, missed or not.
    #[inline]
    pub fn tick(&mut self, missed: bool) {
        if missed {
            self.misses += 1;
            if !self.last_missed {
                self.events += 1;
            }
        }
        self.last_missed = missed;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_window_reports_its_own_values_and_starts_again() {
        let mut w = StatsWindow::new(Role::Plant, 1, 2.0).expect("publishing");
        let mut e2e = Recorder::new("end_to_end", "", "ns").windowed();
        let mut hop = Recorder::new("torque_hop", "", "ns").windowed();
        let t0 = w.window_start_ns;
        assert!(!w.due(t0 + 499_999_999));
        assert!(w.due(t0 + 500_000_000));
        for v in 1..=100u64 {
            e2e.record(v * 1000);
        }
        hop.record(7);
        let totals = Totals {
            samples: 100,
            misses: Some(3),
            miss_events: Some(2),
            rejected: 1,
            statuses: [0; MAX_STATUSES],
        };
        let s = w.take(t0 + 500_000_000, &totals, &mut [&mut e2e, &mut hop], None);
        assert_eq!(s.role(), Some(Role::Plant));
        assert_eq!((s.seq, s.incarnation, s.n_hops), (0, 1, 2));
        assert_eq!(s.hops()[0].name(), "end_to_end");
        assert_eq!(s.hops()[1].name(), "torque_hop");
        assert_eq!(s.hops()[0].count, 100);
        // 2 significant digits: within 1 % of the exact order statistics.
        let near = |got: u64, want: f64| (got as f64 - want).abs() <= 0.01 * want;
        assert!(near(s.hops()[0].p50_ns, 50_000.0), "{}", s.hops()[0].p50_ns);
        assert!(near(s.hops()[0].p99_ns, 99_000.0), "{}", s.hops()[0].p99_ns);
        assert!(
            near(s.hops()[0].max_ns, 100_000.0),
            "{}",
            s.hops()[0].max_ns
        );
        assert_eq!((s.hops()[1].count, s.hops()[1].max_ns), (1, 7));
        assert!((s.rate_hz() - 200.0).abs() < 1e-9, "{}", s.rate_hz());
        assert_eq!((s.misses, s.miss_events, s.rejected), (3, 2, 1));
        // The next window holds only what came after; the totals keep everything.
        e2e.record(5);
        let s2 = w.take(
            t0 + 1_000_000_000,
            &Totals {
                samples: 100,
                ..Totals::default()
            },
            &mut [&mut e2e, &mut hop],
            None,
        );
        assert_eq!((s2.seq, s2.hops()[0].count, s2.hops()[0].max_ns), (1, 1, 5));
        assert_eq!((s2.window_samples, s2.misses), (0, UNKNOWN));
        assert_eq!(e2e.hist.len(), 101);
    }

    #[test]
    fn iterations_come_from_the_solvers_histogram() {
        let mut w = StatsWindow::new(Role::Controller, 0, 2.0).unwrap();
        let mut it = Recorder::new("iterations", "", "iterations").windowed();
        for n in [3, 3, 4, 9] {
            it.record(n);
        }
        let s = w.take(
            w.window_start_ns + 1,
            &Totals::default(),
            &mut [],
            Some(&mut it),
        );
        assert_eq!((s.iterations_p50, s.iterations_max, s.n_hops), (3, 9, 0));
    }

    #[test]
    fn the_layout_is_the_documented_one() {
        // docs/protocol.md, `stance.v3.Stats`.
        use std::mem::{offset_of, size_of};
        assert_eq!(size_of::<Stats>(), 376);
        assert_eq!(size_of::<HopWindow>(), 56);
        assert_eq!(offset_of!(Stats, samples), 32);
        assert_eq!(offset_of!(Stats, misses), 56);
        assert_eq!(offset_of!(Stats, statuses), 80);
        assert_eq!(offset_of!(Stats, iterations_p50), 144);
        assert_eq!(offset_of!(Stats, hops), 152);
        assert_eq!(offset_of!(HopWindow, count), 24);
    }

    #[test]
    fn no_rate_no_window() {
        assert!(StatsWindow::new(Role::Estimator, 0, 0.0).is_none());
    }

    #[test]
    fn consecutive_misses_are_one_event() {
        let mut m = MissEvents::default();
        for missed in [false, true, true, false, true, false, false, true] {
            m.tick(missed);
        }
        assert_eq!((m.misses, m.events), (4, 3));
    }
}
