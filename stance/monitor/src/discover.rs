//! The loops running on this machine, from iceoryx2's service registry: every service named
//! `stance/<instance>/<channel>` and the live nodes attached to it. A process of the loop is
//! found by its node's name (`stance-<role>-<instance>`) or, for a program of its own (an
//! external plant in Python, say), by the channels its node is attached to: measurement and
//! torque but not estimate is a plant; all three an estimator; estimate and torque a controller.

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use stance_common::wire::role::Role;
use stance_common::wire::services::Channel;
use std::collections::{BTreeMap, BTreeSet};

/// A live node attached to an instance's services.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Process {
    /// The node's name (may be empty).
    pub node: String,
    /// Its process.
    pub pid: u32,
    /// `plant`, `estimator`, `controller`, or none (a monitor, a probe, ...).
    pub role: Option<Role>,
    /// Whether the role came from the node's name (a stance process) rather than its channels.
    pub named: bool,
    /// The channels it is attached to.
    pub channels: BTreeSet<String>,
}

/// Every instance with a live node on one of its services: instance → processes.
pub fn instances() -> BTreeMap<String, Vec<Process>> {
    let mut seen: BTreeMap<String, BTreeMap<(u32, String), BTreeSet<String>>> = BTreeMap::new();
    let me = std::process::id();
    let _ = ipc::Service::list(stance_common::wire::services::config(), |s| {
        let name = s.static_details.name().to_string();
        let mut parts = name.splitn(3, '/');
        let (Some("stance"), Some(instance), Some(channel)) =
            (parts.next(), parts.next(), parts.next())
        else {
            return CallbackProgression::Continue;
        };
        let nodes = seen.entry(instance.to_string()).or_default();
        if let Some(d) = &s.dynamic_details {
            for n in &d.nodes {
                if let NodeState::Alive(view) = n
                    && let Some(det) = view.details()
                {
                    let pid = det.process_id().value() as u32;
                    if pid != me {
                        nodes
                            .entry((pid, det.name().to_string()))
                            .or_default()
                            .insert(channel.to_string());
                    }
                }
            }
        }
        CallbackProgression::Continue
    });
    seen.into_iter()
        .filter(|(_, nodes)| !nodes.is_empty())
        .map(|(instance, nodes)| {
            let procs = nodes
                .into_iter()
                .map(|((pid, node), channels)| {
                    let by_name = role_of_name(&node, &instance);
                    Process {
                        role: by_name.or_else(|| role_of_channels(&channels)),
                        named: by_name.is_some(),
                        node,
                        pid,
                        channels,
                    }
                })
                .collect();
            (instance, procs)
        })
        .collect()
}

/// The role a loop process's node name says (`stance-<role>-<instance>`).
fn role_of_name(node: &str, instance: &str) -> Option<Role> {
    let role = node
        .strip_prefix("stance-")?
        .strip_suffix(instance)?
        .strip_suffix('-')?;
    Role::ALL.into_iter().find(|r| r.as_str() == role)
}

/// The role whose ports a process holds: the plant publishes measurements and takes torques,
/// the estimator all three, the controller estimates and torques.
fn role_of_channels(c: &BTreeSet<String>) -> Option<Role> {
    let has = |n: Channel| c.contains(n.as_str());
    match (
        has(Channel::Measurement),
        has(Channel::Estimate),
        has(Channel::Torque),
    ) {
        (true, false, true) => Some(Role::Plant),
        (true, true, true) => Some(Role::Estimator),
        (false, true, true) => Some(Role::Controller),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roles_from_names_and_from_channels() {
        assert_eq!(role_of_name("stance-plant-a-b", "a-b"), Some(Role::Plant));
        assert_eq!(role_of_name("stance-monitor-a", "a"), None);
        assert_eq!(role_of_name("stance-plant-ab", "b"), None);
        let set = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<BTreeSet<_>>();
        assert_eq!(
            role_of_channels(&set(&["measurement", "torque"])),
            Some(Role::Plant)
        );
        assert_eq!(
            role_of_channels(&set(&["measurement", "estimate", "torque"])),
            Some(Role::Estimator)
        );
        assert_eq!(
            role_of_channels(&set(&["estimate", "torque"])),
            Some(Role::Controller)
        );
        assert_eq!(role_of_channels(&set(&["measurement"])), None);
    }
}
