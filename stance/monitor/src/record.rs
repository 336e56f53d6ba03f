//! `stance record`: every sample of a running loop's measurement, estimate, torque and stats
//! channels into an MCAP file (crates.io `mcap`, zstd chunks): one MCAP channel per service,
//! topic = the service name, JSON messages with a JSON Schema named by the payload's versioned
//! type name (`super::codec`). Log time is when the recorder took the sample, publish time the
//! sample's `t_publish_ns` (both CLOCK_MONOTONIC ns). A metadata record `stance` holds the
//! instance, the protocol version and, when known, the scenario's TOML (what `stance replay`
//! runs). The recorder is an onlooker: its own subscribers (a 64-sample buffer each), never a
//! publisher, and no listener on the loop's events: every listener is one more wake-up the
//! publisher sends on the loop's critical path (measured: +18 µs median end to end at 1 kHz
//! with three), so the recorder drains its subscribers on a timer instead ([`DRAIN_PERIOD`],
//! a sleep, not a spin; the buffer holds 64 ms of samples at 1 kHz).

use super::codec::Codec;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use serde_json::json;
use stance_common::clock::monotonic_ns;
use stance_common::wire::messages::{Estimate, Measurement, PROTOCOL_VERSION, Torque};
use stance_common::wire::services::{
    self, ChannelPayload, Event, NodeHandle, PubSub, service_name,
};
use stance_common::wire::stats::Stats;
use stance_loop::core::Failure;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// How often the recorder takes what its subscribers hold.
pub const DRAIN_PERIOD: Duration = Duration::from_millis(2);

/// The metadata record's name.
pub const METADATA: &str = "stance";

/// A sample on its way to the file: the MCAP channel, when it was taken, the payload (moved
/// by value: a stats sample is ~0.3 kB, and one goes per half second).
#[allow(clippy::large_enum_variant)]
enum Taken {
    Measurement(u16, u64, Measurement),
    Estimate(u16, u64, Estimate),
    Torque(u16, u64, Torque),
    Stats(u16, u64, Stats),
}

/// Wraps a payload for the writer thread.
trait Wrap: Sized {
    fn wrap(channel: u16, log_time: u64, v: Self) -> Taken;
}
macro_rules! wrap {
    ($($t:ident),*) => {$(
        impl Wrap for $t {
            fn wrap(c: u16, t: u64, v: Self) -> Taken {
                Taken::$t(c, t, v)
            }
        }
    )*};
}
wrap!(Measurement, Estimate, Torque, Stats);

/// One recorded channel: its ports, its MCAP channel, its counts.
struct Tap<T: ChannelPayload + Codec> {
    sub: Subscriber<ipc::Service, T, ()>,
    _services: (PubSub<T>, Event),
    channel_id: u16,
    written: u64,
    first_seq: Option<u64>,
    last_seq: Option<u64>,
    gaps: u64,
}

/// A sample's sequence number and publish time.
pub trait Stamped {
    /// `seq`.
    fn seq(&self) -> u64;
    /// `t_publish_ns`.
    fn publish_ns(&self) -> u64;
}
macro_rules! stamped {
    ($($t:ty),*) => {$(
        impl Stamped for $t {
            fn seq(&self) -> u64 {
                self.seq
            }
            fn publish_ns(&self) -> u64 {
                self.t_publish_ns
            }
        }
    )*};
}
stamped!(Measurement, Estimate, Torque, Stats);

type Mcap = mcap::Writer<BufWriter<File>>;

fn mcap_err(path: &Path) -> impl Fn(mcap::McapError) -> Failure + '_ {
    move |e| Failure::runtime(format!("{}: {e}", path.display()))
}

impl<T: ChannelPayload + Codec + Stamped + Wrap> Tap<T> {
    fn new(node: &NodeHandle, instance: &str, w: &mut Mcap, path: &Path) -> Result<Self, Failure> {
        let services = services::open::<T>(node, instance)?;
        let ch = T::CHANNEL.as_str();
        let sub = services
            .0
            .subscriber_builder()
            .buffer_size(services::MAX_BUFFER)
            .create()
            .map_err(|e| Failure::runtime(format!("record: subscriber on {ch}: {e:?}")))?;
        let schema = serde_json::to_vec(&T::schema()).expect("JSON");
        let schema_id = w
            .add_schema(T::TYPE_NAME, "jsonschema", &schema)
            .map_err(mcap_err(path))?;
        let meta = BTreeMap::from([
            ("channel".to_string(), ch.to_string()),
            ("payload".to_string(), T::TYPE_NAME.to_string()),
            ("protocol".to_string(), PROTOCOL_VERSION.to_string()),
        ]);
        let channel_id = w
            .add_channel(
                schema_id,
                &service_name(instance, T::CHANNEL),
                "json",
                &meta,
            )
            .map_err(mcap_err(path))?;
        Ok(Tap {
            sub,
            _services: services,
            channel_id,
            written: 0,
            first_seq: None,
            last_seq: None,
            gaps: 0,
        })
    }

    /// Hands every buffered sample to the writer thread (which encodes, compresses and
    /// writes: a chunk's compression never holds up the subscribers).
    fn drain(&mut self, to: &std::sync::mpsc::Sender<Taken>) {
        while let Ok(Some(s)) = self.sub.receive() {
            let v = *s.payload();
            drop(s);
            if let Some(l) = self.last_seq
                && v.seq() > l + 1
            {
                self.gaps += v.seq() - l - 1;
            }
            self.last_seq = Some(v.seq());
            self.first_seq.get_or_insert(v.seq());
            let _ = to.send(T::wrap(self.channel_id, monotonic_ns(), v));
            self.written += 1;
        }
    }
}

/// The writer thread: every taken sample as a JSON message, in the order taken.
fn write_all(
    mut w: Mcap,
    path: PathBuf,
    from: std::sync::mpsc::Receiver<Taken>,
) -> Result<(), Failure> {
    fn put<T: Codec + Stamped>(
        w: &mut Mcap,
        seqs: &mut BTreeMap<u16, u32>,
        c: u16,
        log_time: u64,
        v: &T,
    ) -> mcap::McapResult<()> {
        let sequence = seqs.entry(c).or_default();
        *sequence += 1;
        let data = serde_json::to_vec(&v.to_json()).expect("JSON");
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: c,
                sequence: *sequence,
                log_time,
                publish_time: v.publish_ns(),
            },
            &data,
        )
    }
    let mut seqs = BTreeMap::new();
    for t in from {
        match &t {
            Taken::Measurement(c, at, v) => put(&mut w, &mut seqs, *c, *at, v),
            Taken::Estimate(c, at, v) => put(&mut w, &mut seqs, *c, *at, v),
            Taken::Torque(c, at, v) => put(&mut w, &mut seqs, *c, *at, v),
            Taken::Stats(c, at, v) => put(&mut w, &mut seqs, *c, *at, v),
        }
        .map_err(mcap_err(&path))?;
    }
    w.finish().map_err(mcap_err(&path))?;
    Ok(())
}

/// What a recording holds.
#[derive(Clone, Debug)]
pub struct Recorded {
    /// The file.
    pub path: PathBuf,
    /// Samples per channel: measurement, estimate, torque, stats.
    pub samples: [u64; 4],
    /// Measurement `seq` values the recorder never saw between the first and the last it saw
    /// (its subscriber fell behind).
    pub measurement_gaps: u64,
    /// The first and last measurement `seq` recorded.
    pub measurement_seqs: Option<(u64, u64)>,
    /// File size, bytes.
    pub bytes: u64,
}

impl Recorded {
    /// The summary as JSON.
    pub fn to_json(&self) -> serde_json::Value {
        json!({"file": self.path, "bytes": self.bytes, "measurement": self.samples[0], "estimate": self.samples[1], "torque": self.samples[2], "stats": self.samples[3], "measurement_gaps": self.measurement_gaps, "measurement_seqs": self.measurement_seqs})
    }
}

/// A recorder attached to an instance, ready before the loop starts its clock.
pub struct Recorder {
    _node: NodeHandle,
    path: PathBuf,
    w: Option<Mcap>,
    to: Option<std::sync::mpsc::Sender<Taken>>,
    m: Tap<Measurement>,
    e: Tap<Estimate>,
    t: Tap<Torque>,
    s: Tap<Stats>,
    seen_plant: bool,
}

impl Recorder {
    /// Creates `path` and subscribes to the instance's four channels.
    pub fn open(instance: &str, path: &Path, scenario_toml: Option<&str>) -> Result<Self, Failure> {
        if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(d).map_err(Failure::io(d))?;
        }
        let file = File::create(path).map_err(Failure::io(path))?;
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .library(format!("stance {}", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(mcap_err(path))?;
        let mut meta = BTreeMap::from([
            ("instance".to_string(), instance.to_string()),
            ("protocol".to_string(), PROTOCOL_VERSION.to_string()),
            (
                "stance_version".to_string(),
                env!("CARGO_PKG_VERSION").to_string(),
            ),
        ]);
        if let Some(s) = scenario_toml {
            meta.insert("scenario_toml".to_string(), s.to_string());
        }
        w.write_metadata(&mcap::records::Metadata {
            name: METADATA.to_string(),
            metadata: meta,
        })
        .map_err(mcap_err(path))?;
        let node = services::node("record", instance)?;
        let m = Tap::new(&node, instance, &mut w, path)?;
        let e = Tap::new(&node, instance, &mut w, path)?;
        let t = Tap::new(&node, instance, &mut w, path)?;
        let s = Tap::new(&node, instance, &mut w, path)?;
        Ok(Recorder {
            _node: node,
            path: path.to_path_buf(),
            w: Some(w),
            to: None,
            m,
            e,
            t,
            s,
            seen_plant: false,
        })
    }

    /// Records until `stop()` says so, `duration` has passed, or the loop has ended (its
    /// plant was seen and has left the measurement channel); then finishes the file.
    pub fn run(
        mut self,
        duration: Option<Duration>,
        stop: impl Fn() -> bool,
    ) -> Result<Recorded, Failure> {
        let t0 = std::time::Instant::now();
        let mut gone_since: Option<std::time::Instant> = None;
        let (to, from) = std::sync::mpsc::channel();
        self.to = Some(to);
        let w = self.w.take().expect("a recorder runs once");
        let path = self.path.clone();
        let writer = std::thread::spawn(move || write_all(w, path, from));
        loop {
            std::thread::sleep(DRAIN_PERIOD);
            self.drain_all()?;
            if stop() || duration.is_some_and(|d| t0.elapsed() >= d) {
                break;
            }
            use iceoryx2::prelude::PortFactory;
            let plant_on = self.m._services.0.dynamic_config().number_of_publishers() > 0;
            self.seen_plant |= plant_on;
            if self.seen_plant && !plant_on {
                // The plant has gone: the last answers may still be on their way.
                let since = *gone_since.get_or_insert_with(std::time::Instant::now);
                if since.elapsed() > Duration::from_millis(300) {
                    break;
                }
            }
        }
        self.drain_all()?;
        drop(self.to.take());
        writer
            .join()
            .unwrap_or_else(|_| Err(Failure::runtime("the recording's writer thread panicked")))?;
        let bytes = std::fs::metadata(&self.path).map(|m| m.len()).unwrap_or(0);
        Ok(Recorded {
            path: self.path,
            samples: [
                self.m.written,
                self.e.written,
                self.t.written,
                self.s.written,
            ],
            measurement_gaps: self.m.gaps,
            measurement_seqs: self.m.first_seq.zip(self.m.last_seq),
            bytes,
        })
    }

    fn drain_all(&mut self) -> Result<(), Failure> {
        let Some(to) = &self.to else {
            return Ok(());
        };
        // Torques and estimates first: a measurement is never written before the answers
        // that were published ahead of it (replay orders by publish time in any case).
        self.t.drain(to);
        self.e.drain(to);
        self.m.drain(to);
        self.s.drain(to);
        Ok(())
    }
}

/// The recorder of `stance run --record`: a thread of the launcher, subscribed before the
/// loop's processes start (so it has tick 0), stopped after they have ended.
pub struct RunRecorder {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: std::thread::JoinHandle<Result<Recorded, Failure>>,
}

impl RunRecorder {
    /// Stops the recorder and finishes the file.
    pub fn finish(self) -> Result<Recorded, Failure> {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        self.thread
            .join()
            .unwrap_or_else(|_| Err(Failure::runtime("the recorder thread panicked")))
    }
}

impl stance_loop::launcher::run::RunHook for RunRecorder {
    fn finish(self: Box<Self>) -> Result<serde_json::Value, Failure> {
        let rec = RunRecorder::finish(*self)?;
        print_summary(&rec);
        Ok(rec.to_json())
    }
}

/// [`spawn`] as `stance run --record`'s hook
/// ([`stance_loop::launcher::run::StartRecorder`]).
pub fn start_run_recorder(
    instance: &str,
    dir: &Path,
) -> Result<Box<dyn stance_loop::launcher::run::RunHook>, Failure> {
    Ok(Box::new(spawn(instance, dir)?))
}

/// Starts the recorder of a run into `<dir>/recording.mcap`, with `<dir>/scenario.toml`
/// inside; returns once it is subscribed.
pub fn spawn(instance: &str, dir: &std::path::Path) -> Result<RunRecorder, Failure> {
    let toml = std::fs::read_to_string(dir.join("scenario.toml"))
        .map_err(Failure::io(&dir.join("scenario.toml")))?;
    let (instance, path) = (instance.to_string(), dir.join("recording.mcap"));
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let flag = stop.clone();
    let thread = std::thread::spawn(move || {
        let r = match Recorder::open(&instance, &path, Some(&toml)) {
            Ok(r) => {
                let _ = ready_tx.send(Ok(()));
                r
            }
            Err(e) => {
                let _ = ready_tx.send(Err(e));
                return Err(Failure::runtime("the recorder did not start"));
            }
        };
        // Until the launcher says stop, or the plant has left the channel.
        r.run(None, || flag.load(std::sync::atomic::Ordering::Relaxed))
    });
    match ready_rx.recv() {
        Ok(Ok(())) => Ok(RunRecorder { stop, thread }),
        Ok(Err(e)) => Err(e),
        Err(_) => Err(Failure::runtime(
            "the recorder thread ended before it was ready",
        )),
    }
}

/// `stance record --instance X --out FILE`: until the loop ends, `--duration`, or Ctrl-C.
pub fn record(
    instance: &str,
    out: &Path,
    duration: Option<f64>,
    scenario: Option<&Path>,
) -> Result<Recorded, Failure> {
    let toml = scenario
        .map(|p| std::fs::read_to_string(p).map_err(Failure::io(p)))
        .transpose()?;
    stance_common::signals::install();
    let r = Recorder::open(instance, out, toml.as_deref())?;
    eprintln!(
        "stance: recording instance {instance} → {} (until the loop ends{}, or Ctrl-C)",
        out.display(),
        duration.map_or(String::new(), |d| format!(", {d} s"))
    );
    let rec = r.run(
        duration.map(Duration::from_secs_f64),
        stance_common::signals::stop_requested,
    )?;
    print_summary(&rec);
    Ok(rec)
}

/// One line on what was recorded.
pub fn print_summary(r: &Recorded) {
    eprintln!(
        "stance: recorded {} measurements, {} estimates, {} torques, {} stats samples ({:.2} MB) → {}{}",
        r.samples[0],
        r.samples[1],
        r.samples[2],
        r.samples[3],
        r.bytes as f64 / 1e6,
        r.path.display(),
        if r.measurement_gaps > 0 {
            format!(
                "; {} measurements missed by the recorder",
                r.measurement_gaps
            )
        } else {
            String::new()
        }
    );
}
