//! `stance plant`: the body, the clock, the deadline. Wiring: the measurement and torque
//! channels around the plant library's [`Pacer`] (when ticks start, which torque answers
//! them, misses and the fallback) and [`Simulator`] (the body, or no body for `--bare`).

use super::{ProcArgs, ProcessFiles, progress::Progress, stats::Publish};
use crate::core::records::{
    PLANT_TIMING, after, bare_plant_header, plant_header, push_bare_plant, push_plant,
};
use crate::core::{Failure, Role};
use nalgebra::SVector;
use serde_json::json;
use stance_common::clock::MonotonicClock;
use stance_common::clock::monotonic_ns;
use stance_common::measures::histograms::Recorder;
use stance_common::measures::table::{LiveTable, RowSink};
use stance_common::signals::stop_requested;
use stance_common::wire::link::{self, LinkWatch};
use stance_common::wire::messages::{MAX_INPUTS, MAX_STATES, Measurement, NO_ANSWER, Torque};
use stance_common::wire::services::{self, Receiver, Sender};
use stance_common::wire::stats::{MissEvents, Totals};
use stance_common::{Model, Scenario};
use stance_plant::pacer::{Next, PaceCounts, Timing};
use stance_plant::{MissPolicy, NoBody, Pacer, Plant, Simulator, Tick, TickPlan, TorqueSource};
use std::time::{Duration, Instant};

/// How long the plant waits for the estimator and controller to appear.
pub const PEER_TIMEOUT: Duration = Duration::from_secs(30);

/// The torque channel as the pacer's source.
struct TorqueChannel<'a>(&'a Receiver<Torque>);

impl TorqueSource for TorqueChannel<'_> {
    type Error = Failure;
    fn wait(&mut self, timeout: Duration) -> Result<(), Failure> {
        self.0.wait(timeout).map(|_| ()).map_err(Failure::from)
    }
    fn take(&mut self) -> Result<Option<Torque>, Failure> {
        self.0.take().map_err(Failure::from)
    }
}

/// What the plant records per tick: the full table, or the bare chain's tick and miss flag.
type RecordRow<const NX: usize, const NU: usize> =
    fn(&mut dyn RowSink, &Tick<NX, NU>, f64, bool, f64);

/// Runs the plant process.
pub fn run<const NX: usize, const NU: usize>(
    args: &ProcArgs,
    scenario: &Scenario,
) -> Result<(), Failure> {
    if args.bare {
        let header: fn(&Model) -> Vec<String> = bare_plant_header;
        tick_loop::<NX, NU, _>(
            args,
            scenario,
            NoBody::default(),
            header,
            push_bare_plant::<NX, NU>,
        )
    } else {
        let header: fn(&Model) -> Vec<String> = plant_header;
        let plant = match &args.fmu {
            Some(path) => fmu_plant::<NX, NU>(scenario, path)?,
            None => Plant::<NX, NU>::new(scenario),
        };
        tick_loop::<NX, NU, _>(args, scenario, plant, header, push_plant::<NX, NU>)
    }
}

fn tick_loop<const NX: usize, const NU: usize, S: Simulator<NX, NU>>(
    args: &ProcArgs,
    scenario: &Scenario,
    mut body: S,
    header: fn(&Model) -> Vec<String>,
    record: RecordRow<NX, NU>,
) -> Result<(), Failure> {
    let (_rt, rt_report) = super::rt::apply(Role::Plant, &scenario.realtime);
    let mut hist = Histograms::new();
    let node = services::node(Role::Plant.as_str(), &args.instance)?;
    let tx = Sender::<Measurement>::new(&node, &args.instance)?;
    let rx = Receiver::<Torque>::new(&node, &args.instance)?;
    let mut live = Publish::new(&node, args, scenario, Role::Plant)?;
    let mut miss_events = MissEvents::default();
    let Some(link) = wait_for_peers(args, &node, &tx, &rx)? else {
        return Ok(());
    };
    let mut peers = PeersWatch::new(link, scenario.dt_s);
    let n = scenario.samples();
    let files = ProcessFiles::new(Role::Plant, args);
    let mut table = files.live_table(header(&scenario.model()), n)?;
    let mut timing = files.timing_table(&PLANT_TIMING, n)?;
    let mut pacer = pacer::<NX, NU>(args, scenario)?;
    let progress = Progress::start(n, scenario.dt_s);
    let mut channel = TorqueChannel(&rx);
    let (mut ticks, mut fell_at_tick, mut failure) = (0u64, None::<u64>, None::<String>);
    let mut last_y = SVector::<f64, NX>::zeros();
    for k in 0..n as u64 {
        if stop_requested() {
            break;
        }
        let plan = match pacer.next_tick(k, &mut channel, &last_y, stop_requested)? {
            Next::Tick(plan) => plan,
            Next::Stop => break,
            Next::TimedOut { tick } => {
                failure = Some(lockstep_timeout(tick));
                break;
            }
        };
        hist.record(&plan.timing);
        miss_events.tick(plan.miss);
        let t_sample_ns = pacer.t_sample_ns(k);
        let tick = body.begin_tick(plan.command);
        last_y = tick.y;
        let answered = if k > 0 && !plan.miss {
            k - 1
        } else {
            NO_ANSWER
        };
        let m = measurement(k, t_sample_ns, answered, &tick);
        tx.send(m)?;
        record(&mut table, &tick, scenario.dt_s, plan.miss, plan.latency_ns);
        push_timing(&mut timing, k, t_sample_ns, &m, &plan);
        if args.bare {
            body.end_tick();
        } else {
            let t = monotonic_ns();
            body.end_tick();
            hist.body.record(monotonic_ns().saturating_sub(t));
        }
        ticks += 1;
        if let Some(f) = body.failure() {
            failure = Some(format!("plant: the body: {f}"));
            break;
        }
        if body.fallen() {
            fell_at_tick = Some(k + 1);
            break;
        }
        peers.look(k, &tx, &rx);
        progress.update(ticks, pacer.counts().misses);
        live.poll(&mut hist.windowed(), None, || Totals {
            samples: ticks,
            misses: Some(pacer.counts().misses),
            miss_events: Some(miss_events.events),
            rejected: pacer.counts().rejected.total() + rx.foreign(),
            ..Totals::default()
        });
    }
    progress.finish();
    // The end, said after the last measurement: across a tunnel it is how the other side
    // learns it (there the tunnel's ports stay).
    let _ = tx.end();
    let c = *pacer.counts();
    report_end(ticks, c.misses, fell_at_tick, scenario.dt_s);
    let mut stats = json!({
        "ticks": ticks,
        "fell_at_tick": fell_at_tick,
        "peers_gone_at_tick": peers.gone_at,
        "saturated_commands": body.saturated(),
        "rejected": c.rejected.to_json(rx.foreign()),
        "t0_ns": pacer.deadline_ns(0),
        "realtime": rt_report,
    });
    describe_run(&mut stats, &c, args, scenario);
    let all = hist.all();
    let recorded = if args.bare { &all[..4] } else { &all[..] };
    files.finish(failure, table, timing, recorded, &stats)
}

/// The plant's clock: real-time or lockstep ticks of the scenario's period, with its
/// `[fallback]` law for misses.
fn pacer<const NX: usize, const NU: usize>(
    args: &ProcArgs,
    scenario: &Scenario,
) -> Result<Pacer<NX, NU, MonotonicClock>, Failure> {
    let miss_policy = MissPolicy::<NX, NU>::for_scenario(scenario)
        .map_err(|e| Failure::runtime(format!("plant: the lqr fallback's DARE: {e}")))?;
    let dt_ns = (scenario.dt_s * 1e9).round() as u64;
    Ok(Pacer::new(MonotonicClock, args.mode, dt_ns, miss_policy))
}

fn lockstep_timeout(tick: u64) -> String {
    format!(
        "plant: no torque answering tick {tick} within {} s (lockstep)",
        stance_plant::pacer::LOCKSTEP_TIMEOUT.as_secs()
    )
}

/// A tick's line of the timeline: its wake-up lateness, the measurement's publish, the
/// answering torque's arrival (end to end), the miss flag.
fn push_timing<const NU: usize>(
    timing: &mut LiveTable,
    k: u64,
    t_sample_ns: u64,
    m: &Measurement,
    plan: &TickPlan<NU>,
) {
    let nan_or = |v: Option<u64>| v.map_or(f64::NAN, |v| v as f64);
    timing.push(&[
        k as f64,
        nan_or(plan.timing.wake_lateness),
        after(t_sample_ns, m.t_publish_ns),
        nan_or(plan.timing.end_to_end),
        if plan.miss { 1.0 } else { 0.0 },
    ]);
}

/// The run's pacing facts in `plant.json`: misses, stale torques, the fallback, the mode.
fn describe_run(
    stats: &mut serde_json::Value,
    c: &PaceCounts,
    args: &ProcArgs,
    scenario: &Scenario,
) {
    let more = json!({
        "deadline_misses": c.misses,
        "first_miss_tick": c.first_miss,
        "last_miss_tick": c.last_miss,
        "stale_torques": c.stale,
        "fallback": format!("{:?}", scenario.fallback.kind).to_lowercase(),
        "fallback_ticks": c.fallback_ticks,
        "mode": args.mode.as_str(),
        "bare": args.bare,
        "dt_ns": (scenario.dt_s * 1e9).round() as u64,
    });
    for (k, v) in more.as_object().expect("an object") {
        stats[k] = v.clone();
    }
}

/// The last lines on the terminal: ticks and misses, and where the body fell.
fn report_end(ticks: u64, misses: u64, fell_at_tick: Option<u64>, dt_s: f64) {
    if std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        eprintln!("\rplant: {ticks} ticks, {misses} deadline misses                        ");
    } else {
        eprintln!("plant: {ticks} ticks, {misses} deadline misses");
    }
    if let Some(k) = fell_at_tick {
        eprintln!(
            "plant: the body fell at tick {k} (t = {:.2} s, a joint beyond 90°); the run stops there",
            k as f64 * dt_s
        );
    }
}

/// The plant's histograms (`plant.<name>.hdr`), one per timing fact of a tick, and the
/// body's step (not in the bare chain, which has no body).
struct Histograms {
    wake: Recorder,
    hop: Recorder,
    e2e: Recorder,
    slack: Recorder,
    body: Recorder,
}

impl Histograms {
    fn new() -> Self {
        Histograms {
            wake: Recorder::new(
                "wake_lateness",
                "plant wake-up lateness after t_k, ns",
                "ns",
            )
            .windowed(),
            hop: Recorder::new(
                "torque_hop",
                "torque hop, controller publish to plant receive, ns",
                "ns",
            )
            .windowed(),
            e2e: Recorder::new(
                "end_to_end",
                "end to end, t_sample of tick k to its torque's arrival at the plant, ns",
                "ns",
            )
            .windowed(),
            slack: Recorder::new(
                "deadline_slack",
                "deadline slack, t_(k+1) minus the torque's arrival (on-time torques), ns",
                "ns",
            )
            .windowed(),
            body: Recorder::new(
                "body_step",
                "the body's step over one sample (the built-in RK4, or the FMU's doStep with its inputs and outputs), ns",
                "ns",
            ),
        }
    }

    /// Records what applies of a tick's timing (allocation-free).
    fn record(&mut self, t: &Timing) {
        for (h, v) in [
            (&mut self.wake, t.wake_lateness),
            (&mut self.hop, t.hop),
            (&mut self.e2e, t.end_to_end),
            (&mut self.slack, t.slack),
        ] {
            if let Some(v) = v {
                h.record(v);
            }
        }
    }

    /// The windowed ones for the live statistics, the one `stance top` draws first.
    fn windowed(&mut self) -> [&mut Recorder; 4] {
        [
            &mut self.e2e,
            &mut self.hop,
            &mut self.wake,
            &mut self.slack,
        ]
    }

    fn all(&self) -> [&Recorder; 5] {
        [&self.wake, &self.hop, &self.e2e, &self.slack, &self.body]
    }
}

/// Whether the estimator and controller are still there, looked at once a second of ticks
/// (allocation-free): on this host by the ports on the channels, across a tunnel by its link
/// state (the far side no longer offers the channels, while the tunnel and its peer are up).
/// A run on the other host may end before this plant's (a shorter `--duration` there): the
/// plant says so once and keeps its clock to the scenario's end on its fallback.
struct PeersWatch {
    link: Option<LinkWatch>,
    every: u64,
    gone_at: Option<u64>,
    dt_s: f64,
}

impl PeersWatch {
    fn new(link: Option<LinkWatch>, dt_s: f64) -> Self {
        PeersWatch {
            link,
            every: (1.0 / dt_s).round().max(1.0) as u64,
            gone_at: None,
            dt_s,
        }
    }

    fn look(&mut self, k: u64, tx: &Sender<Measurement>, rx: &Receiver<Torque>) {
        if self.gone_at.is_some() || k == 0 || !k.is_multiple_of(self.every) {
            return;
        }
        let gone = match self.link.as_mut() {
            // An outage (no fresh state, no peer) is not a departure.
            Some(l) => l
                .fresh()
                .is_some_and(|s| s.peers > 0 && s.remote & link::PLANT == 0),
            None => tx.subscribers() == 0 && rx.publishers() == 0,
        };
        if gone {
            self.gone_at = Some(k);
            eprintln!(
                "plant: the estimator and controller have gone at tick {k} ({:.2} s){}: keeping the clock to the scenario's end on the fallback",
                k as f64 * self.dt_s,
                if self.link.is_some() {
                    " (their host's run has ended)"
                } else {
                    ""
                }
            );
        }
    }
}

/// Waits until the estimator subscribes to the measurements and the controller publishes
/// torques; `None` when a stop was requested first, else the tunnel's link state when the
/// peers are across one.
fn wait_for_peers(
    args: &ProcArgs,
    node: &services::NodeHandle,
    tx: &Sender<Measurement>,
    rx: &Receiver<Torque>,
) -> Result<Option<Option<LinkWatch>>, Failure> {
    let t_wait = Instant::now();
    let mut link: Option<LinkWatch> = None;
    loop {
        if stop_requested() {
            return Ok(None);
        }
        if tx.subscribers() >= 1 && rx.publishers() >= 1 {
            // Through a tunnel the ports seen here are the tunnel's, there as soon as it is:
            // the estimator and controller are there when the tunnel says the other side
            // offers the measurement and torque channels and it has bridged them.
            let Some(pid) = services::tunnel_on(&rx.services.0) else {
                break;
            };
            if link.is_none() {
                link = Some(LinkWatch::new(node, &args.instance)?);
            }
            if let Some(l) = link.as_mut().and_then(|l| l.fresh())
                && l.carries(link::PLANT)
            {
                eprintln!(
                    "plant: the estimator and controller are on another host, through the tunnel (pid {pid})"
                );
                break;
            }
        }
        if t_wait.elapsed() > PEER_TIMEOUT {
            let via = link.as_mut().map_or(String::new(), |l| {
                format!("; {}", link::describe(l.fresh()))
            });
            return Err(Failure::runtime(format!(
                "plant: no estimator and controller on instance `{}` after {} s (measurement subscribers {}, torque publishers {}{via})",
                args.instance,
                PEER_TIMEOUT.as_secs(),
                tx.subscribers(),
                rx.publishers()
            )));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    Ok(Some(link))
}

/// The measurement of `tick` (answering `answered_seq`), stamped with its sample time and,
/// last, its publish time.
fn measurement<const NX: usize, const NU: usize>(
    k: u64,
    t_sample_ns: u64,
    answered_seq: u64,
    tick: &Tick<NX, NU>,
) -> Measurement {
    let mut m = Measurement {
        seq: k,
        t_sample_ns,
        t_publish_ns: 0,
        n_states: NX as u32,
        n_inputs: NU as u32,
        y: [0.0; MAX_STATES],
        applied_torque_nm: [0.0; MAX_INPUTS],
        answered_seq,
    };
    m.set(&tick.y, &tick.applied);
    m.t_publish_ns = monotonic_ns();
    m
}

/// The plant with the FMU at `path` as its body (`--fmu`).
#[cfg(feature = "fmu")]
pub fn fmu_plant<const NX: usize, const NU: usize>(
    scenario: &Scenario,
    path: &std::path::Path,
) -> Result<Plant<NX, NU>, Failure> {
    stance_plant::fmu::plant_with_fmu(scenario, path).map_err(Failure::usage)
}

/// Without the `fmu` feature: says how to build the stance that has it.
#[cfg(not(feature = "fmu"))]
pub fn fmu_plant<const NX: usize, const NU: usize>(
    _: &Scenario,
    path: &std::path::Path,
) -> Result<Plant<NX, NU>, Failure> {
    Err(Failure::usage(format!(
        "--fmu {}: this stance was built without FMU support (it needs libclang to build): `cargo build --release -p stance --features fmu` (docs/fmu.md)",
        path.display()
    )))
}
