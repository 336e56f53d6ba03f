//! `stance-tunnel` (run by `stance tunnel`): one side of a loop split across two hosts.
//!
//! It is iceoryx2's own tunnel (`iceoryx2-link` with `iceoryx2-link-tunnel` over the Zenoh
//! carrier, the crates behind `iox2 link tunnel zenoh`), run the way a control loop needs it:
//!
//! - **woken by the loop's events**: a listener on each of the instance's channels, so a
//!   sample leaves this host as soon as it is published, and by the carrier when a frame
//!   arrives from the other side. Upstream's command runs a whole discovery round (a listing
//!   of every local service) before each propagation; here discovery runs on its own period
//!   (`--discovery-ms`) and a wake-up only propagates. With discovery on every wake-up the
//!   measurement and torque hops cost ~4 ms each at 50 Hz (docs/cross-host.md).
//! - **only this instance**: `stance/<instance>/{measurement,estimate,torque,stats}`; the
//!   services are created here with the loop's own settings before the tunnel starts, so its
//!   mirrors always open what the loop processes open.
//! - **says what it carries**: `stance/<instance>/link` ([`stance_common::wire::link::LinkState`],
//!   never carried across): the far side's offers, what is bridged, refused payload types.
//!   The plant waits on it before starting its clock; both sides record link outages.

mod channels;
mod state;

use channels::Channels;

use anyhow::{Context, Result, bail};
use clap::Parser;
use iceoryx2::prelude::*;
use iceoryx2_integrations_zenoh_link_carrier::ZenohCarrier;
use iceoryx2_link::Link;
use iceoryx2_link_tunnel::Tunnel;
use stance_common::signals;
use stance_common::wire::link::LinkState;
use stance_common::wire::services::{self, Channel};
use std::time::{Duration, Instant};

/// One side of a loop split across hosts (see docs/cross-host.md).
#[derive(Parser, Debug)]
#[command(name = "stance tunnel", bin_name = "stance tunnel", version)]
struct Cli {
    /// The loop's instance: its channels `stance/<instance>/*` are carried, nothing else.
    #[arg(long)]
    instance: String,
    /// Listen for the other side on this Zenoh endpoint (e.g. `tcp/0.0.0.0:7447`); repeatable.
    #[arg(long, value_name = "ENDPOINT")]
    listen: Vec<String>,
    /// Connect to the other side's endpoint (e.g. `tcp/192.168.1.20:7447`); repeatable.
    #[arg(long, value_name = "ENDPOINT")]
    connect: Vec<String>,
    /// A Zenoh configuration file instead (JSON5; `--listen` / `--connect` are added to it).
    #[arg(long, value_name = "FILE")]
    zenoh_config: Option<std::path::PathBuf>,
    /// How often the tunnel looks whether a process came or went, on either side (ms); a
    /// discovery round runs only when one did.
    #[arg(long, default_value_t = 50)]
    discovery_ms: u64,
    /// The channels that cross: the default suits a plant on one host and the estimator and
    /// controller on the other (`estimate` stays on its host). Add `estimate` for a split
    /// between estimator and controller.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "measurement,torque,stats"
    )]
    carry: Vec<Carried>,
    /// Print how long each discovery round took (a round stops propagation meanwhile).
    #[arg(long)]
    show_discovery: bool,
    /// Zenoh's low-latency transport (no priorities, no fragmentation of large samples).
    #[arg(long, default_value_t = true, action = clap::ArgAction::Set)]
    lowlatency: bool,
}

/// A channel a tunnel can carry.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum Carried {
    Measurement,
    Estimate,
    Torque,
    Stats,
}

impl Carried {
    fn channel(self) -> Channel {
        match self {
            Carried::Measurement => Channel::Measurement,
            Carried::Estimate => Channel::Estimate,
            Carried::Torque => Channel::Torque,
            Carried::Stats => Channel::Stats,
        }
    }
}

fn main() {
    if let Err(e) = run(Cli::parse()) {
        eprintln!("stance tunnel: {e:#}");
        std::process::exit(1);
    }
}

/// What the command line must say before anything is opened.
fn validate(cli: &Cli) -> Result<()> {
    if cli.listen.is_empty() && cli.connect.is_empty() && cli.zenoh_config.is_none() {
        bail!(
            "give the other side's endpoint: --listen tcp/0.0.0.0:7447 on one host, --connect tcp/<that host>:7447 on the other (or --zenoh-config FILE)"
        );
    }
    if cli.discovery_ms == 0 || cli.discovery_ms > 10_000 {
        bail!(
            "--discovery-ms {}: expected 1 to 10000 ms",
            cli.discovery_ms
        );
    }
    Ok(())
}

/// The line a started tunnel prints: the instance, what it carries, its Zenoh peer.
fn banner(cli: &Cli, zid: impl std::fmt::Display, cleaned: u64) {
    eprintln!(
        "stance tunnel: instance `{}`{}, carrying {}, zenoh peer {zid} (listen {:?}, connect {:?}){}",
        cli.instance,
        services::domain()
            .ok()
            .flatten()
            .map_or(String::new(), |d| format!(" (domain {d})")),
        LinkState::names(
            cli.carry
                .iter()
                .fold(0, |m, c| m | stance_common::wire::link::bit(c.channel()))
        ),
        cli.listen,
        cli.connect,
        if cleaned > 0 {
            format!("; {cleaned} dead node(s) of the instance cleaned up")
        } else {
            String::new()
        }
    );
}

/// When a discovery round runs: a port came or went on either side since the last one (what
/// `seen` fingerprints), or [`FULL_DISCOVERY`] passed.
struct Discovery {
    period: Duration,
    next_check: Instant,
    next_full: Instant,
    seen: Option<(u64, u64, u32)>,
}

impl Discovery {
    fn new(period: Duration) -> Self {
        Discovery {
            period,
            next_check: Instant::now(),
            next_full: Instant::now(),
            seen: None,
        }
    }

    /// Whether a period has passed since the last look.
    fn look_due(&mut self) -> bool {
        let due = Instant::now() >= self.next_check;
        if due {
            self.next_check = Instant::now() + self.period;
        }
        due
    }

    /// Whether this look, finding `now_seen`, runs a round.
    fn round_due(&mut self, now_seen: (u64, u64, u32)) -> bool {
        let due = self.seen != Some(now_seen) || Instant::now() >= self.next_full;
        if due {
            self.next_full = Instant::now() + FULL_DISCOVERY;
        }
        due
    }

    /// A discovery round when this look, finding `now_seen`, calls for one. Seen is what the
    /// round started from, not what it left: a round's own changes (the bridges' ports it
    /// opened or closed) and a port that came or went while it listed then differ on the next
    /// look, which runs another round, until one changes nothing. (Taking the fingerprint after
    /// the round swallowed both: a far side whose estimator left during the round still offered
    /// its measurement mirror until the 5-s safety net, after a plant's 8-s run had ended; seen
    /// once in a cold CI run of tests/integration's cross_host.)
    fn round(
        &mut self,
        now_seen: (u64, u64, u32),
        link: &mut Link<ipc::Service, Tunnel<ZenohCarrier>>,
        show: bool,
    ) {
        if !self.round_due(now_seen) {
            return;
        }
        let t0 = Instant::now();
        if let Err(e) = link.discover() {
            eprintln!("stance tunnel: discovery: {e}");
        }
        if show {
            eprintln!(
                "stance tunnel: discovery took {} us",
                t0.elapsed().as_micros()
            );
        }
        self.seen = Some(now_seen);
    }
}

fn run(cli: Cli) -> Result<()> {
    validate(&cli)?;
    services::domain().map_err(anyhow::Error::msg)?;
    signals::install();
    let inst = cli.instance.as_str();
    // A tunnel restarted after a crash takes over from its dead predecessor: remove its ports
    // (and any other dead process's of the instance), so the processes here bind anew.
    let (cleaned, _) = services::cleanup_dead_nodes_of(inst);
    let node = services::node("tunnel", inst).context("iceoryx2 node")?;
    // The tunnel's own warnings (a service the other side offers under other types) matter.
    iceoryx2::prelude::set_log_level(LogLevel::Warn);
    // The channels, created with the loop's settings, held for the tunnel's lifetime; their
    // event services are where the loop's processes say "a sample".
    let carried: Vec<Channel> = cli.carry.iter().map(|c| c.channel()).collect();
    let channels = Channels::open(&node, inst, &carried)?;
    let zenoh = zenoh_config(&cli)?;
    let session = zenoh::Wait::wait(zenoh::open(zenoh))
        .map_err(|e| anyhow::anyhow!("{e}"))
        .context("open the zenoh session")?;
    let carrier = ZenohCarrier::open(session.clone())
        .map_err(|e| anyhow::anyhow!("{e:?}"))
        .context("zenoh carrier")?;
    let mut watch = state::Watch::new(
        &session,
        inst,
        &channels.hashes(),
        channels.payloads(),
        &node,
    )?;
    let allowed: Vec<String> = cli
        .carry
        .iter()
        .map(|c| services::service_name(inst, c.channel()))
        .collect();
    let mirror = mirror_config();
    let mut link = Link::new(node, Tunnel::new(carrier, &mirror))
        .with_filter(move |name: &ServiceName| allowed.iter().any(|a| a == name.as_str()));
    let arrivals = link
        .listener()
        .map_err(|e| anyhow::anyhow!("{e:?}"))
        .context("the tunnel's wake listener")?;
    let waitset = WaitSetBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| anyhow::anyhow!("{e:?}"))
        .context("wait set")?;
    let period = Duration::from_millis(cli.discovery_ms);
    let _interval = waitset
        .attach_interval(period)
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let _arrivals = waitset
        .attach_notification(&arrivals)
        .map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let mut guards = Vec::new();
    for l in channels.listeners() {
        guards.push(
            waitset
                .attach_notification(l)
                .map_err(|e| anyhow::anyhow!("{e:?}"))?,
        );
    }
    banner(&cli, session.zid(), cleaned);
    let mut discovery = Discovery::new(period);
    let mut last: Option<LinkState> = None;
    while !signals::stop_requested() {
        let woke =
            waitset.wait_and_process_once_with_timeout(|_| CallbackProgression::Stop, period);
        if let Err(e) = woke {
            bail!("the wait set failed: {e:?}");
        }
        // Take the wake-ups, propagate, and again until a look finds none pending. The last,
        // empty look matters: iceoryx2 0.10's listener can be left "notified" with nothing in
        // its socket when a notification lands while it is being drained (the notifier then
        // sends no byte, so the wait set would not wake for it, nor for any later one, until
        // somebody drains it: measured here, half the torques reached the plant a tick late).
        loop {
            let mut pending = 0;
            pending += arrivals.try_wait(|_| {}).unwrap_or(0);
            for l in channels.listeners() {
                pending += l.try_wait(|_| {}).unwrap_or(0);
            }
            if let Err(e) = link.propagate() {
                eprintln!("stance tunnel: propagation: {e}");
            }
            channels.announce_arrivals(link.node().id());
            if pending == 0 {
                break;
            }
        }
        if discovery.look_due() {
            // A discovery round lists every local service (~2 ms here, during which nothing
            // is propagated): run it when a port came or went on either side, and every
            // FULL_DISCOVERY as a safety net, not on every period.
            let now_seen = (channels.fingerprint(), watch.generation(), watch.peers());
            discovery.round(now_seen, &mut link, cli.show_discovery);
            let s = watch.publish(&link, last.as_ref())?;
            if last.is_none_or(|l| state::changed(&l, &s)) {
                eprintln!("stance tunnel: {s}");
            }
            last = Some(s);
        }
    }
    eprintln!("stance tunnel: stopped");
    Ok(())
}

/// The longest the tunnel goes without a full discovery round (a change it could not see
/// in the ports it watches: a process dying without closing its ports, say).
const FULL_DISCOVERY: Duration = Duration::from_secs(5);

/// The channels a tunnel can carry.
pub use stance_common::wire::link::CHANNELS as CARRIED;

/// The settings the tunnel's mirrors ask of a service. Every carried service exists before the
/// tunnel starts (created by [`Channels::open`] with the loop's settings), and opening asks
/// "at least": the least a bridge needs (its publisher and its subscriber, one node) always
/// fits.
fn mirror_config() -> iceoryx2::config::Config {
    let mut c = services::config().clone();
    let ps = &mut c.defaults.publish_subscribe;
    ps.max_publishers = 1;
    ps.max_subscribers = 1;
    ps.max_nodes = 1;
    ps.subscriber_max_buffer_size = 1;
    ps.subscriber_max_borrowed_samples = 1;
    ps.publisher_history_size = 0;
    ps.enable_safe_overflow = true;
    let ev = &mut c.defaults.event;
    ev.max_notifiers = 1;
    ev.max_listeners = 1;
    ev.max_nodes = 1;
    ev.notifier_dead_event = Some(services::DEAD_EVENT.as_value());
    c
}

/// Zenoh's configuration: the user's file or the defaults, as a peer with the given endpoints,
/// no multicast scouting (only the endpoints named are reached).
fn zenoh_config(cli: &Cli) -> Result<zenoh::Config> {
    let mut z = match &cli.zenoh_config {
        Some(path) => zenoh::Config::from_file(path)
            .map_err(|e| anyhow::anyhow!("{e}"))
            .with_context(|| format!("zenoh config {}", path.display()))?,
        None => {
            let mut z = zenoh::Config::default();
            let set = |z: &mut zenoh::Config, k: &str, v: &str| {
                z.insert_json5(k, v)
                    .map_err(|e| anyhow::anyhow!("zenoh config {k} = {v}: {e}"))
            };
            set(&mut z, "mode", "\"peer\"")?;
            set(&mut z, "scouting/multicast/enabled", "false")?;
            set(&mut z, "scouting/gossip/enabled", "false")?;
            if cli.lowlatency {
                set(&mut z, "transport/unicast/lowlatency", "true")?;
                set(&mut z, "transport/unicast/qos/enabled", "false")?;
            }
            z
        }
    };
    let list = |v: &[String]| serde_json::to_string(v).unwrap_or_default();
    if !cli.listen.is_empty() {
        z.insert_json5("listen/endpoints", &list(&cli.listen))
            .map_err(|e| anyhow::anyhow!("--listen {:?}: {e}", cli.listen))?;
    }
    if !cli.connect.is_empty() {
        z.insert_json5("connect/endpoints", &list(&cli.connect))
            .map_err(|e| anyhow::anyhow!("--connect {:?}: {e}", cli.connect))?;
    }
    Ok(z)
}
