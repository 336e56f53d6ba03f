//! The closed form against the step code it stands for: the state-space loop against
//! `stance simulate`'s plant, estimator and controller (a deterministic run, to 1e-9), each
//! transfer against the state-space loop's impulse response (to 1e-9), and the spectrum
//! against the periodogram of long simulated runs with every noise source (to five of the
//! estimate's own standard errors).

use super::*;
use nalgebra::SVector;
use stance_common::scenario::Dynamics;
use stance_loop::launcher::simulate;

fn template() -> Scenario {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scenarios/quiet-standing.toml"
    );
    Scenario::load(std::path::Path::new(path)).unwrap()
}

/// quiet-standing with every source of the plant switched on, the linearised body.
fn every_source() -> Scenario {
    let mut s = template();
    s.plant.dynamics = Dynamics::Linear;
    s.noise.process_torque_std_nm = vec![0.3, 0.2];
    s.actuation.motor_noise_std_nm = vec![0.5, 0.3];
    s.noise.sensory_drift_std_rad = vec![3e-4, 1e-4];
    s.noise.sensory_drift_tau_ms = 5000.0;
    s.noise.sensory_drift_order = 2;
    s
}

/// The COP at upright under no torque (the foot's own weight ahead of the ankle).
fn cop_at_rest(s: &Scenario) -> f64 {
    let model = s.model();
    let (x, u) = (SVector::<f64, 4>::zeros(), SVector::<f64, 2>::zeros());
    Body::<4, 2>::cop_under(&model, &x, &u, &u)
}

#[test]
fn the_state_space_loop_is_the_step_codes() {
    // quiet-standing from a lean of 1e-3 rad at the ankle and -5e-4 at the hip, with a sensory
    // drift: the real plant, estimator and LQG controller against ClosedLoop::tick from the
    // same start over 2000 ticks, the plant's own draws of every tick (joint and external
    // disturbance, measurement noise and drift) handed to the state-space loop.
    let mut s = template();
    s.plant.dynamics = Dynamics::Linear;
    s.initial.state = Some(vec![1e-3, -5e-4, 0.0, 0.0]);
    s.noise.process_torque_std_nm = vec![0.3, 0.2];
    s.noise.sensory_drift_std_rad = vec![1e-4, 3e-5];
    s.noise.sensory_drift_order = 2;
    let cl = ClosedLoop::new(&s).unwrap();
    let mut real = Vec::new();
    let done = simulate::step::<4, 2>(&s, 2000, |st| real.push(*st.tick)).unwrap();
    // The innovation gate (a measurement 100 σ off the prediction is refused) is not linear,
    // and not in the closed form: this run must not reach it.
    assert_eq!(
        done.parts.1.gated(),
        0,
        "the estimator refused measurements"
    );
    let c0 = cop_at_rest(&s);
    let mut v = cl.initial_state(&s.initial_state(), real[0].y.as_slice());
    let mut worst_x: f64 = 0.0;
    let mut worst_cop: f64 = 0.0;
    let peak = real
        .iter()
        .map(|t| (t.cop_m - c0).abs())
        .fold(0.0, f64::max);
    for (k, t) in real.iter().enumerate() {
        let delayed = real[k.saturating_sub(cl.n_s)].x;
        let mut inputs = Inputs::zeros(4, 2);
        for i in 0..4 {
            inputs.measurement[i] = t.y[i] - delayed[i];
        }
        for i in 0..2 {
            inputs.torque[i] = t.disturbance[i];
            inputs.external[i] = t.external[i];
        }
        let (next, c) = cl.tick(&v, &inputs);
        for i in 0..4 {
            worst_x = worst_x.max((v[i] - t.x[i]).abs());
        }
        worst_cop = worst_cop.max((c - (t.cop_m - c0)).abs());
        v = next;
    }
    assert!(peak > 1e-4, "the run sways: COP peak {peak}");
    assert!(worst_x < 1e-12, "state: {worst_x:e}");
    // The COP is the body's exact one, the state-space's its linearisation: at mrad the
    // difference is of second order (~1e-5 of the peak at most).
    assert!(worst_cop < 1e-4 * peak, "COP: {worst_cop:e} of {peak:e}");
}

/// `Σ_t h_t e^{-iωt}` of the COP of the state-space loop after a unit impulse at `entry`.
fn impulse_transfer(cl: &ClosedLoop, entry: Entry, omegas: &[f64], ticks: usize) -> Vec<C64> {
    let mut v = DVector::zeros(cl.state_dim());
    let quiet = Inputs::zeros(4, 2);
    let mut h = Vec::with_capacity(ticks);
    for t in 0..ticks {
        let inputs = if t == 0 {
            entry.unit(4, 2)
        } else {
            quiet.clone()
        };
        let (next, c) = cl.tick(&v, &inputs);
        h.push(c);
        v = next;
    }
    let tail = h[ticks - 100..].iter().map(|c| c.abs()).fold(0.0, f64::max);
    let peak = h.iter().map(|c| c.abs()).fold(0.0, f64::max);
    assert!(
        tail < 1e-13 * peak,
        "{entry:?}: the response has not decayed ({tail:e})"
    );
    omegas
        .iter()
        .map(|w| {
            h.iter()
                .enumerate()
                .map(|(t, c)| C64::from_polar(*c, -w * t as f64))
                .sum()
        })
        .collect()
}

#[test]
fn each_transfer_is_the_impulse_response_of_the_state_space_loop() {
    let s = every_source();
    let cl = ClosedLoop::new(&s).unwrap();
    assert!(cl.spectral_radius() < 1.0, "{}", cl.spectral_radius());
    let omegas: Vec<f64> = [0.05, 0.3, 1.0, 2.5, 7.0, 20.0]
        .iter()
        .map(|f_hz| 2.0 * std::f64::consts::PI * f_hz * s.dt_s)
        .collect();
    let entries = [
        Entry::Torque(0),
        Entry::Torque(1),
        Entry::External(0),
        Entry::External(1),
        Entry::Motor(0),
        Entry::Motor(1),
        Entry::Measurement(0),
        Entry::Measurement(1),
        Entry::Measurement(2),
        Entry::Measurement(3),
        Entry::Drift(0),
        Entry::Drift(1),
    ];
    for e in entries {
        let from_ticks = impulse_transfer(&cl, e, &omegas, 20_000);
        let top = from_ticks.iter().map(|h| h.norm()).fold(0.0, f64::max);
        for (w, h) in omegas.iter().zip(&from_ticks) {
            let closed = cl.transfer(e, *w).unwrap();
            assert!(
                (closed - h).norm() < 1e-9 * top,
                "{e:?} at ω = {w}: closed form {closed} against the impulse response's {h}"
            );
        }
    }
}

/// The Hann-tapered periodogram of one segment, at bins 1.. below `omega_max`.
fn segment_periodogram(x: &[f64], omega_max: f64) -> Vec<f64> {
    periodogram(x, omega_max).0
}

#[test]
fn the_spectrum_is_the_periodogram_of_the_simulated_loop() {
    // Every noise source of the plant, through the real step code (the linearised body, so
    // that the only difference left is chance): 8 runs of 600 s, Welch's average of
    // Hann-tapered periodograms of 4096-sample segments, in 10 bands from 0.1 to 5 Hz.
    let base = every_source();
    let seg = 4096;
    let omega_max = 2.0 * std::f64::consts::PI * 5.0 * base.dt_s;
    let bins = fourier_bins(seg, omega_max).count();
    let mut sum = vec![0.0; bins];
    let mut segments = 0usize;
    for seed in 0..8u64 {
        let mut s = base.clone();
        s.seed = 100 + seed;
        s.duration_s = 600.0;
        let mut cop = Vec::new();
        simulate::step::<4, 2>(&s, s.samples(), |st| cop.push(st.tick.cop_m)).unwrap();
        // The first 20 s are the start's transient.
        for chunk in cop[2000..].chunks_exact(seg) {
            for (a, p) in sum.iter_mut().zip(segment_periodogram(chunk, omega_max)) {
                *a += p;
            }
            segments += 1;
        }
    }
    let cl = ClosedLoop::new(&base).unwrap();
    let model = cl.psd_at_bins(seg, omega_max).unwrap();
    let hz = |j: usize| (j + 1) as f64 / (seg as f64 * base.dt_s);
    let edges: Vec<f64> = (0..=10)
        .map(|i| 0.1 * 50f64.powf(i as f64 / 10.0))
        .collect();
    for b in edges.windows(2) {
        let idx: Vec<usize> = (0..bins)
            .filter(|j| hz(*j) >= b[0] && hz(*j) < b[1])
            .collect();
        let sim = idx.iter().map(|j| sum[*j] / segments as f64).sum::<f64>();
        let closed = idx.iter().map(|j| model[*j]).sum::<f64>();
        // Each bin's average over the segments has a relative standard error of
        // 1/sqrt(segments); neighbouring Hann bins are correlated, so a band of n bins
        // counts as n/2 independent ones.
        let se = (2.0 / (idx.len() as f64 * segments as f64)).sqrt();
        let r = sim / closed;
        assert!(
            (r - 1.0).abs() < 5.0 * se,
            "band {:.2}-{:.2} Hz: simulated / closed form = {r:.4} (5 standard errors: {:.4})",
            b[0],
            b[1],
            5.0 * se
        );
    }
}

#[test]
fn an_unstable_loop_has_no_spectrum_and_its_body_falls() {
    // A slow muscle against a stiff controller: the loop the LQ gain was not designed for
    // (the activation is unknown to it) is unstable.
    let mut s = template();
    s.actuation.activation_ms = 400.0;
    if let Some(w) = s.controller.lqr.as_mut() {
        for r in &mut w.input_weights {
            *r *= 1e-3;
        }
    }
    let cl = ClosedLoop::new(&s).unwrap();
    assert!(cl.spectral_radius() > 1.0, "{}", cl.spectral_radius());
    assert!(cl.psd_at_bins(6000, 1.0).is_none());
    let mut cop = Vec::new();
    let done = simulate::step::<4, 2>(&s, s.samples(), |st| cop.push(st.tick.cop_m)).unwrap();
    assert!(done.fell_at_s.is_some(), "the body stands");
    // The template itself is stable, and stands.
    let cl = ClosedLoop::new(&template()).unwrap();
    assert!(cl.spectral_radius() < 1.0);
}

#[test]
fn a_nonlinear_template_is_refused_naming_the_field() {
    let mut s = template();
    s.controller.kind = ControllerKind::Mpc;
    let e = ClosedLoop::new(&s).unwrap_err();
    assert!(
        e.message.contains("[controller] kind = Mpc"),
        "{}",
        e.message
    );
    let mut s = template();
    s.actuation.motor_noise_fraction = 0.1;
    let e = ClosedLoop::new(&s).unwrap_err();
    assert!(
        e.message.contains("motor_noise_fraction = 0.1"),
        "{}",
        e.message
    );
}
