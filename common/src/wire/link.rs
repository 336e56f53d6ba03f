//! The state of a tunnel to another host (`stance tunnel`, docs/cross-host.md), as the tunnel
//! publishes it on its own side: `stance/<instance>/link`, never carried across.
//!
//! Across a tunnel, the iceoryx2 ports a loop process sees on a channel are the tunnel's (its
//! bridge holds a publisher and a subscriber on every channel it carries), not the far side's
//! processes. So "is the estimator there?" is answered by the tunnel: which of the instance's
//! channels the far side offers (a process there holds a port on it) and which the tunnel has
//! bridged. The plant waits on it before starting its clock; both sides' run directories say
//! from it when the link was down.

use crate::clock::monotonic_ns;
use crate::wire::services::{self, Channel, ChannelPayload, IpcError};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

/// The bit of `channel` in [`LinkState`]'s masks.
pub const fn bit(channel: Channel) -> u32 {
    match channel {
        Channel::Measurement => 1,
        Channel::Estimate => 2,
        Channel::Torque => 4,
        Channel::Stats => 8,
        Channel::Link => 0,
    }
}

/// The channels a tunnel can carry, in the order of [`bit`].
pub const CHANNELS: [Channel; 4] = [
    Channel::Measurement,
    Channel::Estimate,
    Channel::Torque,
    Channel::Stats,
];

/// A plant's channels: its measurements out, the torques in (what must cross for it to run).
pub const PLANT: u32 = bit(Channel::Measurement) | bit(Channel::Torque);

/// A tunnel's state (protocol v3, `stance.v3.Link`), published when it changes and every
/// [`HEARTBEAT_MS`] ms.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[type_name("stance.v3.Link")]
pub struct LinkState {
    /// Sample number, from 0.
    pub seq: u64,
    /// When published, ns (CLOCK_MONOTONIC of this host).
    pub t_publish_ns: u64,
    /// The tunnel's process id.
    pub pid: u32,
    /// Zenoh peers the tunnel's session is connected to.
    pub peers: u32,
    /// Channels (by [`bit`]) the far side offers: a process there holds a port on them.
    pub remote: u32,
    /// Channels the tunnel has bridged (a bridge carries samples and events both ways).
    pub bridged: u32,
    /// Channels the far side offers under another payload type (another protocol version):
    /// never bridged, their samples never reach this side.
    pub disputed: u32,
    /// Reserved, zero.
    pub reserved: u32,
}

/// How often a tunnel republishes an unchanged state, ms.
pub const HEARTBEAT_MS: u64 = 100;

impl LinkState {
    /// The far side's processes are there and the tunnel carries the loop's channels that
    /// `wanted` (by [`bit`]) names.
    pub fn carries(&self, wanted: u32) -> bool {
        self.peers > 0 && self.remote & wanted == wanted && self.bridged & wanted == wanted
    }

    /// The channels of `mask` by name, `+`-joined (`measurement+torque`), `-` for none.
    pub fn names(mask: u32) -> String {
        let names: Vec<&str> = CHANNELS
            .into_iter()
            .filter(|c| mask & bit(*c) != 0)
            .map(Channel::as_str)
            .collect();
        if names.is_empty() {
            "-".into()
        } else {
            names.join("+")
        }
    }
}

/// `N peer(s); the other side offers …; bridged …` and what it refuses.
impl std::fmt::Display for LinkState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} peer(s); the other side offers {}; bridged {}",
            self.peers,
            LinkState::names(self.remote),
            LinkState::names(self.bridged)
        )?;
        if self.disputed != 0 {
            write!(
                f,
                "; REFUSED {} (the other side speaks another protocol version: docs/protocol.md)",
                LinkState::names(self.disputed)
            )?;
        }
        Ok(())
    }
}

/// The local tunnel as a process waiting on it sees it (`None`: no fresh state), in words,
/// with what to look at.
pub fn describe(state: Option<LinkState>) -> String {
    match state {
        None => "no tunnel publishes the link state here: is `stance tunnel` running?".into(),
        Some(s) if s.peers == 0 => format!(
            "the tunnel (pid {}) has no peer: is the other host's tunnel running and reachable?",
            s.pid
        ),
        Some(s) => format!("the tunnel (pid {}): {s}", s.pid),
    }
}

impl ChannelPayload for LinkState {
    const CHANNEL: Channel = Channel::Link;
}

/// A reader of the local tunnel's state: the newest sample, if a tunnel publishes one.
pub struct LinkWatch {
    subscriber: Subscriber<ipc::Service, LinkState, ()>,
    _service: services::PubSub<LinkState>,
    last: Option<LinkState>,
}

impl LinkWatch {
    /// Subscribes to `stance/<instance>/link`.
    pub fn new(node: &Node<ipc::Service>, instance: &str) -> Result<Self, IpcError> {
        let (service, _) = services::open::<LinkState>(node, instance)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(services::BUFFER)
            .create()
            .map_err(|e| IpcError {
                what: "subscriber on link".into(),
                detail: format!("{e:?}"),
            })?;
        Ok(Self {
            subscriber,
            _service: service,
            last: None,
        })
    }

    /// The newest state, reading what arrived since the last call; `None` before any.
    pub fn latest(&mut self) -> Option<LinkState> {
        while let Ok(Some(s)) = self.subscriber.receive() {
            self.last = Some(*s.payload());
        }
        self.last
    }

    /// The newest state if it is fresh (published within three heartbeats), else `None`: a
    /// tunnel that stopped publishing is gone.
    pub fn fresh(&mut self) -> Option<LinkState> {
        let s = self.latest()?;
        let age_ms = monotonic_ns().saturating_sub(s.t_publish_ns) / 1_000_000;
        (age_ms <= 3 * HEARTBEAT_MS).then_some(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_layout_is_the_documented_one() {
        // docs/protocol.md, `stance.v3.Link`: 2 u64 then 6 u32, 40 bytes, 8-aligned.
        assert_eq!(std::mem::size_of::<LinkState>(), 40);
        assert_eq!(std::mem::align_of::<LinkState>(), 8);
        assert_eq!(std::mem::offset_of!(LinkState, pid), 16);
        assert_eq!(std::mem::offset_of!(LinkState, disputed), 32);
    }

    #[test]
    fn carries_needs_the_peer_its_offers_and_the_bridges() {
        let all = bit(Channel::Measurement) | bit(Channel::Estimate) | bit(Channel::Torque);
        let mut s = LinkState {
            peers: 1,
            remote: all,
            bridged: all,
            ..LinkState::default()
        };
        assert!(s.carries(all));
        assert!(s.carries(PLANT));
        s.bridged = bit(Channel::Measurement);
        assert!(!s.carries(all));
        assert!(s.carries(bit(Channel::Measurement)));
        s.bridged = all;
        s.peers = 0;
        assert!(!s.carries(all));
        s.peers = 1;
        s.remote = all & !bit(Channel::Torque);
        assert!(!s.carries(all));
        assert!(!s.carries(PLANT));
        assert_eq!(LinkState::names(all), "measurement+estimate+torque");
        assert_eq!(LinkState::names(0), "-");
        s.disputed = bit(Channel::Torque);
        assert_eq!(
            s.to_string(),
            "1 peer(s); the other side offers measurement+estimate; bridged measurement+estimate+torque; REFUSED torque (the other side speaks another protocol version: docs/protocol.md)"
        );
    }
}
