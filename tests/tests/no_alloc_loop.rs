//! The loop's per-tick step code allocates nothing after start-up: plant tick, Kalman update
//! with delay prediction, MPC / LQR / PID control, for both model sizes, with delays and noise.
#![allow(missing_docs)]

#[path = "../../controller/tests/alloc_counter/mod.rs"]
mod alloc_counter;

use alloc_counter::{Counting, count};
use stance_common::Scenario;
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
            cmd = Some(u);
            plant.end_tick();
        }
    });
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
}
