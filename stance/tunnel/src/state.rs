//! What the tunnel carries, published as [`LinkState`] on `stance/<instance>/link`.

use crate::CARRIED;
use anyhow::{Context, Result};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;
use iceoryx2::service::service_hash::ServiceHash;
use iceoryx2_integrations_zenoh_link_carrier::ZenohCarrier;
use iceoryx2_link::Link;
use iceoryx2_link_backend::service_description::{ServiceDescriptor, ServiceTypes};
use iceoryx2_link_carrier::Carrier;
use iceoryx2_link_tunnel::Tunnel;
use stance_common::clock::monotonic_ns;
use stance_common::wire::link::{self, HEARTBEAT_MS, LinkState};
use stance_common::wire::services::{self, PubSub};
use zenoh::Wait;

/// Reads the far side's offers (a carrier of its own on the tunnel's session: the same
/// Zenoh liveliness tokens the tunnel resolves) and publishes the state.
pub struct Watch {
    session: zenoh::Session,
    offers: ZenohCarrier,
    publisher: Publisher<ipc::Service, LinkState, ()>,
    _service: PubSub<LinkState>,
    names: Vec<String>,
    payloads: Vec<String>,
    hashes: [ServiceHash; 4],
    seq: u64,
    last_publish_ns: u64,
}

impl Watch {
    /// `hashes`: the carried channels' publish-subscribe service hashes, by [`CARRIED`].
    pub fn new(
        session: &zenoh::Session,
        inst: &str,
        hashes: &[ServiceHash; 4],
        payloads: Vec<String>,
        node: &Node<ipc::Service>,
    ) -> Result<Self> {
        let offers = ZenohCarrier::open(session.clone())
            .map_err(|e| anyhow::anyhow!("{e:?}"))
            .context("zenoh carrier (offers)")?;
        let (service, _) = services::open::<LinkState>(node, inst)?;
        let publisher = service
            .publisher_builder()
            .create()
            .map_err(|e| anyhow::anyhow!("{e:?}"))
            .context("publisher on link")?;
        Ok(Self {
            session: session.clone(),
            offers,
            publisher,
            _service: service,
            names: CARRIED
                .iter()
                .map(|c| services::service_name(inst, *c))
                .collect(),
            payloads,
            hashes: *hashes,
            seq: 0,
            last_publish_ns: 0,
        })
    }

    /// The far side's offers' generation: it moves when an offer comes or goes.
    pub fn generation(&self) -> u64 {
        match self.offers.generation() {
            iceoryx2_bb_elementary::generation::Generation::At(g) => g,
            _ => u64::MAX,
        }
    }

    /// Zenoh peers connected.
    pub fn peers(&self) -> u32 {
        self.session.info().peers_zid().wait().count() as u32
    }

    /// The state now, published when it differs from `last` or a heartbeat is due.
    pub fn publish(
        &mut self,
        tunnel: &Link<ipc::Service, Tunnel<ZenohCarrier>>,
        last: Option<&LinkState>,
    ) -> Result<LinkState> {
        let mut s = LinkState {
            pid: std::process::id(),
            peers: self.peers(),
            ..LinkState::default()
        };
        let _ = self.offers.offers(&mut |offer| {
            let (remote, disputed) = classify(&offer.descriptor, &self.names, &self.payloads);
            s.remote |= remote;
            s.disputed |= disputed;
        });
        for (i, h) in self.hashes.iter().enumerate() {
            if tunnel.bridges().contains(h) {
                s.bridged |= link::bit(CARRIED[i]);
            }
        }
        let now = monotonic_ns();
        let due = now.saturating_sub(self.last_publish_ns) >= HEARTBEAT_MS * 1_000_000;
        if due || last.is_none_or(|l| changed(l, &s)) {
            s.seq = self.seq;
            s.t_publish_ns = monotonic_ns();
            self.publisher
                .send_copy(s)
                .map_err(|e| anyhow::anyhow!("{e:?}"))
                .context("publish the link state")?;
            self.seq += 1;
            self.last_publish_ns = now;
        }
        Ok(s)
    }
}

/// The bits an offer of the far side sets: `(remote, disputed)`. A publish-subscribe offer
/// of one of `names` (by [`CARRIED`]) is the far side's channel, disputed when its payload
/// type differs from `payloads` (another protocol version: the tunnel keys a channel by its
/// types, so such samples never cross). Anything else sets nothing.
pub fn classify(offer: &ServiceDescriptor, names: &[String], payloads: &[String]) -> (u32, u32) {
    let ServiceTypes::PublishSubscribe(types) = &offer.types else {
        return (0, 0);
    };
    let Some(i) = names.iter().position(|n| n == offer.name.as_str()) else {
        return (0, 0);
    };
    let bit = link::bit(CARRIED[i]);
    if types.payload.type_name == payloads[i] {
        (bit, 0)
    } else {
        (0, bit)
    }
}

/// Whether what the tunnel carries differs (not the sample number or time).
pub fn changed(a: &LinkState, b: &LinkState) -> bool {
    (a.peers, a.remote, a.bridged, a.disputed) != (b.peers, b.remote, b.bridged, b.disputed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use iceoryx2::service::service_name::ServiceName;
    use iceoryx2_link_backend::service_description::{PublishSubscribeTypes, TypeDescription};

    fn offer(name: &str, payload: &str, hash_of: &PubSub<LinkState>) -> ServiceDescriptor {
        let t = |n: &str, size| TypeDescription {
            variant: iceoryx2::service::static_config::message_type_details::TypeVariant::FixedSize,
            type_name: n.into(),
            size,
            alignment: 8,
        };
        ServiceDescriptor {
            name: ServiceName::new(name).unwrap(),
            hash: *hash_of.service_hash(),
            types: ServiceTypes::PublishSubscribe(PublishSubscribeTypes {
                payload: t(payload, 136),
                user_header: t("()", 0),
            }),
        }
    }

    #[test]
    fn an_offer_of_another_protocol_version_is_disputed_not_remote() {
        let inst = format!("classify{}", std::process::id());
        let node = services::node("tunnel", &inst).unwrap();
        let (ps, _) = services::open::<LinkState>(&node, &inst).unwrap();
        let names: Vec<String> = CARRIED
            .iter()
            .map(|c| services::service_name(&inst, *c))
            .collect();
        let payloads: Vec<String> = ["Measurement", "Estimate", "Torque", "Stats"]
            .iter()
            .map(|n| format!("stance.v3.{n}"))
            .collect();
        let m = link::bit(stance_common::wire::services::Channel::Measurement);
        let same = offer(&names[0], "stance.v3.Measurement", &ps);
        assert_eq!(classify(&same, &names, &payloads), (m, 0));
        let older = offer(&names[0], "stance.v1.Measurement", &ps);
        assert_eq!(classify(&older, &names, &payloads), (0, m));
        let other = offer("stance/elsewhere/measurement", "stance.v3.Measurement", &ps);
        assert_eq!(classify(&other, &names, &payloads), (0, 0));
    }
}
