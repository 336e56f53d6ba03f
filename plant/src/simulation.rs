//! The simulated body under torque, disturbance and measurement noise, with sensory and motor
//! delay.
//!
//! Timing of tick `k` (time `t_k = kδ`), shared by the process and `stance simulate`:
//! 1. [`Plant::begin_tick`] takes the command answering tick `k-1` (or `None` after a deadline
//!    miss: the last command is held), pushes it through the motor delay of `n_m` samples, and
//!    returns the measurement `y_k = x_{k-n_s} + v_k` and the torque `a_k` applied over
//!    `[t_k, t_{k+1})`: `a_k = u_{k-1-n_m}` (one sample of computation, then the motor delay).
//! 2. [`Plant::end_tick`] integrates the body over `[t_k, t_{k+1}]` under `a_k + w_k + e_k`,
//!    with `w_k` the joint disturbance torque of the sample and `e_k` the external one
//!    (zero-order hold).
//!
//! With `[actuation]`, `a_k` is the produced torque: the command leaving the motor delay, plus
//! motor noise, through the activation low-pass (see
//! [`stance_common::scenario::ActuationConfig`]). The COP contains `a_k + w_k` (torques
//! produced at the joints, which the ground pushes back) but not `e_k` (external couples).
//!
//! Random numbers: one ChaCha8 stream from the scenario's seed; per tick, the `nx` measurement
//! normals, then the `nu` joint disturbance normals, then (only when the scenario has them)
//! `nu` external disturbance normals and `nu` motor noise normals, then `nu` sensory drift
//! normals.
//!
//! `[noise] sensory_drift_std_rad`: a slow AR(1) bias `d_k` on each measured joint angle
//! (`y_k[i] += d_k[i]` for the `nu` angles, not the rates), unknown to the estimator.

use nalgebra::{SMatrix, SVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use stance_common::limits::TorqueLimit;
use stance_common::scenario::Dynamics;
use stance_common::{Body, Model, Scenario, discretize};
use std::collections::VecDeque;

/// What the plant shows at the start of a tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tick<const NX: usize, const NU: usize> {
    /// Tick index.
    pub k: u64,
    /// True state `x_k`.
    pub x: SVector<f64, NX>,
    /// Measurement `y_k` (delayed, noisy).
    pub y: SVector<f64, NX>,
    /// Commanded torque applied over the sample, `a_k`.
    pub applied: SVector<f64, NU>,
    /// Joint disturbance torque of the sample, `w_k`.
    pub disturbance: SVector<f64, NU>,
    /// External disturbance (couples on the segments) of the sample, `e_k`, N·m.
    pub external: SVector<f64, NU>,
    /// COP under the joint torque `a_k + w_k` and the external `e_k`, m.
    pub cop_m: f64,
    /// COM of the segments above the ankle, m.
    pub com_m: f64,
}

/// The plant for `NX` states and `NU` inputs.
pub struct Plant<const NX: usize, const NU: usize> {
    model: Model,
    dynamics: Dynamics,
    substeps: usize,
    dt_s: f64,
    ad: SMatrix<f64, NX, NX>,
    bd: SMatrix<f64, NX, NU>,
    x: SVector<f64, NX>,
    /// Past true states x_{k-n_s} .. x_k (front is oldest).
    history: VecDeque<SVector<f64, NX>>,
    /// Commands in the motor pathway (front is the next to apply).
    motor: VecDeque<SVector<f64, NU>>,
    motor_delay: usize,
    held: SVector<f64, NU>,
    /// `[plant] torque_limit_nm`: every command is saturated to it (the muscles cannot give
    /// more), and counted.
    limit: TorqueLimit<NU>,
    process_std: SVector<f64, NU>,
    measurement_std: SVector<f64, NX>,
    /// `[noise.step]`: from tick `.0` on, these standard deviations.
    step: Option<(u64, SVector<f64, NU>, SVector<f64, NX>)>,
    /// External disturbance: stationary standard deviation, AR(1) coefficient, state.
    external_std: SVector<f64, NU>,
    external_phi: f64,
    external: SVector<f64, NU>,
    /// Motor noise: standard deviation and signal-dependent fraction.
    motor_std: SVector<f64, NU>,
    motor_fraction: f64,
    /// Sensory drift: stationary standard deviation, AR(1) coefficient, state.
    drift_std: SVector<f64, NU>,
    drift_phi: f64,
    drift_order: u32,
    /// The first stage's output when there are two.
    drift_stage: SVector<f64, NU>,
    drift: SVector<f64, NU>,
    /// Activation: `φ = exp(-δ/τ_a)` (0: none) and the produced torque.
    activation_phi: f64,
    activation_order: u32,
    /// The first stage's output when there are two.
    stage: SVector<f64, NU>,
    produced: SVector<f64, NU>,
    rng: ChaCha8Rng,
    k: u64,
    current: Option<Tick<NX, NU>>,
    /// A body of another make (an FMU, `stance run --fmu`): it integrates each sample
    /// instead of the scenario's model.
    other_body: Option<Box<dyn ExternalBody<NX, NU>>>,
    /// Why the external body could not go on (a failed step): the run stops there.
    fmu_failure: Option<String>,
}

/// A body stepped by something else than the scenario's equations (an FMU): the torques
/// held over one sample in, the state at its end out (SI, model order).
pub trait ExternalBody<const NX: usize, const NU: usize> {
    /// One sample of `dt_s` under `tau`; `Err` says why the body cannot go on.
    fn step(&mut self, tau: &SVector<f64, NU>, dt_s: f64) -> Result<SVector<f64, NX>, String>;
}

impl<const NX: usize, const NU: usize> Plant<NX, NU> {
    /// [`Plant::new`] with `body` integrating the samples (the scenario's noise, delays,
    /// limits and clock stay the plant's); `body` starts at the scenario's initial state.
    pub fn with_body(scenario: &Scenario, body: Box<dyn ExternalBody<NX, NU>>) -> Self {
        let mut p = Plant::new(scenario);
        p.other_body = Some(body);
        p
    }

    /// The scenario's initial state.
    pub fn initial_state(scenario: &Scenario) -> SVector<f64, NX> {
        SVector::from_column_slice(&scenario.initial_state())
    }

    /// Why the external body stopped the run, if it did.
    pub fn fmu_failure(&self) -> Option<&str> {
        self.fmu_failure.as_deref()
    }

    /// A plant at the scenario's initial state, delays and noise; allocates its buffers.
    ///
    /// # Panics
    /// If `NX`, `NU` are not the scenario model's sizes.
    pub fn new(scenario: &Scenario) -> Self {
        let model = scenario.model();
        assert!(
            model.nx() == NX && model.nu() == NU,
            "plant sizes {NX}/{NU} do not fit {}",
            model.name()
        );
        let (a, b) = model.continuous();
        let d = discretize(&a, &b, scenario.dt_s);
        let (n_s, n_m) = scenario.delay_samples();
        let x0 = SVector::<f64, NX>::from_column_slice(&scenario.initial_state());
        let mut history = VecDeque::with_capacity(n_s + 1);
        for _ in 0..=n_s {
            history.push_back(x0);
        }
        let mut motor = VecDeque::with_capacity(n_m + 1);
        for _ in 0..n_m {
            motor.push_back(SVector::zeros());
        }
        Plant {
            dynamics: scenario.plant.dynamics,
            substeps: scenario.substeps(),
            dt_s: scenario.dt_s,
            ad: SMatrix::from_fn(|i, j| d.a[(i, j)]),
            bd: SMatrix::from_fn(|i, j| d.b[(i, j)]),
            x: x0,
            history,
            motor,
            motor_delay: n_m,
            held: SVector::zeros(),
            limit: TorqueLimit::for_scenario(scenario),
            process_std: SVector::from_column_slice(&scenario.process_torque_std()),
            measurement_std: SVector::from_column_slice(&scenario.measurement_std()),
            step: scenario.noise.step.as_ref().map(|st| {
                (
                    (st.at_s / scenario.dt_s - 1e-9).ceil().max(0.0) as u64,
                    SVector::from_column_slice(&st.process_torque_std_nm),
                    SVector::from_column_slice(&st.measurement_std),
                )
            }),
            external_std: SVector::from_column_slice(&scenario.external_torque_std()),
            external_phi: decay(scenario.noise.external_tau_ms, scenario.dt_s),
            external: SVector::zeros(),
            motor_std: SVector::from_column_slice(&scenario.motor_noise_std()),
            motor_fraction: scenario.actuation.motor_noise_fraction,
            drift_std: SVector::from_column_slice(&scenario.sensory_drift_std()),
            drift_phi: decay(scenario.noise.sensory_drift_tau_ms, scenario.dt_s),
            drift_order: scenario.noise.sensory_drift_order,
            drift_stage: SVector::zeros(),
            drift: SVector::zeros(),
            activation_phi: decay(scenario.actuation.activation_ms, scenario.dt_s),
            activation_order: scenario.actuation.activation_order,
            stage: SVector::zeros(),
            produced: SVector::zeros(),
            rng: ChaCha8Rng::seed_from_u64(scenario.seed),
            k: 0,
            current: None,
            model,
            other_body: None,
            fmu_failure: None,
        }
    }

    /// Commands saturated to `[plant] torque_limit_nm` so far.
    pub fn saturated(&self) -> u64 {
        self.limit.saturated()
    }

    /// The true state now.
    pub fn state(&self) -> &SVector<f64, NX> {
        &self.x
    }

    /// The body has fallen: a joint angle beyond ±90° or a non-finite state. A run stops
    /// there (the models are of quiet standing, not of a fall).
    pub fn fallen(&self) -> bool {
        stance_common::body::fallen(self.x.as_slice(), NU)
    }

    /// Starts tick `k`: takes the command answering tick `k-1` (`None`: missed, hold the last),
    /// and returns what the tick shows. Allocates nothing.
    pub fn begin_tick(&mut self, command: Option<SVector<f64, NU>>) -> Tick<NX, NU> {
        if let Some(u) = command {
            self.held = self.limit.apply(u);
        }
        let command = if self.motor_delay > 0 {
            self.motor.push_back(self.held);
            self.motor.pop_front().unwrap_or(self.held)
        } else {
            self.held
        };
        if let Some((k0, p, m)) = self.step
            && self.k >= k0
        {
            self.process_std = p;
            self.measurement_std = m;
            self.step = None;
        }
        let mut y = self.history[0];
        for i in 0..NX {
            let n: f64 = StandardNormal.sample(&mut self.rng);
            y[i] += self.measurement_std[i] * n;
        }
        let mut w = SVector::<f64, NU>::zeros();
        for i in 0..NU {
            let n: f64 = StandardNormal.sample(&mut self.rng);
            w[i] = self.process_std[i] * n;
        }
        let e = self.external_disturbance();
        let applied = self.actuate(command);
        if self.drift_std.iter().any(|s| *s > 0.0) {
            self.drift_step();
            for i in 0..NU {
                y[i] += self.drift[i];
            }
        }
        let tick = Tick {
            k: self.k,
            x: self.x,
            y,
            applied,
            disturbance: w,
            external: e,
            cop_m: Body::<NX, NU>::cop_under(&self.model, &self.x, &(applied + w), &e),
            com_m: Body::<NX, NU>::com_m(&self.model, &self.x),
        };
        self.current = Some(tick);
        tick
    }

    /// The external disturbance of this tick: AR(1) at its stationary law from the first tick
    /// on. Draws only when the scenario has one.
    fn external_disturbance(&mut self) -> SVector<f64, NU> {
        if self.external_std.iter().all(|s| *s == 0.0) {
            return self.external;
        }
        let (std, phi) = (self.external_std, self.external_phi);
        ar1_step(&mut self.external, &std, phi, self.k == 0, &mut self.rng);
        self.external
    }

    /// One step of the sensory drift. Order 1: AR(1) at its stationary law. Order 2: the
    /// first stage `e` is AR(1) with std `σ₁ = σ (1+φ) / sqrt(1+φ²)`, the drift follows it,
    /// `d_{k+1} = φ d_k + (1-φ) e_k`, whose stationary variance is `σ₁² (1+φ²)/(1+φ)² = σ²`;
    /// the first draw is from the pair's stationary law (`Cov(e, d) = φ σ₁² / (1+φ)`). Draws
    /// `nu` normals per tick (order 1) or `nu` and, on the first tick, `nu` more (order 2).
    fn drift_step(&mut self) {
        let phi = self.drift_phi;
        if self.drift_order == 1 {
            let std = self.drift_std;
            ar1_step(&mut self.drift, &std, phi, self.k == 0, &mut self.rng);
            return;
        }
        let s1 = self.drift_std * ((1.0 + phi) / (1.0 + phi * phi).sqrt());
        if self.k == 0 {
            ar1_step(&mut self.drift_stage, &s1, phi, true, &mut self.rng);
            for i in 0..NU {
                let n: f64 = StandardNormal.sample(&mut self.rng);
                let v1 = s1[i] * s1[i];
                let c = phi * v1 / (1.0 + phi);
                let v = self.drift_std[i] * self.drift_std[i];
                let gain = if v1 > 0.0 { c / v1 } else { 0.0 };
                let rest = if v1 > 0.0 {
                    (v - c * c / v1).max(0.0)
                } else {
                    0.0
                };
                self.drift[i] = gain * self.drift_stage[i] + rest.sqrt() * n;
            }
            return;
        }
        self.drift = self.drift * phi + self.drift_stage * (1.0 - phi);
        ar1_step(&mut self.drift_stage, &s1, phi, false, &mut self.rng);
    }

    /// The torque produced for `command`: motor noise (drawn only when the scenario has
    /// some), then activation.
    fn actuate(&mut self, command: SVector<f64, NU>) -> SVector<f64, NU> {
        let mut c = command;
        if self.motor_std.iter().any(|s| *s > 0.0) || self.motor_fraction > 0.0 {
            for i in 0..NU {
                let n: f64 = StandardNormal.sample(&mut self.rng);
                c[i] += (self.motor_std[i] + self.motor_fraction * command[i].abs()) * n;
            }
        }
        if self.activation_phi > 0.0 {
            let phi = self.activation_phi;
            let input = if self.activation_order == 2 {
                self.stage = self.stage * phi + c * (1.0 - phi);
                self.stage
            } else {
                c
            };
            self.produced = self.produced * phi + input * (1.0 - phi);
        } else {
            self.produced = c;
        }
        self.produced
    }

    /// Ends the tick: integrates over the sample and advances `k`.
    ///
    /// # Panics
    /// If no tick was begun.
    pub fn end_tick(&mut self) {
        let tick = self.current.take().expect("end_tick without begin_tick");
        let tau = tick.applied + tick.disturbance + tick.external;
        self.x = if let Some(f) = self.other_body.as_mut() {
            match f.step(&tau, self.dt_s) {
                Ok(x) => x,
                Err(e) => {
                    self.fmu_failure = Some(e);
                    self.x
                }
            }
        } else {
            self.integrate(&tau)
        };
        // The deque holds x_{k-n_s} .. x_k: drop the oldest, add the newest.
        self.history.pop_front();
        self.history.push_back(self.x);
        self.k += 1;
    }

    /// One sample of the scenario's own body: the discretised linearisation, or RK4.
    fn integrate(&self, tau: &SVector<f64, NU>) -> SVector<f64, NX> {
        let tau = *tau;
        match self.dynamics {
            Dynamics::Linear => self.ad * self.x + self.bd * tau,
            Dynamics::Nonlinear => {
                let h = self.dt_s / self.substeps as f64;
                let mut x = self.x;
                for _ in 0..self.substeps {
                    let k1 = self.model.vector_field(&x, &tau);
                    let k2 = self.model.vector_field(&(x + k1 * (h / 2.0)), &tau);
                    let k3 = self.model.vector_field(&(x + k2 * (h / 2.0)), &tau);
                    let k4 = self.model.vector_field(&(x + k3 * h), &tau);
                    x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
                }
                x
            }
        }
    }
}

/// One step of a stationary AR(1) process per coordinate,
/// `e_{k+1} = φ e_k + sqrt(1-φ²) σ n_k`; the first draw (`first`) is from the stationary law
/// `σ n_0`. Draws `N` normals.
fn ar1_step<const N: usize>(
    e: &mut SVector<f64, N>,
    std: &SVector<f64, N>,
    phi: f64,
    first: bool,
    rng: &mut ChaCha8Rng,
) {
    let (keep, innovation) = if first {
        (0.0, 1.0)
    } else {
        (phi, (1.0 - phi * phi).sqrt())
    };
    for i in 0..N {
        let n: f64 = StandardNormal.sample(rng);
        e[i] = keep * e[i] + innovation * std[i] * n;
    }
}

/// `exp(-δ/τ)` for a time constant in ms (0 for none).
fn decay(tau_ms: f64, dt_s: f64) -> f64 {
    if tau_ms > 0.0 {
        (-dt_s / (tau_ms / 1000.0)).exp()
    } else {
        0.0
    }
}

/// What the plant process advances each tick: the simulated body, or the bare chain's
/// [`NoBody`].
pub trait Simulator<const NX: usize, const NU: usize> {
    /// Starts tick `k` with the command answering tick `k-1` (`None`: hold the last).
    fn begin_tick(&mut self, command: Option<SVector<f64, NU>>) -> Tick<NX, NU>;
    /// Ends the tick.
    fn end_tick(&mut self);
    /// Whether the run must stop here (the body fell).
    fn fallen(&self) -> bool;
    /// Why the body cannot go on, when that is not a fall (an FMU's failed step).
    fn failure(&self) -> Option<&str> {
        None
    }
    /// Commands saturated to the torque limits so far.
    fn saturated(&self) -> u64;
}

impl<const NX: usize, const NU: usize> Simulator<NX, NU> for Plant<NX, NU> {
    fn begin_tick(&mut self, command: Option<SVector<f64, NU>>) -> Tick<NX, NU> {
        Plant::begin_tick(self, command)
    }
    fn end_tick(&mut self) {
        Plant::end_tick(self)
    }
    fn fallen(&self) -> bool {
        Plant::fallen(self)
    }
    fn failure(&self) -> Option<&str> {
        self.fmu_failure()
    }
    fn saturated(&self) -> u64 {
        Plant::saturated(self)
    }
}

/// The bare chain's plant (the benchmark baseline): the same ticks and messages, no body;
/// every value is zero and it never falls.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoBody {
    k: u64,
}

impl<const NX: usize, const NU: usize> Simulator<NX, NU> for NoBody {
    fn begin_tick(&mut self, _command: Option<SVector<f64, NU>>) -> Tick<NX, NU> {
        Tick {
            k: self.k,
            x: SVector::zeros(),
            y: SVector::zeros(),
            applied: SVector::zeros(),
            disturbance: SVector::zeros(),
            external: SVector::zeros(),
            cop_m: 0.0,
            com_m: 0.0,
        }
    }
    fn end_tick(&mut self) {
        self.k += 1;
    }
    fn fallen(&self) -> bool {
        false
    }
    fn saturated(&self) -> u64 {
        0
    }
}

#[cfg(test)]
mod tests {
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
        let s =
            scenario("[delay]\nsensory_ms = 30.0\nmotor_ms = 20.0\n[plant]\ndynamics = \"linear\"");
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
}
