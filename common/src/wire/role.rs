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
