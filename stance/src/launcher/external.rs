//! A role left to an external program (`stance run --external ROLE`, docs/protocol.md):
//! whether it has connected, by the publishers on the service it publishes on.

use crate::core::{Failure, Role};
use stance_common::services::{self, NodeHandle};
use std::time::Duration;

/// How long `stance run --external` waits for the external program.
pub const EXTERNAL_TIMEOUT: Duration = Duration::from_secs(60);

/// Publishers on the service an external `role` publishes on (no port is created, so the
/// count is not disturbed).
pub fn publishers(node: &NodeHandle, instance: &str, role: Role) -> Result<usize, Failure> {
    use iceoryx2::prelude::PortFactory;
    use stance_common::messages::{Estimate, Measurement, Torque};
    Ok(match role {
        Role::Plant => services::open::<Measurement>(node, instance)?
            .0
            .dynamic_config()
            .number_of_publishers(),
        Role::Estimator => services::open::<Estimate>(node, instance)?
            .0
            .dynamic_config()
            .number_of_publishers(),
        Role::Controller => services::open::<Torque>(node, instance)?
            .0
            .dynamic_config()
            .number_of_publishers(),
    })
}
