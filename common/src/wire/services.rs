//! Every service of the loop, declared once: names, payloads, QoS, wake-up events.
//!
//! Names carry the instance, so two loops run side by side: `stance/<instance>/measurement`,
//! `stance/<instance>/estimate`, `stance/<instance>/torque`. Each has an event service of the
//! same name: [`SAMPLE_EVENT`] after every publish, [`DEAD_EVENT`] when a notifier's process
//! died. QoS is latest-value: a small buffer with safe overflow, no history (an onlooker such as
//! the recorder may ask for up to [`MAX_BUFFER`]).

use crate::wire::messages::{Estimate, Measurement, Torque};
use iceoryx2::node::NodeView;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use std::fmt::Debug;

/// Event id sent after each published sample.
pub const SAMPLE_EVENT: EventId = EventId::new(1);
/// Event id the service emits when a notifier's process died.
pub const DEAD_EVENT: EventId = EventId::new(2);
/// Event id a plant sends on its measurement event service when its run has ended (after
/// its last measurement). On one host the launcher sees the plant's publisher go; across a
/// tunnel the tunnel's own publisher stays, so this event is how the far side learns the end.
pub const END_EVENT: EventId = EventId::new(3);

/// The environment variable naming the iceoryx2 domain stance's processes join: unset, the
/// machine's default domain (iceoryx2's config file as it finds it, or its defaults); set to
/// `NAME`, the service and node files get the prefix `iox2_NAME_`, a system of its own that
/// shares nothing with the default one. Two "hosts" on one machine (docs/cross-host.md).
pub const DOMAIN_ENV: &str = "STANCE_DOMAIN";

/// The iceoryx2 configuration of this process's domain ([`DOMAIN_ENV`]), read once.
pub fn config() -> &'static Config {
    static CONFIG: std::sync::OnceLock<Config> = std::sync::OnceLock::new();
    CONFIG.get_or_init(|| {
        // iceoryx2 logs at info level by default and warns that no config file was loaded
        // (its defaults are what stance wants); keep errors.
        set_log_level(LogLevel::Error);
        let mut config = Config::global_config().clone();
        if let Ok(Some(domain)) = domain() {
            config.global.prefix = format!("iox2_{domain}_")
                .as_str()
                .try_into()
                .unwrap_or(config.global.prefix);
        }
        config
    })
}

/// The domain named by [`DOMAIN_ENV`] (`None` when unset), or why its value cannot name one
/// (it becomes part of file names: letters, digits, `_`, `-`, at most 32). Checked by every
/// command at start-up, so a bad value is an error, never a silent fall-back to the default
/// domain.
pub fn domain() -> Result<Option<String>, String> {
    let Ok(d) = std::env::var(DOMAIN_ENV) else {
        return Ok(None);
    };
    let ok = !d.is_empty()
        && d.len() <= 32
        && d.chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-');
    if ok {
        Ok(Some(d))
    } else {
        Err(format!(
            "{DOMAIN_ENV}={d:?}: expected 1 to 32 letters, digits, `_` or `-` (it names the iceoryx2 domain's files)"
        ))
    }
}
/// The loop's subscriber buffer (samples); safe overflow drops the oldest.
pub const BUFFER: usize = 4;
/// The largest buffer a subscriber may ask for (the service's setting): room for an onlooker
/// that may fall behind for a moment (`stance record`), the loop's own subscribers asking
/// for [`BUFFER`].
pub const MAX_BUFFER: usize = 64;
/// Publishers per service (1 in normal use; room for a replacement after a crash).
pub const MAX_PUBLISHERS: usize = 2;
/// Subscribers per service (plant, estimator, recorder, a probe).
pub const MAX_SUBSCRIBERS: usize = 4;
/// Nodes per service.
pub const MAX_NODES: usize = 8;

/// The loop's three channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// Plant → estimator.
    Measurement,
    /// Estimator → controller.
    Estimate,
    /// Controller → plant and estimator.
    Torque,
    /// Every loop process → monitors (`stance top`, `stance record`): [`crate::wire::stats::Stats`].
    Stats,
    /// A tunnel → the processes on its side: [`crate::wire::link::LinkState`] (never carried).
    Link,
}

impl Channel {
    /// The channel's last name component.
    pub fn as_str(self) -> &'static str {
        match self {
            Channel::Measurement => "measurement",
            Channel::Estimate => "estimate",
            Channel::Torque => "torque",
            Channel::Stats => "stats",
            Channel::Link => "link",
        }
    }
}

/// `stance/<instance>/<channel>`.
pub fn service_name(instance: &str, channel: Channel) -> String {
    format!("stance/{instance}/{}", channel.as_str())
}

pub use super::role::{may_publish, publishing_role};

/// The node names of the publishers on a channel now (for the launcher's messages).
pub fn publisher_nodes<T: ChannelPayload>(ps: &PubSub<T>) -> Vec<String> {
    use iceoryx2::prelude::PortFactory;
    let mut ids = Vec::new();
    ps.dynamic_config().list_publishers(|d| {
        ids.push(d.node_id);
        CallbackProgression::Continue
    });
    let mut names = Vec::new();
    let _ = ps.nodes(|state| {
        if let NodeState::Alive(view) = &state
            && ids.contains(view.id())
        {
            names.push(
                view.details()
                    .as_ref()
                    .map_or(String::new(), |d| d.name().to_string()),
            );
        }
        CallbackProgression::Continue
    });
    names
}

/// Payload type of each channel.
pub trait ChannelPayload: Debug + Copy + ZeroCopySend + 'static {
    /// The channel it travels on.
    const CHANNEL: Channel;
    /// Publishers the service admits.
    const MAX_PUBLISHERS: usize = MAX_PUBLISHERS;
    /// Nodes the service admits.
    const MAX_NODES: usize = MAX_NODES;
    /// The payload's iceoryx2 type name (`stance.v3.Measurement`, ...): what another
    /// language's program must declare, and what errors name.
    fn wire_name() -> &'static str {
        // SAFETY: reading the name `#[type_name]` declared; no layout claim is made.
        unsafe { <Self as ZeroCopySend>::type_name() }
    }
}
impl ChannelPayload for Measurement {
    const CHANNEL: Channel = Channel::Measurement;
}
impl ChannelPayload for Estimate {
    const CHANNEL: Channel = Channel::Estimate;
}
impl ChannelPayload for Torque {
    const CHANNEL: Channel = Channel::Torque;
}
/// The stats service: one publisher per loop process, and room for restarts.
impl ChannelPayload for crate::wire::stats::Stats {
    const CHANNEL: Channel = Channel::Stats;
    const MAX_PUBLISHERS: usize = 8;
    const MAX_NODES: usize = 16;
}

/// Any iceoryx2 failure, with what was being done.
#[derive(Debug, thiserror::Error)]
#[error("{what}: {detail}")]
pub struct IpcError {
    /// What was being done.
    pub what: String,
    /// iceoryx2's account.
    pub detail: String,
}

fn err(what: impl Into<String>, e: impl Debug) -> IpcError {
    IpcError {
        what: what.into(),
        detail: format!("{e:?}"),
    }
}

/// A node named `stance-<role>-<instance>`, with iceoryx2's own signal handling off (each
/// process handles SIGINT / SIGTERM itself).
pub fn node(role: &str, instance: &str) -> Result<Node<ipc::Service>, IpcError> {
    // iceoryx2 logs at info level by default and warns that no config file was loaded (defaults are what stance wants); keep errors.
    set_log_level(LogLevel::Error);
    let name = format!("stance-{role}-{instance}");
    let name: NodeName = name
        .as_str()
        .try_into()
        .map_err(|e| err(format!("node name {name}"), e))?;
    // iceoryx2 cleans up every dead node whenever a node is created or dropped or a service
    // is opened. stance does it explicitly instead, per instance, at the start of a run
    // ([`cleanup_dead_nodes_of`]), so that it can say what it removed and loops side by side
    // never clean up after each other.
    let mut config = config().clone();
    config.global.node.cleanup_dead_nodes_on_creation = false;
    config.global.node.cleanup_dead_nodes_on_destruction = false;
    config.global.service.cleanup_dead_nodes_on_open = false;
    NodeBuilder::new()
        .name(&name)
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| err("create iceoryx2 node", e))
}

/// Onlookers' node roles (`stance-<role>-<instance>`): they subscribe to a loop but are not
/// part of it, so they never make an instance look in use. The tunnel (`stance tunnel`) is
/// among them: it is started before the loop it carries, on both hosts.
pub const ONLOOKERS: [&str; 4] = ["record", "monitor", "replay", "tunnel"];

/// Live stance nodes of `instance` (other than this process and onlookers): `(role, pid)`.
pub fn live_nodes_of(instance: &str) -> Vec<(String, u32)> {
    let mut found = Vec::new();
    let me = std::process::id();
    let suffix = format!("-{instance}");
    let _ = Node::<ipc::Service>::list(config(), |state| {
        if let NodeState::Alive(view) = state
            && let Some(d) = view.details()
        {
            let name = d.name().to_string();
            let pid = d.process_id().value() as u32;
            if pid != me
                && let Some(role) = name
                    .strip_prefix("stance-")
                    .and_then(|r| r.strip_suffix(suffix.as_str()))
                && !role.contains('-')
                && !ONLOOKERS.contains(&role)
            {
                found.push((role.to_string(), pid));
            }
        }
        CallbackProgression::Continue
    });
    found
}

/// Removes the resources of every dead iceoryx2 node on this machine (any instance, any
/// program); returns (cleaned, failed). `stance cleanup` runs it.
pub fn cleanup_all_dead_nodes(node: &Node<ipc::Service>) -> (u64, u64) {
    let s = node.try_cleanup_dead_nodes();
    (s.cleanups, s.failed_cleanups)
}

/// Removes the resources of the dead stance nodes of `instance` (a loop whose processes were
/// killed); returns (cleaned, failed). Other instances' dead nodes are left to their own next
/// run, so loops side by side never clean up each other.
pub fn cleanup_dead_nodes_of(instance: &str) -> (u64, u64) {
    let suffix = format!("-{instance}");
    let mut dead = Vec::new();
    let _ = Node::<ipc::Service>::list(config(), |state| {
        if let NodeState::Dead(view) = state {
            let mine = view.details().as_ref().is_some_and(|d| {
                let name = d.name().to_string();
                name.starts_with("stance-") && name.ends_with(suffix.as_str())
            });
            if mine {
                dead.push(view);
            }
        }
        CallbackProgression::Continue
    });
    let (mut cleaned, mut failed) = (0, 0);
    for view in dead {
        match view.try_remove_stale_resources() {
            Ok(()) => cleaned += 1,
            Err(_) => failed += 1,
        }
    }
    (cleaned, failed)
}

/// An iceoryx2 node of the loop.
pub type NodeHandle = Node<ipc::Service>;

/// A process attached to a channel, as iceoryx2's node registry sees it.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Peer {
    /// The node's name (what the program chose; may be empty).
    pub name: String,
    /// Its process.
    pub pid: u32,
}

/// The channel of `T` on `instance` as the launcher watches it: how many publishers it has,
/// and which of the processes attached to it are dead, other than those in `ours` (the
/// launcher's own children, which it reaps itself). iceoryx2 tells a node dead as soon as its
/// process is gone (the node's monitor lock is released), so a SIGKILLed program shows here
/// at the next look. The dead peers' stale resources are removed, so the next run is clean.
pub fn watch_channel<T: ChannelPayload>(ps: &PubSub<T>, ours: &[u32]) -> (usize, Vec<Peer>) {
    use iceoryx2::prelude::PortFactory;
    let dead = dead_peers(ps, ours);
    if !dead.is_empty() {
        let _ = ps.try_cleanup_dead_nodes();
    }
    (ps.dynamic_config().number_of_publishers(), dead)
}

/// The dead nodes attached to a channel, other than those in `ours`, by iceoryx2's node
/// registry (the state of each node's process).
pub fn dead_peers<T: ChannelPayload>(ps: &PubSub<T>, ours: &[u32]) -> Vec<Peer> {
    let mut dead = Vec::new();
    visit_dead(ps, |pid, name| {
        if !ours.contains(&pid) {
            dead.push(Peer {
                name: name.to_string(),
                pid,
            });
        }
        true
    });
    dead
}

/// Whether a dead node is attached to the channel: what a dead-notifier event claims,
/// checked (any process can send that event). Allocation-free, for the loop threads.
pub fn has_dead_peer<T: ChannelPayload>(ps: &PubSub<T>) -> bool {
    let mut any = false;
    visit_dead(ps, |_, _| {
        any = true;
        false
    });
    any
}

/// Calls `f(pid, name)` for each dead node attached to `ps` while it returns `true`.
fn visit_dead<T: ChannelPayload>(ps: &PubSub<T>, mut f: impl FnMut(u32, &str) -> bool) {
    use iceoryx2::prelude::PortFactory;
    let _ = ps.nodes(|state| {
        if let NodeState::Dead(view) = &state
            && let Some(d) = view.details()
            && !f(d.process_id().value() as u32, d.name().as_str())
        {
            return CallbackProgression::Stop;
        }
        CallbackProgression::Continue
    });
}

/// The process id of a live tunnel (`stance tunnel`, node `stance-tunnel-<instance>`)
/// attached to the channel, if one is: its ports stand for the processes on another host.
pub fn tunnel_on<T: ChannelPayload>(ps: &PubSub<T>) -> Option<u32> {
    use iceoryx2::prelude::PortFactory;
    let mut found = None;
    let _ = ps.nodes(|state| {
        if let NodeState::Alive(view) = &state
            && let Some(d) = view.details()
            && d.name().as_str().starts_with("stance-tunnel-")
        {
            found = Some(d.process_id().value() as u32);
            return CallbackProgression::Stop;
        }
        CallbackProgression::Continue
    });
    found
}

/// The publish-subscribe service of `T` for `instance`.
pub type PubSub<T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;
/// The event service paired with a channel.
pub type Event = iceoryx2::service::port_factory::event::PortFactory<ipc::Service>;

/// Opens (or creates) the channel of `T` and its event service.
pub fn open<T: ChannelPayload>(
    node: &Node<ipc::Service>,
    instance: &str,
) -> Result<(PubSub<T>, Event), IpcError> {
    let name = service_name(instance, T::CHANNEL);
    let sname: ServiceName = name
        .as_str()
        .try_into()
        .map_err(|e| err(format!("service name {name}"), e))?;
    let ps = node
        .service_builder(&sname)
        .publish_subscribe::<T>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(MAX_BUFFER)
        .history_size(0)
        .max_publishers(T::MAX_PUBLISHERS)
        .max_subscribers(MAX_SUBSCRIBERS)
        .max_nodes(T::MAX_NODES)
        .open_or_create()
        .map_err(|e| {
            err(
                format!(
                    "open service {name} (payload {}, {} bytes, alignment {})",
                    T::wire_name(),
                    std::mem::size_of::<T>(),
                    std::mem::align_of::<T>()
                ),
                e,
            )
        })?;
    let ev = node
        .service_builder(&sname)
        .event()
        .notifier_dead_event(DEAD_EVENT)
        .max_notifiers(T::MAX_PUBLISHERS + 2)
        .max_listeners(MAX_SUBSCRIBERS)
        .max_nodes(T::MAX_NODES)
        .open_or_create()
        .map_err(|e| err(format!("open event service {name}"), e))?;
    Ok((ps, ev))
}

/// A publisher with its notifier.
pub struct Sender<T: ChannelPayload> {
    /// The publisher.
    pub publisher: Publisher<ipc::Service, T, ()>,
    /// The notifier.
    pub notifier: Notifier<ipc::Service>,
    /// Keeps the services open.
    pub services: (PubSub<T>, Event),
}

impl<T: ChannelPayload> Sender<T> {
    /// Opens the channel and creates the ports.
    pub fn new(node: &Node<ipc::Service>, instance: &str) -> Result<Self, IpcError> {
        let services = open::<T>(node, instance)?;
        let publisher = services
            .0
            .publisher_builder()
            .create()
            .map_err(|e| err(format!("publisher on {}", T::CHANNEL.as_str()), e))?;
        let notifier = services
            .1
            .notifier_builder()
            .create()
            .map_err(|e| err(format!("notifier on {}", T::CHANNEL.as_str()), e))?;
        Ok(Sender {
            publisher,
            notifier,
            services,
        })
    }
    /// Publishes a copy of `value` and wakes the listeners.
    pub fn send(&self, value: T) -> Result<(), IpcError> {
        self.publisher
            .send_copy(value)
            .map_err(|e| err(format!("send on {}", T::CHANNEL.as_str()), e))?;
        self.notifier
            .notify_with_custom_event_id(SAMPLE_EVENT)
            .map_err(|e| err(format!("notify on {}", T::CHANNEL.as_str()), e))?;
        Ok(())
    }
    /// Number of subscribers connected.
    pub fn subscribers(&self) -> usize {
        self.services.0.dynamic_config().number_of_subscribers()
    }
    /// Tells the listeners the run has ended ([`END_EVENT`]), after the last sample.
    pub fn end(&self) -> Result<(), IpcError> {
        self.notifier
            .notify_with_custom_event_id(END_EVENT)
            .map(|_| ())
            .map_err(|e| err(format!("notify the end on {}", T::CHANNEL.as_str()), e))
    }
}

/// A subscriber with its listener, bound to one publisher: the loop's peer.
///
/// iceoryx2 lets more than one publisher onto a service (two here, so a restarted process
/// can take over before the dead one's port is cleaned up). A receiver takes samples from one
/// of them only, and only from a peer: a publisher whose node is named for the channel's
/// publishing role on this instance ([`may_publish`]: `stance-plant-lab`, `peer-plant-lab`,
/// `python-plant-lab`, or the instance's tunnel or replay). It binds to the first peer whose
/// sample it takes; samples of any other publisher, a peer or not, are dropped and counted
/// ([`Receiver::foreign`]) while the bound one is on the service; when it has gone (its
/// process ended or died and was cleaned up) the receiver binds to the next peer it hears
/// from. A publisher that is no peer is refused even when it comes first. So a second program
/// on the instance can never wedge or poison a channel, whatever it sends and whenever it
/// starts. (The name is looked up once per publisher, at its first sample.)
pub struct Receiver<T: ChannelPayload> {
    /// The subscriber.
    pub subscriber: Subscriber<ipc::Service, T, ()>,
    /// The listener.
    pub listener: Listener<ipc::Service>,
    /// Keeps the services open.
    pub services: (PubSub<T>, Event),
    bound: std::cell::Cell<Option<iceoryx2::identifiers::UniquePublisherId>>,
    foreign: std::cell::Cell<u64>,
    /// The instance, for [`may_publish`].
    instance: String,
    /// Publishers found not to be peers (their node's name), so each is looked up once.
    refused: std::cell::Cell<[Option<iceoryx2::identifiers::UniquePublisherId>; 4]>,
}

/// What a wait saw.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Woken {
    /// Sample events.
    pub samples: u64,
    /// A publisher's process died (a claim: see [`has_dead_peer`]).
    pub peer_died: bool,
    /// A plant's end of run ([`END_EVENT`]) came.
    pub ended: bool,
    /// A signal ended the wait early.
    pub interrupted: bool,
}

impl<T: ChannelPayload> Receiver<T> {
    /// Opens the channel and creates the ports.
    pub fn new(node: &Node<ipc::Service>, instance: &str) -> Result<Self, IpcError> {
        let services = open::<T>(node, instance)?;
        let subscriber = services
            .0
            .subscriber_builder()
            .buffer_size(BUFFER)
            .create()
            .map_err(|e| err(format!("subscriber on {}", T::CHANNEL.as_str()), e))?;
        let listener = services
            .1
            .listener_builder()
            .create()
            .map_err(|e| err(format!("listener on {}", T::CHANNEL.as_str()), e))?;
        Ok(Receiver {
            subscriber,
            listener,
            services,
            bound: std::cell::Cell::new(None),
            foreign: std::cell::Cell::new(0),
            instance: instance.to_string(),
            refused: std::cell::Cell::new([None; 4]),
        })
    }
    /// Blocks (no busy wait) until an event or `timeout`, and never longer than `timeout`
    /// beyond a timer's usual slack: `ppoll(2)` on the listener's socket with a nanosecond
    /// timeout (an hrtimer), then the events taken without blocking. (The listener's own timed
    /// wait returned 5-7 ms late on this kernel, HZ = 250, which cost the plant its clock
    /// whenever torques stopped coming.) A signal (SIGTERM from the launcher) ends the wait
    /// early with no events: the caller checks its stop flag next.
    pub fn wait(&self, timeout: std::time::Duration) -> Result<Woken, IpcError> {
        // SAFETY: the descriptor stays valid for the listener's lifetime; it is only polled.
        let fd = unsafe { self.listener.file_descriptor().native_handle() };
        let mut pfd = libc::pollfd {
            fd,
            events: libc::POLLIN,
            revents: 0,
        };
        let ts = libc::timespec {
            tv_sec: timeout.as_secs() as libc::time_t,
            tv_nsec: timeout.subsec_nanos() as libc::c_long,
        };
        // SAFETY: one valid pollfd, a valid timespec, no signal mask change.
        let r = unsafe { libc::ppoll(&mut pfd, 1, &ts, std::ptr::null()) };
        let mut w = Woken::default();
        if r < 0 {
            w.interrupted = true;
            return Ok(w);
        }
        // A timeout still drains: iceoryx2 0.10's listener can be left "notified" with no
        // byte in its socket (a notification landing while it was being drained), and then
        // no later notification writes one either, so without a drain every later wait would
        // time out. Sample events found so are not counted: the caller counts the samples
        // taken after such a wait as late wake-ups, as any found after an empty wait.
        let timed_out = r == 0;
        self.listener
            .try_wait(|a| {
                if a.id == DEAD_EVENT {
                    w.peer_died = true;
                } else if a.id == END_EVENT {
                    w.ended = true;
                } else if !timed_out {
                    w.samples += a.count;
                }
            })
            .map_err(|e| err(format!("wait on {}", T::CHANNEL.as_str()), e))?;
        Ok(w)
    }

    /// Takes the next buffered sample of the bound publisher, if any (others are dropped and
    /// counted; see [`Receiver`]).
    pub fn take(&self) -> Result<Option<T>, IpcError> {
        loop {
            let Some(s) = self
                .subscriber
                .receive()
                .map_err(|e| err(format!("receive on {}", T::CHANNEL.as_str()), e))?
            else {
                return Ok(None);
            };
            let from = s.header().publisher_id();
            match self.bound.get() {
                Some(b) if b == from => return Ok(Some(*s.payload())),
                Some(b) if self.has_publisher(b) => {
                    self.foreign.set(self.foreign.get() + 1);
                }
                _ if self.is_peer(from) => {
                    self.bound.set(Some(from));
                    return Ok(Some(*s.payload()));
                }
                _ => self.foreign.set(self.foreign.get() + 1),
            }
        }
    }

    /// Samples dropped because another publisher than the bound one sent them.
    pub fn foreign(&self) -> u64 {
        self.foreign.get()
    }

    /// Whether the publisher `id` is the loop's peer on this channel, by its node's name
    /// ([`may_publish`]). Looked up in iceoryx2's node registry once per publisher: a refused
    /// one is remembered (the last four), a bound one is not looked up again.
    fn is_peer(&self, id: iceoryx2::identifiers::UniquePublisherId) -> bool {
        use iceoryx2::prelude::PortFactory;
        let mut refused = self.refused.get();
        if refused.contains(&Some(id)) {
            return false;
        }
        let mut node = None;
        self.services.0.dynamic_config().list_publishers(|d| {
            if d.publisher_id == id {
                node = Some(d.node_id);
                CallbackProgression::Stop
            } else {
                CallbackProgression::Continue
            }
        });
        // `None` while the node cannot be read (not remembered: looked up again next time).
        let mut verdict = None;
        if let Some(node) = node {
            let _ = self.services.0.nodes(|state| {
                if let NodeState::Alive(view) = &state
                    && *view.id() == node
                {
                    verdict = view
                        .details()
                        .as_ref()
                        .map(|d| may_publish(d.name().as_str(), T::CHANNEL, &self.instance));
                    return CallbackProgression::Stop;
                }
                CallbackProgression::Continue
            });
        }
        if verdict == Some(false) {
            refused.rotate_right(1);
            refused[0] = Some(id);
            self.refused.set(refused);
        }
        verdict == Some(true)
    }

    fn has_publisher(&self, id: iceoryx2::identifiers::UniquePublisherId) -> bool {
        let mut found = false;
        self.services.0.dynamic_config().list_publishers(|d| {
            if d.publisher_id == id {
                found = true;
                CallbackProgression::Stop
            } else {
                CallbackProgression::Continue
            }
        });
        found
    }
    /// Number of publishers connected.
    pub fn publishers(&self) -> usize {
        self.services.0.dynamic_config().number_of_publishers()
    }
}
