//! The instance's channels as the tunnel holds them on its side.

use crate::CARRIED;
use anyhow::{Context, Result};
use iceoryx2::identifiers::UniqueNodeId;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::service_hash::ServiceHash;
use stance_common::wire::messages::{Estimate, Measurement, Torque};
use stance_common::wire::services::{self, Channel, ChannelPayload, Event, PubSub, SAMPLE_EVENT};
use stance_common::wire::stats::Stats;
use std::hash::{DefaultHasher, Hash, Hasher};

/// One channel's services (created here with the loop's own settings, so that the tunnel's
/// mirrors open what the loop's processes open, in whichever order they come) and, when it
/// is carried, the tunnel's ports on it.
trait Ports {
    fn hash(&self) -> ServiceHash;
    fn payload(&self) -> String;
    fn fingerprint(&self, h: &mut DefaultHasher);
    fn listener(&self) -> Option<&Listener<ipc::Service>>;
    fn announce_arrivals(&self, own: &UniqueNodeId);
}

struct ChannelPorts<T: ChannelPayload> {
    ps: PubSub<T>,
    ev: Event,
    carried: Option<Carried<T>>,
}

/// What the tunnel holds on a carried channel, beside its bridge.
struct Carried<T: ChannelPayload> {
    /// Wakes the tunnel when a process here publishes (the loop's own "a sample" event).
    listener: Listener<ipc::Service>,
    /// Sees the samples the bridge brings in from the other side...
    subscriber: Subscriber<ipc::Service, T, ()>,
    /// ...and says so to the processes here, after the sample is in their buffers.
    notifier: Notifier<ipc::Service>,
}

impl<T: ChannelPayload> ChannelPorts<T> {
    fn open(node: &Node<ipc::Service>, inst: &str, carried: bool) -> Result<Self> {
        let (ps, ev) = services::open::<T>(node, inst)?;
        let what = |port: &str| format!("{port} on {}", T::CHANNEL.as_str());
        let carried = if carried {
            Some(Carried {
                listener: ev
                    .listener_builder()
                    .create()
                    .map_err(|e| anyhow::anyhow!("{e:?}"))
                    .with_context(|| what("listener"))?,
                subscriber: ps
                    .subscriber_builder()
                    .buffer_size(services::MAX_BUFFER)
                    .create()
                    .map_err(|e| anyhow::anyhow!("{e:?}"))
                    .with_context(|| what("subscriber"))?,
                notifier: ev
                    .notifier_builder()
                    .create()
                    .map_err(|e| anyhow::anyhow!("{e:?}"))
                    .with_context(|| what("notifier"))?,
            })
        } else {
            None
        };
        Ok(Self { ps, ev, carried })
    }
}

impl<T: ChannelPayload> Ports for ChannelPorts<T> {
    fn hash(&self) -> ServiceHash {
        *self.ps.service_hash()
    }

    fn payload(&self) -> String {
        let details = self.ps.static_config().message_type_details();
        details.payload.type_name().to_string()
    }

    fn fingerprint(&self, h: &mut DefaultHasher) {
        let (p, e) = (self.ps.dynamic_config(), self.ev.dynamic_config());
        p.list_publishers(|d| {
            d.publisher_id.hash(h);
            CallbackProgression::Continue
        });
        p.list_subscribers(|d| {
            d.subscriber_id.hash(h);
            CallbackProgression::Continue
        });
        e.list_listeners(|d| {
            d.listener_id.hash(h);
            CallbackProgression::Continue
        });
        e.list_notifiers(|d| {
            d.notifier_id.hash(h);
            CallbackProgression::Continue
        });
    }

    fn listener(&self) -> Option<&Listener<ipc::Service>> {
        self.carried.as_ref().map(|c| &c.listener)
    }

    /// The bridge carries the "a sample" events too, but not in order with the samples: a
    /// round of the tunnel on the sending side takes samples first, then events, so a sample
    /// published while the round is past its samples leaves after its own event (seen here on
    /// about half the torques: the plant woke, found nothing, and slept until its deadline).
    /// So the receiving side says it again once the sample is here.
    fn announce_arrivals(&self, own: &UniqueNodeId) {
        let Some(c) = &self.carried else {
            return;
        };
        let mut arrived = false;
        while let Ok(Some(s)) = c.subscriber.receive() {
            let from = s.header().publisher_id();
            self.ps.dynamic_config().list_publishers(|d| {
                if d.publisher_id == from {
                    arrived |= d.node_id == *own;
                    CallbackProgression::Stop
                } else {
                    CallbackProgression::Continue
                }
            });
        }
        if arrived {
            let _ = c.notifier.notify_with_custom_event_id(SAMPLE_EVENT);
        }
    }
}

/// Every channel of the instance ([`CARRIED`]), the carried ones with the tunnel's ports.
pub struct Channels {
    all: Vec<Box<dyn Ports>>,
}

impl Channels {
    /// Opens the instance's channels; `carried` are those that cross.
    pub fn open(node: &Node<ipc::Service>, inst: &str, carried: &[Channel]) -> Result<Self> {
        let c = |ch: Channel| carried.contains(&ch);
        let all: Vec<Box<dyn Ports>> = vec![
            Box::new(ChannelPorts::<Measurement>::open(
                node,
                inst,
                c(Channel::Measurement),
            )?),
            Box::new(ChannelPorts::<Estimate>::open(
                node,
                inst,
                c(Channel::Estimate),
            )?),
            Box::new(ChannelPorts::<Torque>::open(
                node,
                inst,
                c(Channel::Torque),
            )?),
            Box::new(ChannelPorts::<Stats>::open(node, inst, c(Channel::Stats))?),
        ];
        debug_assert_eq!(all.len(), CARRIED.len());
        Ok(Self { all })
    }

    /// The publish-subscribe services' hashes, by [`CARRIED`].
    pub fn hashes(&self) -> [ServiceHash; 4] {
        std::array::from_fn(|i| self.all[i].hash())
    }

    /// The payload type names (`stance.v3.Measurement`, ...), by [`CARRIED`].
    pub fn payloads(&self) -> Vec<String> {
        self.all.iter().map(|p| p.payload()).collect()
    }

    /// The listeners on the carried channels' events.
    pub fn listeners(&self) -> impl Iterator<Item = &Listener<ipc::Service>> {
        self.all.iter().filter_map(|p| p.listener())
    }

    /// Tells the processes here of the samples the bridges brought in since the last call.
    pub fn announce_arrivals(&self, own: &UniqueNodeId) {
        for p in &self.all {
            p.announce_arrivals(own);
        }
    }

    /// A hash of every port on the instance's services: it changes when a process comes or
    /// goes on this side (what the tunnel's discovery of local services looks for).
    pub fn fingerprint(&self) -> u64 {
        let mut h = DefaultHasher::new();
        for p in &self.all {
            p.fingerprint(&mut h);
        }
        h.finish()
    }
}
