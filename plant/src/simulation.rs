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
    /// The centre of pressure under the torques `tau` at the state now, m, when the body
    /// gives it (`None`: the plant computes it with the scenario's body).
    fn cop_m(&mut self, _tau: &SVector<f64, NU>) -> Result<Option<f64>, String> {
        Ok(None)
    }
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
        let cop_m = self.body_cop(&(applied + w), &e);
        let tick = Tick {
            k: self.k,
            x: self.x,
            y,
            applied,
            disturbance: w,
            external: e,
            cop_m,
            com_m: Body::<NX, NU>::com_m(&self.model, &self.x),
        };
        self.current = Some(tick);
        tick
    }

    /// The COP under the foot's torque `u` and the external torque `e`: the external body's
    /// when it gives one (it sees their sum), else the scenario's body's.
    fn body_cop(&mut self, u: &SVector<f64, NU>, e: &SVector<f64, NU>) -> f64 {
        if let Some(b) = self.other_body.as_mut() {
            match b.cop_m(&(u + e)) {
                Ok(Some(c)) => return c,
                Ok(None) => {}
                Err(err) => self.fmu_failure = Some(err),
            }
        }
        Body::<NX, NU>::cop_under(&self.model, &self.x, u, e)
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

#[cfg(test)]
#[path = "simulation_tests.rs"]
mod tests;
