//! The loop's per-tick step code allocates nothing after start-up: plant tick, Kalman update
//! with delay prediction, MPC / LQR / PID control, for both model sizes, with delays and noise;
//! the plant's fallback law on missed ticks; rows recorded into a spooled table (whose helper
//! thread writes them to disk meanwhile: the count is per thread, the loop's).
#![allow(missing_docs)]

#[path = "../../controller/tests/alloc_counter/mod.rs"]
mod alloc_counter;

use alloc_counter::{Counting, count};
use stance_common::Scenario;
use stance_common::table::{LiveTable, RowSink};
use stance_controller::policy::Policy;
use stance_estimator::{DelayKalman, Filtering};
use stance_plant::Plant;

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
    let gain = stance_controller::setup::fallback_gain::<NX, NU>(&sf).unwrap();
    let fallback = stance_plant::Fallback::<NX, NU>::new(&sf.fallback, gain);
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
    let mut cmd = None;
    // Warm up: the first solve is cold, buffers fill.
    for k in 0..5u64 {
        let t = plant.begin_tick(cmd);
        let out = est.update(k, &t.y, &t.applied);
        let (u, _) = policy.compute(&out.control);
        est.record_command(k, u);
        cmd = Some(u);
        plant.end_tick();
    }
    let (_, n) = count(|| {
        for k in 5..60u64 {
            let t = plant.begin_tick(cmd);
            let out = est.update(k, &t.y, &t.applied);
            let (u, _) = policy.compute(&out.control);
            est.record_command(k, u);
            // Every fourth tick is a miss: the plant's fallback law sets the torque.
            cmd = if k % 4 == 0 {
                fallback.command(1, &t.y)
            } else {
                Some(u)
            };
            row[0] = k as f64;
            row[1..1 + NX].copy_from_slice(t.x.as_slice());
            row[1 + NX..1 + NX + NU].copy_from_slice(u.as_slice());
            table.push(&row[..1 + NX + NU]);
            plant.end_tick();
            assert!(!plant.fallen());
            std::thread::sleep(std::time::Duration::from_micros(200));
        }
    });
    // The spooler wrote the rows while the loop ran.
    assert_eq!(table.finish().unwrap(), 55);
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
