//! How the plant paces the loop: the one choice every process of a run shares.

use std::str::FromStr;

/// How the plant paces the loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// Absolute-deadline ticks on CLOCK_MONOTONIC; a late torque is a deadline miss.
    Realtime,
    /// The plant waits for the torque answering each tick; no wall clock.
    Lockstep,
}

impl Mode {
    /// Every mode, in the order the CLI lists them.
    pub const ALL: [Mode; 2] = [Mode::Realtime, Mode::Lockstep];

    /// `realtime` or `lockstep`.
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Realtime => "realtime",
            Mode::Lockstep => "lockstep",
        }
    }
}

impl FromStr for Mode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Mode::ALL
            .into_iter()
            .find(|m| m.as_str() == s)
            .ok_or_else(|| format!("`{s}`: expected `realtime` or `lockstep`"))
    }
}

impl std::fmt::Display for Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}
