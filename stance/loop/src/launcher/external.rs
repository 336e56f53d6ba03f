//! A role left to an external program (`stance run --external ROLE`, docs/protocol.md):
//! whether it has connected (the publishers on the service it publishes on), and whether it
//! has died (iceoryx2's node registry: a dead node attached to that service).

use crate::core::{Failure, Role};
use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::ipc;
use serde_json::{Value, json};
use stance_common::wire::link::{self, LinkWatch};
use stance_common::wire::messages::{Estimate, Measurement, Torque};
use stance_common::wire::services::{self, NodeHandle, Peer, PubSub};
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

    /// The node names of its publishers now.
    pub fn publisher_nodes(&self) -> Vec<String> {
        match self {
            Channel::Plant(ps) => services::publisher_nodes(ps),
            Channel::Estimator(ps) => services::publisher_nodes(ps),
            Channel::Controller(ps) => services::publisher_nodes(ps),
        }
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

/// A plant's end of run as it says it: its end event ([`services::END_EVENT`]) on the
/// measurement events, looked at, never waited on. A plant that ends between two looks at its
/// publisher (a lockstep plant may run its whole scenario in tens of milliseconds) is seen to
/// end by this; across a tunnel it is the only sign.
pub struct EndWatch {
    listener: Listener<ipc::Service>,
    _events: services::Event,
}

impl EndWatch {
    /// Listens on `instance`'s measurement events.
    pub fn new(node: &NodeHandle, instance: &str) -> Result<Self, Failure> {
        let (_, events) = services::open::<Measurement>(node, instance)?;
        let listener = events
            .listener_builder()
            .create()
            .map_err(|e| Failure::runtime(format!("listener on the measurement events: {e:?}")))?;
        Ok(Self {
            listener,
            _events: events,
        })
    }

    /// Whether the end event has come since the last look.
    pub fn ended(&self) -> bool {
        let mut ended = false;
        let _ = self
            .listener
            .try_wait(|a| ended |= a.id == services::END_EVENT);
        ended
    }
}

/// A plant on another host (`stance run --remote-plant`), seen through the local tunnel: its
/// state (`stance/<instance>/link`) says whether the plant's channels cross, and the plant's
/// end event (carried with the measurement channel's events) says when its run is over.
pub struct Remote {
    link: LinkWatch,
    end: EndWatch,
    up: bool,
    /// Outages: `(down_at_s, up_at_s)`, the last open while the link is down.
    outages: Vec<(f64, Option<f64>)>,
    tunnel_pid: Option<u32>,
}

/// What a look at the remote plant found.
pub enum RemoteEvent {
    /// Nothing new.
    None,
    /// The plant's channels cross for the first time (the tunnel's pid).
    Connected(u32),
    /// The link went down (why).
    Down(String),
    /// It is up again.
    Up,
    /// The plant said its run has ended.
    Ended,
}

impl Remote {
    /// Subscribes to the local tunnel's state and listens for the plant's end.
    pub fn new(node: &NodeHandle, instance: &str) -> Result<Self, Failure> {
        Ok(Self {
            link: LinkWatch::new(node, instance)?,
            end: EndWatch::new(node, instance)?,
            up: false,
            outages: Vec::new(),
            tunnel_pid: None,
        })
    }

    /// Looks at the link and the end event, at `t_s` into the run; `seen`: connected before.
    pub fn poll(&mut self, t_s: f64, seen: bool) -> RemoteEvent {
        if self.end.ended() && seen {
            return RemoteEvent::Ended;
        }
        let state = self.link.fresh();
        if let Some(s) = state {
            self.tunnel_pid = Some(s.pid);
        }
        let up = state.is_some_and(|s| s.carries(link::PLANT));
        if up == self.up {
            return RemoteEvent::None;
        }
        self.up = up;
        if up {
            if !seen {
                return RemoteEvent::Connected(state.map_or(0, |s| s.pid));
            }
            if let Some(last) = self.outages.last_mut() {
                last.1 = Some(t_s);
            }
            return RemoteEvent::Up;
        }
        if !seen {
            return RemoteEvent::None;
        }
        self.outages.push((t_s, None));
        RemoteEvent::Down(link::describe(state))
    }

    /// How long the link has been down at `t_s`, when it is.
    pub fn down_for(&self, t_s: f64) -> Option<f64> {
        match self.outages.last() {
            Some((down, None)) => Some(t_s - down),
            _ => None,
        }
    }

    /// The link as it is now, in words.
    pub fn describe(&mut self) -> String {
        link::describe(self.link.fresh())
    }

    /// `processes.external.remote` of `summary.json`.
    pub fn to_json(&self) -> Value {
        let outages: Vec<Value> = self
            .outages
            .iter()
            .map(|(d, u)| json!({"down_at_s": d, "up_at_s": u}))
            .collect();
        json!({"tunnel_pid": self.tunnel_pid, "link_outages": outages})
    }
}
