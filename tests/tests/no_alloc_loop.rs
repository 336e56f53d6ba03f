//! The loop's per-tick step code allocates nothing after start-up: plant tick, Kalman update
//! with delay prediction, MPC / LQR / PID control, for both model sizes, with delays and noise;
//! the plant's pacer (deadlines, misses, the fallback law on missed ticks, driven by a fake
//! clock and channel); rows recorded into a spooled table (whose helper thread writes them to
//! disk meanwhile: the count is per thread, the loop's).
#![allow(missing_docs)]

#[path = "../../controller/tests/alloc_counter/mod.rs"]
mod alloc_counter;

use alloc_counter::{Counting, count};
use stance_common::clock::{Clock, Sleep};
use stance_common::measures::table::{LiveTable, RowSink};
use stance_common::wire::messages::{MAX_INPUTS, Torque};
use stance_common::{Mode, Scenario};
use stance_controller::policy::Policy;
use stance_estimator::{DelayKalman, Filtering};
use stance_plant::pacer::Next;
use stance_plant::{MissPolicy, Pacer, Plant, TorqueSource};
use std::cell::Cell;
use std::collections::VecDeque;
use std::rc::Rc;

/// Time that moves only by sleeps and waits.
struct FakeClock(Rc<Cell<u64>>);
impl Clock for FakeClock {
    fn now_ns(&self) -> u64 {
        self.0.get()
    }
}
impl Sleep for FakeClock {
    fn sleep_until(&mut self, deadline_ns: u64) {
        self.0.set(self.0.get().max(deadline_ns));
    }
}

/// Torques arriving at given times (capacity reserved up front).
struct FakeChannel {
    now: Rc<Cell<u64>>,
    queue: VecDeque<(u64, Torque)>,
}
impl TorqueSource for FakeChannel {
    type Error = std::convert::Infallible;
    fn wait(&mut self, timeout: std::time::Duration) -> Result<(), Self::Error> {
        let limit = self.now.get() + timeout.as_nanos() as u64;
        let next = self.queue.front().map_or(u64::MAX, |q| q.0);
        self.now.set(self.now.get().max(next.min(limit)));
        Ok(())
    }
    fn take(&mut self) -> Result<Option<Torque>, Self::Error> {
        match self.queue.front() {
            Some(q) if q.0 <= self.now.get() => Ok(self.queue.pop_front().map(|q| q.1)),
            _ => Ok(None),
        }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn scenario(name: &str, extra: &str) -> Scenario {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name);
    let text = std::fs::read_to_string(&path).unwrap() + extra;
    Scenario::from_toml_str(&text, name).unwrap()
}

fn steps<const NX: usize, const NU: usize>(s: &Scenario) -> usize {
    // The lqr fallback of the same model (the gain is computed at start-up).
    let mut sf = s.clone();
    sf.fallback.kind = stance_common::scenario::FallbackKind::Lqr;
    sf.fallback.after_misses = 0;
    sf.fallback.lqr = Some(stance_common::scenario::QuadraticWeights {
        state_weights: vec![1.0; NX],
        input_weights: vec![1e-4; NU],
    });
    let now = Rc::new(Cell::new(1_000_000_000u64));
    let dt_ns = (s.dt_s * 1e9) as u64;
    let mut pacer = Pacer::<NX, NU, _>::new(
        FakeClock(now.clone()),
        Mode::Realtime,
        dt_ns,
        MissPolicy::for_scenario(&sf).unwrap(),
    );
    let mut channel = FakeChannel {
        now,
        queue: VecDeque::with_capacity(8),
    };
    let dir = std::env::temp_dir().join(format!("stance-noalloc-{}-{NX}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let header: Vec<String> = (0..1 + NX + NU).map(|i| format!("c{i}")).collect();
    let mut table = LiveTable::create(
        header,
        64,
        &dir.join("t.csv"),
        std::time::Duration::from_millis(1),
    )
    .unwrap();
    let mut row = [0.0f64; 16];
    let mut plant = Plant::<NX, NU>::new(s);
    let mut est = DelayKalman::<NX, NU>::new(s, Filtering::Kalman).unwrap();
    let mut policy = Policy::<NX, NU>::new(s, s.dt_s, s.controller.horizon).unwrap();
    let mut last_y = nalgebra::SVector::<f64, NX>::zeros();
    // One tick: the pacer decides the command, the plant runs, the estimate and the control
    // follow; the answer is on the channel 100 µs after the tick, except every fourth (a miss:
    // the plant's fallback law sets the torque).
    let mut tick = |k: u64, row: &mut [f64; 16], table: Option<&mut LiveTable>| {
        let Ok(Next::Tick(plan)) = pacer.next_tick(k, &mut channel, &last_y, || false) else {
            panic!("a realtime tick");
        };
        assert_eq!(plan.miss, k > 0 && k % 4 == 1, "tick {k}");
        let t = plant.begin_tick(plan.command);
        last_y = t.y;
        let out = est.update(k, &t.y, &t.applied);
        let (u, _) = policy.compute(&out.control);
        est.record_command(k, u);
        if !k.is_multiple_of(4) {
            let t_k = pacer.deadline_ns(k);
            let mut torque_nm = [0.0; MAX_INPUTS];
            torque_nm[..NU].copy_from_slice(u.as_slice());
            let answer = Torque {
                seq: k,
                t_sample_ns: t_k,
                t_publish_ns: t_k + 100_000,
                n_inputs: NU as u32,
                status: 0,
                torque_nm,
                iterations: 1,
                reserved: 0,
                solve_ns: 0,
                objective: 0.0,
            };
            channel.queue.push_back((t_k + 100_000, answer));
        }
        if let Some(table) = table {
            row[0] = k as f64;
            row[1..1 + NX].copy_from_slice(t.x.as_slice());
            row[1 + NX..1 + NX + NU].copy_from_slice(u.as_slice());
            table.push(&row[..1 + NX + NU]);
        }
        plant.end_tick();
        assert!(!plant.fallen());
    };
    // Warm up: the first solve is cold, buffers fill.
    for k in 0..5u64 {
        tick(k, &mut row, None);
    }
    let (_, n) = count(|| {
        for k in 5..60u64 {
            tick(k, &mut row, Some(&mut table));
            std::thread::sleep(std::time::Duration::from_micros(200));
        }
    });
    // The spooler wrote the rows while the loop ran; the pacer counted the misses.
    assert_eq!(table.finish().unwrap(), 55);
    let c = pacer.counts();
    assert_eq!(
        (c.misses, c.fallback_ticks),
        (15, 15),
        "ticks 1, 5, ..., 57 missed"
    );
    std::fs::remove_dir_all(&dir).ok();
    n
}

#[test]
fn the_loop_step_code_allocates_nothing_after_start_up() {
    let delays = "\n[delay]\nsensory_ms = 40.0\nmotor_ms = 20.0\n";
    assert_eq!(
        steps::<2, 1>(&scenario("sip-2-2-transient.toml", delays)),
        0,
        "SIP, MPC"
    );
    assert_eq!(
        steps::<4, 2>(&scenario(
            "ankle-hip-cop-transient.toml",
            "\n[delay]\nsensory_ms = 200.0\nmotor_ms = 100.0\n"
        )),
        0,
        "ankle-hip + foot, MPC"
    );
    let lqg = "\n[controller.lqr]\nstate_weights = [1000.0, 10.0]\ninput_weights = [0.001]\n";
    let s = scenario("sip-2-2-transient.toml", lqg).to_owned();
    let mut s_lqg = s.clone();
    s_lqg.controller.kind = stance_common::scenario::ControllerKind::Lqg;
    assert_eq!(steps::<2, 1>(&s_lqg), 0, "SIP, LQG");
    let mut s_pid = s;
    s_pid.controller.kind = stance_common::scenario::ControllerKind::Pid;
    s_pid.controller.pid = Some(stance_common::scenario::PidConfig {
        kp_nm_per_rad: vec![1300.0],
        ki_nm_per_rad_s: vec![50.0],
        kd_nm_s_per_rad: vec![350.0],
    });
    assert_eq!(steps::<2, 1>(&s_pid), 0, "SIP, PID");
    let mut s_map = scenario("sip-2-2-transient.toml", "");
    s_map.controller.kind = stance_common::scenario::ControllerKind::Map;
    s_map.controller.map_coarsen = 10;
    assert_eq!(steps::<2, 1>(&s_map), 0, "SIP, torque map");
}

/// The live statistics a loop process keeps and publishes (`stance_common::wire::stats`): values
/// recorded per tick into windowed histograms, the window's sample made from them and the
/// windows reset, without allocating after
/// start-up. Sending the sample on a real iceoryx2 service is counted apart: iceoryx2 0.10's
/// `Publisher::loan_uninit` (under `send_copy`) boxes one small shared state (`Rc`) per
/// sample, as it does for every sample of the loop's three channels, and the notifier now and
/// then one more (measured here: 1.0 to 1.6 per send); stance's own code allocates nothing.
#[test]
fn the_live_statistics_allocate_nothing_after_start_up() {
    use stance_common::measures::histograms::Recorder;
    use stance_common::wire::role::Role;
    use stance_common::wire::services::{self, Sender};
    use stance_common::wire::stats::{MissEvents, Stats, StatsWindow, Totals};
    let instance = format!("noalloc{}", std::process::id());
    let node = services::node("plant", &instance).unwrap();
    let tx = Sender::<Stats>::new(&node, &instance).unwrap();
    // A subscriber, so the samples are delivered somewhere.
    let rx = services::Receiver::<Stats>::new(&node, &instance).unwrap();
    let mut w = StatsWindow::new(Role::Plant, 0, 1000.0).unwrap();
    let [mut h0, mut h1, mut h2, mut h3] = [
        "end_to_end",
        "torque_hop",
        "wake_lateness",
        "deadline_slack",
    ]
    .map(|n| Recorder::new(n, "", "ns").windowed());
    let mut iterations = Recorder::new("iterations", "", "iterations").windowed();
    let mut misses = MissEvents::default();
    let mut samples = Vec::with_capacity(4096);
    let mut tick = |k: u64, w: &mut StatsWindow, out: &mut Vec<Stats>| {
        for (i, h) in [&mut h0, &mut h1, &mut h2, &mut h3].into_iter().enumerate() {
            h.record(1000 + k * 37 + i as u64);
        }
        iterations.record(k % 7);
        misses.tick(k.is_multiple_of(11));
        let now = stance_common::clock::monotonic_ns();
        if w.due(now) {
            out.push(w.take(
                now,
                &Totals {
                    samples: k,
                    misses: Some(misses.misses),
                    miss_events: Some(misses.events),
                    ..Totals::default()
                },
                &mut [&mut h0, &mut h1, &mut h2, &mut h3],
                Some(&mut iterations),
            ));
        }
    };
    for k in 0..50 {
        tick(k, &mut w, &mut samples);
        std::thread::sleep(std::time::Duration::from_micros(100));
    }
    samples.clear();
    let (_, n) = count(|| {
        for k in 50..2000 {
            tick(k, &mut w, &mut samples);
            std::thread::sleep(std::time::Duration::from_micros(20));
        }
    });
    assert_eq!(n, 0, "allocations while keeping the statistics");
    assert!(samples.len() > 10, "{} windows", samples.len());
    let (_, n) = count(|| {
        for s in &samples {
            tx.send(*s).unwrap();
        }
    });
    // A small constant per sample (iceoryx2's), never growing with the run.
    assert!(
        n >= samples.len() && n <= 2 * samples.len(),
        "{n} allocations for {} samples sent",
        samples.len()
    );
    let mut got = 0;
    while rx.take().unwrap().is_some() {
        got += 1;
    }
    assert!(got > 0, "no stats sample arrived");
}
