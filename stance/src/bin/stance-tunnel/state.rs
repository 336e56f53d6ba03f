//! What the tunnel carries, published as [`LinkState`] on `stance/<instance>/link`.

use crate::CARRIED;
use anyhow::{Context, Result};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;
use iceoryx2::service::service_hash::ServiceHash;
use iceoryx2_integrations_zenoh_link_carrier::ZenohCarrier;
use iceoryx2_link::Link;
use iceoryx2_link_backend::service_description::ServiceTypes;
use iceoryx2_link_carrier::Carrier;
use iceoryx2_link_tunnel::Tunnel;
use stance_common::link::{self, HEARTBEAT_MS, LinkState};
use stance_common::messages::monotonic_ns;
use stance_common::services::{self, PubSub};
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
            let ServiceTypes::PublishSubscribe(types) = &offer.descriptor.types else {
                return;
            };
            let Some(i) = self
                .names
                .iter()
                .position(|n| n == offer.descriptor.name.as_str())
            else {
                return;
            };
            let bit = link::bit(CARRIED[i]);
            if types.payload.type_name == self.payloads[i] {
                s.remote |= bit;
            } else {
                s.disputed |= bit;
            }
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

/// Whether what the tunnel carries differs (not the sample number or time).
pub fn changed(a: &LinkState, b: &LinkState) -> bool {
    (a.peers, a.remote, a.bridged, a.disputed) != (b.peers, b.remote, b.bridged, b.disputed)
}
