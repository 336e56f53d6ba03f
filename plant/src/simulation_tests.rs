//! The plant's tick-by-tick tests (`simulation.rs`).
use super::*;

fn scenario(extra: &str) -> Scenario {
    let text = format!(
        r#"
name = "t"
dt_s = 0.01
duration_s = 1.0
seed = 3
[body]
model = "sip"
mass_kg = 76.0
inertia_kg_m2 = 66.0
com_height_m = 0.87
gravity_m_s2 = 9.8
[controller]
kind = "lqr"
horizon = 10
[controller.lqr]
state_weights = [1.0, 1.0]
input_weights = [1.0]
[initial]
state = [0.01, 0.0]
{extra}
"#
    );
    Scenario::from_toml_str(&text, "t.toml").unwrap()
}

#[test]
fn delays_shift_measurement_and_torque_by_whole_samples() {
    let s = scenario("[delay]\nsensory_ms = 30.0\nmotor_ms = 20.0\n[plant]\ndynamics = \"linear\"");
    let mut p = Plant::<2, 1>::new(&s);
    let mut states = vec![];
    let mut applied = vec![];
    let mut meas = vec![];
    for k in 0..10 {
        let t = p.begin_tick(Some(SVector::from([k as f64])));
        states.push(t.x);
        applied.push(t.applied[0]);
        meas.push(t.y);
        p.end_tick();
    }
    // y_k = x_{k-3} (x_0 before the start).
    for k in 0..10 {
        let src = if k >= 3 { states[k - 3] } else { states[0] };
        assert_eq!(meas[k], src, "k {k}");
    }
    // The command given at tick k answers tick k-1 (value k); applied 2 samples later.
    assert_eq!(&applied[..4], &[0.0, 0.0, 0.0, 1.0]);
    assert_eq!(applied[9], 7.0);
}

/// Closed forms of the activation's response to a step command `c` from rest, per sample
/// with `φ = exp(-δ/τ_a)`: first order `a_k = c (1 - φ^{k+1})`; two stages
/// `a_k = c (1 - φ^{k+1} - (k+1)(1-φ) φ^{k+1})`.
#[test]
fn activation_follows_the_command_as_its_closed_form_says() {
    for order in [1u32, 2] {
        let s = scenario(&format!(
            "[actuation]\nactivation_ms = 40.0\nactivation_order = {order}"
        ));
        let phi = (-0.01f64 / 0.040).exp();
        let mut p = Plant::<2, 1>::new(&s);
        let c = 12.0;
        for k in 0..30i32 {
            let a = p.begin_tick(Some(SVector::from([c]))).applied[0];
            let pk = phi.powi(k + 1);
            let want = if order == 1 {
                c * (1.0 - pk)
            } else {
                c * (1.0 - pk - f64::from(k + 1) * (1.0 - phi) * pk)
            };
            assert!(
                (a - want).abs() < 1e-12,
                "order {order}, k {k}: {a} vs {want}"
            );
            p.end_tick();
        }
    }
}

/// The external disturbance is in the dynamics, not in the applied torque nor the COP's
/// ground torque, and it has the stationary standard deviation it is given (AR(1) with
/// τ = 200 ms at δ = 10 ms, 2·10⁵ samples: the sample std within 3 %).
#[test]
fn the_external_disturbance_has_its_stated_law_and_stays_out_of_the_applied_torque() {
    let s = scenario(
        "[noise]\nexternal_torque_std_nm = [2.0]\nexternal_tau_ms = 200.0\n[plant]\ndynamics = \"linear\"",
    );
    let mut p = Plant::<2, 1>::new(&s);
    let (mut sum2, mut lag1, mut prev, n) = (0.0, 0.0, 0.0, 200_000);
    for k in 0..n {
        let t = p.begin_tick(Some(SVector::from([0.0])));
        assert_eq!(t.applied[0], 0.0);
        let e = t.external[0];
        sum2 += e * e;
        if k > 0 {
            lag1 += e * prev;
        }
        prev = e;
        // Hold the body upright so it does not fall: reset the state each tick.
        p.end_tick();
        p.x = SVector::zeros();
    }
    let sd = (sum2 / n as f64).sqrt();
    assert!((sd - 2.0).abs() < 0.06, "sd {sd}");
    let rho = lag1 / sum2;
    let want = (-0.01f64 / 0.2).exp();
    assert!(
        (rho - want).abs() < 0.01,
        "lag-1 correlation {rho} vs {want}"
    );
}

/// The sensory drift is the measured angle's bias alone (the body held still at zero,
/// no other noise: `y - x` is the drift on the angle, zero on the rate), with its stated
/// stationary standard deviation and lag-1 correlation (AR(1), τ = 2 s at δ = 10 ms,
/// 4·10⁵ samples = 2000 τ: the sample std within 5 %, the correlation within 2·10⁻³).
#[test]
fn the_sensory_drift_biases_the_measured_angle_alone_with_its_stated_law() {
    let s = scenario(
        "[noise]\nsensory_drift_std_rad = [0.002]\nsensory_drift_tau_ms = 2000.0\n[plant]\ndynamics = \"linear\"",
    );
    let mut p = Plant::<2, 1>::new(&s);
    let (mut sum2, mut lag1, mut prev, n) = (0.0, 0.0, 0.0, 400_000);
    for k in 0..n {
        let t = p.begin_tick(Some(SVector::from([0.0])));
        assert_eq!(t.y[1], 0.0, "the rate carries no drift");
        let d = t.y[0];
        sum2 += d * d;
        if k > 0 {
            lag1 += d * prev;
        }
        prev = d;
        p.end_tick();
        p.x = SVector::zeros();
        p.history.iter_mut().for_each(|x| *x = SVector::zeros());
    }
    let sd = (sum2 / n as f64).sqrt();
    assert!((sd - 0.002).abs() < 0.05 * 0.002, "sd {sd}");
    let rho = lag1 / sum2;
    let want = (-0.01f64 / 2.0).exp();
    assert!(
        (rho - want).abs() < 2e-3,
        "lag-1 correlation {rho} vs {want}"
    );
}

/// The second-order drift has the stated stationary standard deviation from the first
/// tick on, and is smoother than the first-order one of the same std and τ: the variance
/// of its increments is far smaller (the closed forms: increments of the first-order drift
/// have variance `2σ²(1-φ)`, of the second-order one `O((1-φ)³)` smaller by about
/// `(1-φ)/2`); τ = 2 s at δ = 10 ms, 4·10⁵ samples, std within 5 %, the first-tick std over
/// 2000 independent plants within 5 %.
#[test]
fn the_second_order_drift_keeps_its_std_and_is_smooth() {
    let text = |order: u32| {
        format!(
            "[noise]\nsensory_drift_std_rad = [0.002]\nsensory_drift_tau_ms = 2000.0\nsensory_drift_order = {order}\n[plant]\ndynamics = \"linear\""
        )
    };
    let mut incr = [0.0; 2];
    for (o, order) in [1u32, 2].into_iter().enumerate() {
        let s = scenario(&text(order));
        let mut p = Plant::<2, 1>::new(&s);
        let (mut sum2, mut prev, n) = (0.0, 0.0, 400_000);
        for k in 0..n {
            let d = p.begin_tick(Some(SVector::from([0.0]))).y[0];
            sum2 += d * d;
            if k > 0 {
                incr[o] += (d - prev) * (d - prev);
            }
            prev = d;
            p.end_tick();
            p.x = SVector::zeros();
            p.history.iter_mut().for_each(|x| *x = SVector::zeros());
        }
        let sd = (sum2 / n as f64).sqrt();
        assert!((sd - 0.002).abs() < 0.05 * 0.002, "order {order}: sd {sd}");
    }
    assert!(incr[1] < 0.05 * incr[0], "increments {incr:?}");
    // The first tick's law (stationary from the start).
    let mut s = scenario(&text(2));
    let mut sum2 = 0.0;
    for seed in 0..2000 {
        s.seed = seed;
        // y = x_0 + d with x_0 = 0.01 rad (the test scenario's initial lean).
        let d = Plant::<2, 1>::new(&s)
            .begin_tick(Some(SVector::from([0.0])))
            .y[0]
            - 0.01;
        sum2 += d * d;
    }
    let sd0 = (sum2 / 2000.0f64).sqrt();
    assert!((sd0 - 0.002).abs() < 0.05 * 0.002, "first-tick sd {sd0}");
}

/// A drift without a time constant is refused, naming the key.
#[test]
fn a_sensory_drift_without_a_time_constant_is_refused() {
    let r = std::panic::catch_unwind(|| scenario("[noise]\nsensory_drift_std_rad = [0.002]"));
    let msg = r.expect_err("accepted").downcast::<String>().unwrap();
    assert!(msg.contains("noise.sensory_drift_tau_ms"), "{msg}");
}

#[test]
fn commands_beyond_the_torque_limit_are_saturated_and_counted() {
    let s = scenario("[plant]\ntorque_limit_nm = [40.0]");
    let mut p = Plant::<2, 1>::new(&s);
    let mut applied = vec![];
    for u in [10.0, 55.0, -70.0, -40.0] {
        applied.push(p.begin_tick(Some(SVector::from([u]))).applied[0]);
        p.end_tick();
    }
    assert_eq!(applied, vec![10.0, 40.0, -40.0, -40.0]);
    assert_eq!(p.saturated(), 2, "-40 is at the limit, not beyond it");
    // The default: 250 N·m per joint.
    let d = Plant::<2, 1>::new(&scenario(""));
    assert_eq!(
        d.limit.limit()[0],
        stance_common::scenario::DEFAULT_TORQUE_LIMIT_NM
    );
}

#[test]
fn nonlinear_and_linear_plants_agree_for_small_motion() {
    let lin = scenario("[plant]\ndynamics = \"linear\"");
    let non = scenario("");
    let mut a = Plant::<2, 1>::new(&lin);
    let mut b = Plant::<2, 1>::new(&non);
    for _ in 0..20 {
        a.begin_tick(Some(SVector::from([-70.0])));
        b.begin_tick(Some(SVector::from([-70.0])));
        a.end_tick();
        b.end_tick();
    }
    // θ ≈ 0.01 rad: sin θ - θ ≈ 1.7e-7 relative effect; RK4 error far below.
    assert!(
        (a.state() - b.state()).amax() < 1e-5,
        "{} vs {}",
        a.state(),
        b.state()
    );
}

#[test]
fn rk4_converges_at_fourth_order() {
    let mk = |n: usize| {
        let s = scenario(&format!("[plant]\nsubsteps = {n}"));
        let mut p = Plant::<2, 1>::new(&s);
        for _ in 0..50 {
            p.begin_tick(Some(SVector::from([-40.0])));
            p.end_tick();
        }
        *p.state()
    };
    let (x1, x2, x4) = (mk(1), mk(2), mk(4));
    let r = (x1 - x2).amax() / (x2 - x4).amax();
    assert!(
        (r - 16.0).abs() < 2.0,
        "error ratio {r}, expected ~16 for RK4"
    );
}
