//! A role's ports on one loop, over the loop's own [`Sender`] and [`Receiver`] (the same
//! service settings, type names, events and publisher binding as stance's processes).

use crate::stance_result::{self, *};
use crate::{fail, stance_channel};
use iceoryx2::prelude::PortFactory;
use stance_common::clock::monotonic_ns;
use stance_common::wire::link::{self, LinkWatch};
use stance_common::wire::messages::{Estimate, MAX_INPUTS, MAX_STATES, Measurement, Torque};
use stance_common::wire::role::Role;
use stance_common::wire::services::{
    self, ChannelPayload, IpcError, NodeHandle, Receiver, Sender, has_dead_peer,
};
use std::time::Duration;

/// Which sample a take returns.
#[derive(Clone, Copy)]
pub enum Wait {
    /// The oldest waiting.
    Next,
    /// The newest waiting (older ones dropped).
    Newest,
}

/// A channel's port of this role.
pub(crate) enum Port<T: ChannelPayload> {
    /// The role publishes on it.
    Out(Sender<T>),
    /// The role takes from it; one sample found by a wait is kept for the next take.
    In { rx: Receiver<T>, pending: Option<T> },
    /// The role has no part in it.
    None,
}

impl<T: ChannelPayload> Port<T> {
    fn open(node: &NodeHandle, instance: &str, out: bool) -> Result<Self, IpcError> {
        Ok(if out {
            Port::Out(Sender::new(node, instance)?)
        } else {
            Port::In {
                rx: Receiver::new(node, instance)?,
                pending: None,
            }
        })
    }

    fn count(&self, publishers: bool) -> Option<usize> {
        let dc = match self {
            Port::Out(s) => s.services.0.dynamic_config(),
            Port::In { rx, .. } => rx.services.0.dynamic_config(),
            Port::None => return None,
        };
        Some(if publishers {
            dc.number_of_publishers()
        } else {
            dc.number_of_subscribers()
        })
    }

    fn dead_peer(&self) -> bool {
        match self {
            Port::Out(s) => has_dead_peer(&s.services.0),
            Port::In { rx, .. } => has_dead_peer(&rx.services.0),
            Port::None => false,
        }
    }
}

/// A payload the library carries: its channel, its port in a [`Peer`], its length check.
pub(crate) trait Payload: ChannelPayload {
    /// The C name of the channel.
    const C_CHANNEL: stance_channel;
    /// The peer's port of this channel.
    fn port(p: &mut Peer) -> &mut Port<Self>;
    /// Whether the length fields fit the arrays.
    fn lengths_fit(&self) -> bool;
    /// Sets `t_publish_ns`.
    fn stamp(&mut self, now_ns: u64);
}

impl Payload for Measurement {
    fn stamp(&mut self, now_ns: u64) {
        self.t_publish_ns = now_ns;
    }
    const C_CHANNEL: stance_channel = stance_channel::STANCE_MEASUREMENT;
    fn port(p: &mut Peer) -> &mut Port<Self> {
        &mut p.measurement
    }
    fn lengths_fit(&self) -> bool {
        self.n_states as usize <= MAX_STATES && self.n_inputs as usize <= MAX_INPUTS
    }
}
impl Payload for Estimate {
    fn stamp(&mut self, now_ns: u64) {
        self.t_publish_ns = now_ns;
    }
    const C_CHANNEL: stance_channel = stance_channel::STANCE_ESTIMATE;
    fn port(p: &mut Peer) -> &mut Port<Self> {
        &mut p.estimate
    }
    fn lengths_fit(&self) -> bool {
        self.n_states as usize <= MAX_STATES
    }
}
impl Payload for Torque {
    fn stamp(&mut self, now_ns: u64) {
        self.t_publish_ns = now_ns;
    }
    const C_CHANNEL: stance_channel = stance_channel::STANCE_TORQUE;
    fn port(p: &mut Peer) -> &mut Port<Self> {
        &mut p.torque
    }
    fn lengths_fit(&self) -> bool {
        self.n_inputs as usize <= MAX_INPUTS
    }
}

/// One role's ports. Fields drop in order: the ports before their node.
pub struct Peer {
    role: Role,
    instance: String,
    measurement: Port<Measurement>,
    estimate: Port<Estimate>,
    torque: Port<Torque>,
    /// A plant's view of the tunnel, when its peers are across one.
    link: Option<LinkWatch>,
    ended: bool,
    node: NodeHandle,
}

fn ipc(e: IpcError) -> stance_result {
    let text = e.to_string();
    let code = if text.contains("Incompatible") || text.contains("DoesNotSupport") {
        STANCE_ERROR_INCOMPATIBLE
    } else {
        STANCE_ERROR_IPC
    };
    fail(code, format!("stance_peer: {text}"))
}

fn role_error(role: Role, what: &str) -> stance_result {
    fail(
        STANCE_ERROR_ROLE,
        format!("stance_peer: a {} does not {what}", role.as_str()),
    )
}

impl Peer {
    /// Opens `role_code`'s ports on `instance`.
    pub fn open(role_code: u32, instance: &str) -> Result<Peer, stance_result> {
        let role = Role::from_code(role_code).ok_or_else(|| {
            fail(
                STANCE_ERROR_ARGUMENT,
                format!(
                    "stance_peer_open: role {role_code}: expected STANCE_PLANT (0), STANCE_ESTIMATOR (1) or STANCE_CONTROLLER (2)"
                ),
            )
        })?;
        let valid = !instance.is_empty()
            && instance
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
        if !valid {
            return Err(fail(
                STANCE_ERROR_ARGUMENT,
                format!(
                    "stance_peer_open: instance {instance:?}: expected letters, digits, `-` or `_` (the name given to `stance run --instance`)"
                ),
            ));
        }
        if let Err(e) = services::domain() {
            return Err(fail(
                STANCE_ERROR_ARGUMENT,
                format!("stance_peer_open: {e}"),
            ));
        }
        let node = services::node(&format!("peer-{}", role.as_str()), instance).map_err(ipc)?;
        // Receivers before senders, as stance's processes: a plant's estimator is subscribed
        // before the clock starts.
        let (measurement, estimate, torque) = match role {
            Role::Plant => {
                let t = Port::open(&node, instance, false).map_err(ipc)?;
                (
                    Port::open(&node, instance, true).map_err(ipc)?,
                    Port::None,
                    t,
                )
            }
            Role::Estimator => {
                let m = Port::open(&node, instance, false).map_err(ipc)?;
                let t = Port::open(&node, instance, false).map_err(ipc)?;
                (m, Port::open(&node, instance, true).map_err(ipc)?, t)
            }
            Role::Controller => {
                let e = Port::open(&node, instance, false).map_err(ipc)?;
                (
                    Port::None,
                    e,
                    Port::open(&node, instance, true).map_err(ipc)?,
                )
            }
        };
        Ok(Peer {
            role,
            instance: instance.to_string(),
            measurement,
            estimate,
            torque,
            link: None,
            ended: false,
            node,
        })
    }

    /// Publishes `sample`, stamped with the publish time.
    pub fn publish<T: Payload>(&mut self, mut sample: T) -> Result<stance_result, stance_result> {
        if !sample.lengths_fit() {
            return Err(fail(
                STANCE_ERROR_ARGUMENT,
                format!(
                    "stance_peer_publish: a length field beyond the arrays ({MAX_STATES} states, {MAX_INPUTS} inputs at most)"
                ),
            ));
        }
        let role = self.role;
        let Port::Out(tx) = T::port(self) else {
            return Err(role_error(
                role,
                &format!("publish on the {} channel", T::CHANNEL.as_str()),
            ));
        };
        sample.stamp(monotonic_ns());
        tx.send(sample).map_err(ipc)?;
        Ok(STANCE_OK)
    }

    /// Takes the next or the newest sample of `T`'s channel.
    pub fn take<T: Payload>(&mut self, which: Wait) -> Result<Option<T>, stance_result> {
        let role = self.role;
        let Port::In { rx, pending } = T::port(self) else {
            return Err(role_error(
                role,
                &format!("take from the {} channel", T::CHANNEL.as_str()),
            ));
        };
        let mut got = pending.take();
        if got.is_none() || matches!(which, Wait::Newest) {
            while let Some(s) = rx.take().map_err(ipc)? {
                got = Some(s);
                if matches!(which, Wait::Next) {
                    break;
                }
            }
        }
        Ok(got)
    }

    /// Waits for a sample on `channel` until `deadline_ns`.
    pub fn wait(
        &mut self,
        channel: stance_channel,
        deadline_ns: u64,
    ) -> Result<stance_result, stance_result> {
        match channel {
            stance_channel::STANCE_MEASUREMENT => self.wait_on::<Measurement>(deadline_ns),
            stance_channel::STANCE_ESTIMATE => self.wait_on::<Estimate>(deadline_ns),
            stance_channel::STANCE_TORQUE => self.wait_on::<Torque>(deadline_ns),
        }
    }

    fn wait_on<T: Payload>(&mut self, deadline_ns: u64) -> Result<stance_result, stance_result> {
        let role = self.role;
        let mut ended = self.ended;
        let Port::In { rx, pending } = T::port(self) else {
            return Err(role_error(
                role,
                &format!("wait on the {} channel", T::CHANNEL.as_str()),
            ));
        };
        let result = loop {
            if pending.is_some() {
                break STANCE_OK;
            }
            if let Some(s) = rx.take().map_err(ipc)? {
                *pending = Some(s);
                break STANCE_OK;
            }
            if ended && T::C_CHANNEL == stance_channel::STANCE_MEASUREMENT {
                break STANCE_END;
            }
            let now = monotonic_ns();
            if now >= deadline_ns {
                break STANCE_TIMEOUT;
            }
            let w = rx
                .wait(Duration::from_nanos(deadline_ns - now))
                .map_err(ipc)?;
            ended |= w.ended;
            if w.interrupted {
                break STANCE_INTERRUPTED;
            }
        };
        self.ended = ended;
        Ok(result)
    }

    /// Waits until the role's channels have their peers (across a tunnel: until its link
    /// state says the far side offers the plant's channels and they are bridged, as stance's
    /// plant waits).
    pub fn wait_for_peers(&mut self, deadline_ns: u64) -> stance_result {
        loop {
            match self.peers_present() {
                Ok(true) => return STANCE_OK,
                Ok(false) => {}
                Err(e) => return e,
            }
            if monotonic_ns() >= deadline_ns {
                return STANCE_TIMEOUT;
            }
            if crate::stance_sleep_until(monotonic_ns() + 1_000_000) == STANCE_INTERRUPTED {
                return STANCE_INTERRUPTED;
            }
        }
    }

    fn peers_present(&mut self) -> Result<bool, stance_result> {
        fn ok<T: ChannelPayload>(p: &Port<T>) -> bool {
            match p {
                Port::Out(_) => p.count(false) >= Some(1),
                Port::In { .. } => p.count(true) >= Some(1),
                Port::None => true,
            }
        }
        if !(ok(&self.measurement) && ok(&self.estimate) && ok(&self.torque)) {
            return Ok(false);
        }
        // A plant whose torque publisher is a tunnel's: the ports are there as soon as the
        // tunnel is; the estimator and controller are when its link state says so.
        let Port::In { rx, .. } = &self.torque else {
            return Ok(true);
        };
        if self.role != Role::Plant || services::tunnel_on(&rx.services.0).is_none() {
            return Ok(true);
        }
        if self.link.is_none() {
            self.link = Some(LinkWatch::new(&self.node, &self.instance).map_err(ipc)?);
        }
        Ok(self
            .link
            .as_mut()
            .and_then(|l| l.fresh())
            .is_some_and(|s| s.carries(link::PLANT)))
    }

    /// Sends the end-of-run event (plants only).
    pub fn end(&mut self) -> Result<stance_result, stance_result> {
        match &self.measurement {
            Port::Out(tx) => {
                tx.end().map_err(ipc)?;
                Ok(STANCE_OK)
            }
            _ => Err(role_error(self.role, "end a run (a plant does)")),
        }
    }

    /// Whether the end-of-run event has been seen.
    pub fn ended(&self) -> bool {
        self.ended
    }

    /// Whether a dead process is attached to one of the channels.
    pub fn peer_died(&self) -> bool {
        self.measurement.dead_peer() || self.estimate.dead_peer() || self.torque.dead_peer()
    }

    /// Publishers or subscribers on `channel` now (a channel the role has no port on: an
    /// error).
    pub fn count(&self, channel: stance_channel, publishers: bool) -> Result<usize, stance_result> {
        let n = match channel {
            stance_channel::STANCE_MEASUREMENT => self.measurement.count(publishers),
            stance_channel::STANCE_ESTIMATE => self.estimate.count(publishers),
            stance_channel::STANCE_TORQUE => self.torque.count(publishers),
        };
        n.ok_or_else(|| role_error(self.role, &format!("use the {channel:?} channel")))
    }
}
