//! A role left to an external program (`stance run --external ROLE`, docs/protocol.md):
//! whether it has connected (the publishers on the service it publishes on), and whether it
//! has died (iceoryx2's node registry: a dead node attached to that service).

use crate::core::{Failure, Role};
use stance_common::messages::{Estimate, Measurement, Torque};
use stance_common::services::{self, NodeHandle, Peer, PubSub};
use std::time::Duration;

/// How long `stance run --external` waits for the external program.
pub const EXTERNAL_TIMEOUT: Duration = Duration::from_secs(60);

/// The channel an external role publishes on, opened once for the run.
pub enum Channel {
    /// An external plant's measurements.
    Plant(PubSub<Measurement>),
    /// An external estimator's estimates.
    Estimator(PubSub<Estimate>),
    /// An external controller's torques.
    Controller(PubSub<Torque>),
}

impl Channel {
    /// Opens the channel `role` publishes on (no port is created, so the counts are not
    /// disturbed).
    pub fn open(node: &NodeHandle, instance: &str, role: Role) -> Result<Self, Failure> {
        Ok(match role {
            Role::Plant => Channel::Plant(services::open(node, instance)?.0),
            Role::Estimator => Channel::Estimator(services::open(node, instance)?.0),
            Role::Controller => Channel::Controller(services::open(node, instance)?.0),
        })
    }

    /// Its publishers and its dead peers other than the launcher's own children (`ours`),
    /// whose resources are removed.
    pub fn watch(&self, ours: &[u32]) -> (usize, Vec<Peer>) {
        match self {
            Channel::Plant(ps) => services::watch_channel(ps, ours),
            Channel::Estimator(ps) => services::watch_channel(ps, ours),
            Channel::Controller(ps) => services::watch_channel(ps, ours),
        }
    }
}
