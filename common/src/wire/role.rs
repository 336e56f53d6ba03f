//! The loop's three roles, as the wire knows them: who publishes on which channel.

use super::services::Channel;

/// One of the loop's three processes; its discriminant is its code on the wire
/// (`Stats::role`, docs/protocol.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum Role {
    /// The plant (owns the clock).
    Plant = 0,
    /// The estimator.
    Estimator = 1,
    /// The controller.
    Controller = 2,
}

impl Role {
    /// Every role, in the order their tables are merged (the plant's is the base).
    pub const ALL: [Role; 3] = [Role::Plant, Role::Estimator, Role::Controller];

    /// The subcommand name, the node name's role part and the stem of the role's files.
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Plant => "plant",
            Role::Estimator => "estimator",
            Role::Controller => "controller",
        }
    }

    /// The role of a wire code (`Stats::role`); `None` for a code no role has.
    pub fn from_code(code: u32) -> Option<Role> {
        Role::ALL.get(code as usize).copied()
    }

    /// The channel the role publishes on (`stance/<instance>/<channel>`).
    pub fn publishes(self) -> Channel {
        match self {
            Role::Plant => Channel::Measurement,
            Role::Estimator => Channel::Estimate,
            Role::Controller => Channel::Torque,
        }
    }

    /// The stem of the files of the role's `incarnation`-th process: `controller` for the
    /// first, `controller.r2` for its second restart.
    pub fn file_stem(self, incarnation: u32) -> String {
        if incarnation == 0 {
            self.as_str().to_string()
        } else {
            format!("{}.r{incarnation}", self.as_str())
        }
    }
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_role_publishes_its_own_channel() {
        let names = Role::ALL.map(|r| r.publishes().as_str());
        assert_eq!(names, ["measurement", "estimate", "torque"]);
    }

    #[test]
    fn wire_codes_round_trip_and_unknown_ones_are_none() {
        for r in Role::ALL {
            assert_eq!(Role::from_code(r as u32), Some(r));
        }
        assert_eq!(Role::from_code(3), None);
        assert_eq!(Role::from_code(u32::MAX), None);
    }

    #[test]
    fn file_stems_name_restarts() {
        assert_eq!(Role::Controller.file_stem(0), "controller");
        assert_eq!(Role::Estimator.file_stem(2), "estimator.r2");
    }
}

/// The role whose process publishes on `channel` (`None`: every loop process, or a tunnel).
pub fn publishing_role(channel: Channel) -> Option<&'static str> {
    match channel {
        Channel::Measurement => Some("plant"),
        Channel::Estimate => Some("estimator"),
        Channel::Torque => Some("controller"),
        Channel::Stats | Channel::Link => None,
    }
}

/// Whether a node named `name` is a peer that may publish on `channel` of `instance`: its
/// name is `<program>-<role>-<instance>` for the channel's publishing role (stance's own
/// `stance-plant-lab`, the C library's `peer-plant-lab`, the examples' `python-plant-lab`),
/// or it is the instance's tunnel or replay (`stance-tunnel-lab`, `stance-replay-lab`), which
/// publish on behalf of the loop's processes. Any node for the stats and link channels.
/// Allocation-free.
pub fn may_publish(name: &str, channel: Channel, instance: &str) -> bool {
    let Some(role) = publishing_role(channel) else {
        return true;
    };
    let Some(head) = name
        .strip_suffix(instance)
        .and_then(|h| h.strip_suffix('-'))
    else {
        return false;
    };
    head == "stance-tunnel"
        || head == "stance-replay"
        || head
            .strip_suffix(role)
            .is_some_and(|p| p.len() > 1 && p.ends_with('-'))
}

#[cfg(test)]
mod peer_names {
    use super::*;
    use crate::wire::services::Channel;

    #[test]
    fn a_peer_is_named_for_the_channels_role_on_the_instance() {
        use Channel::*;
        for (name, ch, ok) in [
            ("stance-plant-lab", Measurement, true),
            ("peer-plant-lab", Measurement, true),
            ("python-plant-lab", Measurement, true),
            ("stance-hostile-plant-lab", Measurement, true),
            ("stance-tunnel-lab", Measurement, true),
            ("stance-replay-lab", Torque, true),
            ("stance-controller-lab", Torque, true),
            ("python-estimator-lab", Estimate, true),
            // Another role, another instance, no program part, no name: not peers.
            ("stance-controller-lab", Measurement, false),
            ("stance-plant-lab2", Measurement, false),
            ("stance-plant-xlab", Measurement, false),
            ("plant-lab", Measurement, false),
            ("-plant-lab", Measurement, false),
            ("stance-rogue-lab", Torque, false),
            ("", Estimate, false),
            ("stance-tunnel-other", Torque, false),
            // Every loop process publishes stats.
            ("anything", Stats, true),
        ] {
            assert_eq!(may_publish(name, ch, "lab"), ok, "{name} on {ch:?}");
        }
    }
}
