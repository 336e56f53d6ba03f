//! A loop process's live statistics (`stance_common::wire::stats`): recorded beside its histograms,
//! published on `stance/<instance>/stats` when a window is due (`[realtime] stats_hz`).

use super::ProcArgs;
use crate::core::{Failure, Role};
use stance_common::Scenario;
use stance_common::clock::monotonic_ns;
use stance_common::measures::histograms::Recorder;
use stance_common::wire::services::{NodeHandle, Sender};
use stance_common::wire::stats::{Stats, StatsWindow, Totals};

/// The window and its publisher; does nothing when the scenario publishes no statistics.
pub struct Publish {
    inner: Option<(StatsWindow, Sender<Stats>)>,
}

impl Publish {
    /// Opens the stats service for `role`.
    pub fn new(
        node: &NodeHandle,
        args: &ProcArgs,
        scenario: &Scenario,
        role: Role,
    ) -> Result<Self, Failure> {
        let Some(window) = StatsWindow::new(role, args.incarnation, scenario.realtime.stats_hz)
        else {
            return Ok(Publish { inner: None });
        };
        let tx = Sender::<Stats>::new(node, &args.instance)?;
        Ok(Publish {
            inner: Some((window, tx)),
        })
    }
    /// Publishes the window's sample when it is due, from the process's windowed histograms
    /// (`hops`, the main one first; a solver's `iterations`) and its `totals` (asked only
    /// then). A failed publish is not the loop's failure: the statistics are for onlookers.
    #[inline]
    pub fn poll(
        &mut self,
        hops: &mut [&mut Recorder],
        iterations: Option<&mut Recorder>,
        totals: impl FnOnce() -> Totals,
    ) {
        if let Some((w, tx)) = &mut self.inner {
            let now = monotonic_ns();
            if w.due(now) {
                let s = w.take(now, &totals(), hops, iterations);
                let _ = tx.send(s);
            }
        }
    }
}
