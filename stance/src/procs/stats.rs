//! A loop process's live statistics (`stance_common::stats`): recorded beside its histograms,
//! published on `stance/<instance>/stats` when a window is due (`[realtime] stats_hz`).

use super::ProcArgs;
use crate::core::{Failure, Role};
use stance_common::Scenario;
use stance_common::messages::monotonic_ns;
use stance_common::services::{NodeHandle, Sender};
use stance_common::stats::{Stats, StatsRole, StatsWindow, Totals};

/// The window and its publisher; does nothing when the scenario publishes no statistics.
pub struct Publish {
    inner: Option<(StatsWindow, Sender<Stats>)>,
}

impl Publish {
    /// Opens the stats service for `role` with the hops `names`.
    pub fn new(
        node: &NodeHandle,
        args: &ProcArgs,
        scenario: &Scenario,
        role: Role,
        names: &[&'static str],
    ) -> Result<Self, Failure> {
        let role = match role {
            Role::Plant => StatsRole::Plant,
            Role::Estimator => StatsRole::Estimator,
            Role::Controller => StatsRole::Controller,
        };
        let Some(window) =
            StatsWindow::new(role, args.incarnation, names, scenario.realtime.stats_hz)
        else {
            return Ok(Publish { inner: None });
        };
        let tx = Sender::<Stats>::new(node, &args.instance)?;
        Ok(Publish {
            inner: Some((window, tx)),
        })
    }
    /// Records a value of hop `i`.
    #[inline]
    pub fn hop(&mut self, i: usize, v_ns: u64) {
        if let Some((w, _)) = &mut self.inner {
            w.hop(i, v_ns);
        }
    }
    /// Records a solve's iterations.
    #[inline]
    pub fn iterations(&mut self, n: u32) {
        if let Some((w, _)) = &mut self.inner {
            w.iterations(n);
        }
    }
    /// Publishes the window's sample when it is due (`totals` is asked only then). A failed
    /// publish is not the loop's failure: the statistics are for onlookers.
    #[inline]
    pub fn poll(&mut self, totals: impl FnOnce() -> Totals) {
        if let Some((w, tx)) = &mut self.inner {
            let now = monotonic_ns();
            if w.due(now) {
                let s = w.take(now, &totals());
                let _ = tx.send(s);
            }
        }
    }
}
