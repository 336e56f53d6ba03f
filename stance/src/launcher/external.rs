//! A role left to an external program (`stance run --external ROLE`, docs/protocol.md):
//! whether it has connected (the publishers on the service it publishes on), and whether it
//! has died (iceoryx2's node registry: a dead node attached to that service).

use crate::core::{Failure, Role};
use stance_common::services::{self, NodeHandle, Peer};
use std::time::Duration;

/// How long `stance run --external` waits for the external program.
pub const EXTERNAL_TIMEOUT: Duration = Duration::from_secs(60);

/// The channel an external `role` publishes on: its publishers (the launcher creates no port,
/// so the count is not disturbed) and its dead peers other than the launcher's own children
/// (`ours`), whose resources are removed.
pub fn watch(
    node: &NodeHandle,
    instance: &str,
    role: Role,
    ours: &[u32],
) -> Result<(usize, Vec<Peer>), Failure> {
    use stance_common::messages::{Estimate, Measurement, Torque};
    Ok(match role {
        Role::Plant => services::watch_channel::<Measurement>(node, instance, ours)?,
        Role::Estimator => services::watch_channel::<Estimate>(node, instance, ours)?,
        Role::Controller => services::watch_channel::<Torque>(node, instance, ours)?,
    })
}
