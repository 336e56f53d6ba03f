//! The delay-compensated Kalman estimator against the truth of the plant it observes.
#![allow(missing_docs)]

use nalgebra::{SMatrix, SVector};
use stance_common::Scenario;
use stance_controller::policy::Policy;
use stance_estimator::{DelayKalman, Filtering};
use stance_plant::Plant;

fn scenario(noise: &str, delay: &str, dynamics: &str) -> Scenario {
    let text = format!(
        r#"
name = "kalman"
dt_s = 0.01
duration_s = 5.0
seed = 42
[body]
model = "sip"
mass_kg = 76.0
inertia_kg_m2 = 66.0
com_height_m = 0.87
gravity_m_s2 = 9.8
[controller]
kind = "lqg"
horizon = 10
[controller.lqr]
state_weights = [1000.0, 10.0]
input_weights = [0.001]
[initial]
state_deg = [2.0, -1.0]
[plant]
dynamics = "{dynamics}"
{noise}
{delay}
"#
    );
    Scenario::from_toml_str(&text, "kalman.toml").unwrap()
}

#[test]
fn with_noise_off_the_delay_compensated_estimate_is_the_true_state() {
    let s = scenario("", "[delay]\nsensory_ms = 40.0\nmotor_ms = 20.0", "linear");
    let (n_s, n_m) = s.delay_samples();
    assert_eq!((n_s, n_m), (4, 2));
    let mut plant = Plant::<2, 1>::new(&s);
    let mut est = DelayKalman::<2, 1>::new(&s, Filtering::Kalman).unwrap();
    let mut policy = Policy::<2, 1>::new(&s, s.dt_s, 10).unwrap();
    let n = 400;
    let mut truth = Vec::new();
    let mut now = Vec::new();
    let mut control = Vec::new();
    let mut cmd = None;
    for k in 0..n as u64 {
        let t = plant.begin_tick(cmd);
        truth.push(t.x);
        let out = est.update(k, &t.y, &t.applied);
        now.push(out.now);
        control.push(out.control);
        let (u, _) = policy.compute(&out.control);
        est.record_command(k, u);
        cmd = Some(u);
        plant.end_tick();
    }
    // The loop is closed on the prediction and the body actually moves.
    assert!(
        truth[0][0].abs() > 0.03 && truth[n - 1][0].abs() < 1e-3,
        "{} → {}",
        truth[0][0],
        truth[n - 1][0]
    );
    for k in (n_s + 1)..(n - 1 - n_m) {
        let e_now = (now[k] - truth[k]).amax();
        let e_ctl = (control[k] - truth[k + 1 + n_m]).amax();
        assert!(e_now <= 1e-12, "tick {k}: |x̂_k|k - x_k| = {e_now:e}");
        assert!(
            e_ctl <= 1e-12,
            "tick {k}: |x̂_k+1+n_m|k - x_k+1+n_m| = {e_ctl:e}"
        );
    }
}

#[test]
fn with_noise_on_the_error_covariance_matches_the_dare() {
    // Linear plant (the filter's own model), disturbance torque and measurement noise on,
    // LQG closing the loop. Over 200 000 samples the sample covariance of x_j - x̂_{j|j}
    // matches the DARE's (I - K) P. Tolerance: 6 % on each variance and 0.06 on the
    // correlation; with error autocorrelation times of tens of samples, the effective sample
    // count is ~5 000 and one standard error of a variance estimate is ~2 %.
    let s = scenario(
        "[noise]\nprocess_torque_std_nm = [3.0]\nmeasurement_std = [0.002, 0.01]",
        "[delay]\nsensory_ms = 30.0",
        "linear",
    );
    let (n_s, _) = s.delay_samples();
    let mut plant = Plant::<2, 1>::new(&s);
    let mut est = DelayKalman::<2, 1>::new(&s, Filtering::Kalman).unwrap();
    let mut policy = Policy::<2, 1>::new(&s, s.dt_s, 10).unwrap();
    let n = 200_000;
    let warm = 1000;
    let mut truth: Vec<SVector<f64, 2>> = Vec::with_capacity(n);
    let mut sum = SMatrix::<f64, 2, 2>::zeros();
    let mut count = 0.0;
    let mut cmd = None;
    for k in 0..n as u64 {
        let t = plant.begin_tick(cmd);
        truth.push(t.x);
        let out = est.update(k, &t.y, &t.applied);
        if k as usize >= warm {
            let e = truth[k as usize - n_s] - out.delayed;
            sum += e * e.transpose();
            count += 1.0;
        }
        let (u, _) = policy.compute(&out.control);
        est.record_command(k, u);
        cmd = Some(u);
        plant.end_tick();
    }
    let sample = sum / count;
    let theory = est.filtered_covariance();
    for i in 0..2 {
        let rel = (sample[(i, i)] - theory[(i, i)]).abs() / theory[(i, i)];
        assert!(
            rel < 0.06,
            "variance {i}: sample {:e} vs DARE {:e} ({:.1} %)",
            sample[(i, i)],
            theory[(i, i)],
            rel * 100.0
        );
    }
    let corr = |m: &SMatrix<f64, 2, 2>| m[(0, 1)] / (m[(0, 0)] * m[(1, 1)]).sqrt();
    assert!(
        (corr(&sample) - corr(&theory)).abs() < 0.06,
        "correlation {} vs {}",
        corr(&sample),
        corr(&theory)
    );
    // The gain actually filters: not the identity, not zero.
    let k = est.gain();
    assert!(k[(0, 0)] > 0.01 && k[(0, 0)] < 0.99, "K = {k}");
}

#[test]
fn a_perfect_channel_beside_a_noisy_one_is_trusted_and_the_loop_holds() {
    // θ measured exactly, θ̇ with noise: the filter DARE needs V ≻ 0, so the exact channel gets
    // 1e-3 of the noisy one's deviation; its filtered gain is then within 1e-3 of 1, and the
    // loop balances as with a plain LQR on the exact angle.
    let s = scenario(
        "[noise]\nprocess_torque_std_nm = [2.0]\nmeasurement_std = [0.0, 0.01]",
        "",
        "nonlinear",
    );
    let est = DelayKalman::<2, 1>::new(&s, Filtering::Kalman).unwrap();
    let k = est.gain();
    assert!((k[(0, 0)] - 1.0).abs() < 1e-3, "K = {k}");
    assert!(k[(1, 1)] < 0.9, "the noisy channel is filtered: K = {k}");
    let mut plant = Plant::<2, 1>::new(&s);
    let mut est = DelayKalman::<2, 1>::new(&s, Filtering::Kalman).unwrap();
    let mut policy = Policy::<2, 1>::new(&s, s.dt_s, 10).unwrap();
    let mut cmd = None;
    for k in 0..500u64 {
        let t = plant.begin_tick(cmd);
        let out = est.update(k, &t.y, &t.applied);
        assert!(out.control.iter().all(|v| v.is_finite()));
        let (u, _) = policy.compute(&out.control);
        est.record_command(k, u);
        cmd = Some(u);
        plant.end_tick();
    }
    assert!(plant.state()[0].abs() < 0.01, "θ = {}", plant.state()[0]);
}

#[test]
fn an_absurd_measurement_is_gated_and_the_filter_never_stays_non_finite() {
    let s = scenario(
        "[noise]\nprocess_torque_std_nm = [2.0]\nmeasurement_std = [0.001, 0.01]",
        "",
        "nonlinear",
    );
    let mut plant = Plant::<2, 1>::new(&s);
    let mut est = DelayKalman::<2, 1>::new(&s, Filtering::Kalman).unwrap();
    let mut policy = Policy::<2, 1>::new(&s, s.dt_s, 10).unwrap();
    let mut cmd = None;
    for k in 0..400u64 {
        let t = plant.begin_tick(cmd);
        // Tick 100: one absurd but finite sample (what a glitching sensor or program sends);
        // ticks 200-209: a run of them, longer than the gate's patience.
        let y = match k {
            100 => SVector::from([-f64::MAX, 0.0]),
            200..210 => SVector::from([1e20, 0.0]),
            _ => t.y,
        };
        let out = est.update(k, &y, &t.applied);
        if !(200..210).contains(&k) {
            assert!(
                out.control.iter().all(|v| v.is_finite()),
                "tick {k}: {out:?}"
            );
        }
        let (u, _) = policy.compute(&out.control);
        est.record_command(k, u);
        cmd = Some(u);
        plant.end_tick();
    }
    // The single sample was gated (the filter predicted over it). Of the run of ten, five
    // were gated, then the filter started again from one (after REINIT_AFTER refusals the
    // measurement wins); the sane ones after it restarted it once more. The torque limits held
    // the commands of those few ticks, and the body is balanced at the end.
    assert!(est.gated() >= 6, "gated {}", est.gated());
    assert!(est.reinitialised() >= 1);
    assert!(plant.state()[0].abs() < 0.05, "θ = {}", plant.state()[0]);
}

#[test]
fn any_received_sequence_number_is_safe_with_overflow_checks_on() {
    // The tests build with overflow checks (the dev profile): a sequence number anywhere in
    // u64 must not panic the estimator's arithmetic, with a motor delay to index by.
    let s = scenario("", "[delay]\nsensory_ms = 20.0\nmotor_ms = 30.0", "linear");
    let mut est = DelayKalman::<2, 1>::new(&s, Filtering::Kalman).unwrap();
    let y = SVector::from([0.01, 0.0]);
    let a = SVector::from([0.0]);
    for k in [0, 1, 1 << 63, (1 << 63) + 1, u64::MAX - 1, u64::MAX] {
        est.record_command(k, SVector::from([1.0]));
        let out = est.update(k, &y, &a);
        assert!(out.control.iter().all(|v| v.is_finite()), "seq {k}");
    }
}
