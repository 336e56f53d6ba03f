//! Scenario files (TOML): one experiment per file.
//!
//! Every key is SI unless its name says otherwise (`_deg`, `_ms`); unknown keys are refused.
//! [`Scenario::load`] parses and validates; every refusal names the file, the key, the value
//! and what was expected. See `docs/scenarios.md` for the full key reference.

use crate::body::{AnkleHip, Foot, Model, Sip};
use crate::cost::{CostSpec, Term, TermKind};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Longest horizon (stages) a scenario may ask for.
pub const MAX_HORIZON: usize = 1000;
/// Longest sensory or motor delay, in samples, the delay buffers hold.
pub const MAX_DELAY_SAMPLES: usize = 256;

/// Why a scenario was refused.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("{file}: cannot read the scenario: {source}")]
    Read {
        /// The path as given.
        file: String,
        /// What the OS said.
        #[source]
        source: std::io::Error,
    },
    /// Not TOML, or not of the scenario's shape (unknown key, wrong type, missing key).
    #[error("{file}: {message}")]
    Parse {
        /// The path as given.
        file: String,
        /// The parser's account, with line, column and key.
        message: String,
    },
    /// A key has a value outside what it accepts.
    #[error("{file}: `{key}` = {value}: expected {expected}")]
    Invalid {
        /// The path as given.
        file: String,
        /// Dotted key path, e.g. `cost[2].power`.
        key: String,
        /// The value found.
        value: String,
        /// What the key accepts.
        expected: String,
    },
}

/// A whole scenario.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name, used for run directories.
    pub name: String,
    /// What the experiment is and where it comes from in the thesis.
    #[serde(default)]
    pub description: String,
    /// Sampling interval δ, s.
    pub dt_s: f64,
    /// Simulated duration, s.
    pub duration_s: f64,
    /// Seed of every random number in the run.
    #[serde(default)]
    pub seed: u64,
    /// The body model and its parameters.
    pub body: BodyConfig,
    /// Which controller, and the solver settings.
    pub controller: ControllerConfig,
    /// Stage cost terms.
    #[serde(default)]
    pub cost: Vec<CostTermConfig>,
    /// Optional terminal cost (erratum 4).
    #[serde(default)]
    pub terminal: Option<TerminalConfig>,
    /// Initial state.
    pub initial: InitialConfig,
    /// Process and measurement noise.
    #[serde(default)]
    pub noise: NoiseConfig,
    /// Sensory and motor delays.
    #[serde(default)]
    pub delay: DelayConfig,
    /// How the plant integrates the body.
    #[serde(default)]
    pub plant: PlantConfig,
    /// Real-time settings: deadline margin and budget, per-process scheduling.
    #[serde(default)]
    pub realtime: RealtimeConfig,
    /// What the plant applies while no torque arrives (a dead or late controller).
    #[serde(default)]
    pub fallback: FallbackConfig,
}

/// The plant's own law while torques are missing.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum FallbackKind {
    /// Keep applying the last torque received.
    #[default]
    Hold,
    /// Apply zero torque.
    Zero,
    /// An LQR law `u = -K y` on the plant's own (sensory-delayed, noisy) measurement.
    Lqr,
}

/// `[fallback]`: what the plant applies when the torque answering a tick is missing.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FallbackConfig {
    /// `hold` (default), `zero` or `lqr`.
    #[serde(default)]
    pub kind: FallbackKind,
    /// Consecutive missed ticks during which the last torque is still held before `zero` or
    /// `lqr` takes over (0: from the first miss).
    #[serde(default = "default_after_misses")]
    pub after_misses: u32,
    /// Weights of the `lqr` fallback's DARE (default: `[controller.lqr]`).
    #[serde(default)]
    pub lqr: Option<QuadraticWeights>,
}

fn default_after_misses() -> u32 {
    1
}

impl Default for FallbackConfig {
    fn default() -> Self {
        FallbackConfig {
            kind: FallbackKind::Hold,
            after_misses: default_after_misses(),
            lqr: None,
        }
    }
}

impl Scenario {
    /// The weights of the `lqr` fallback: `[fallback.lqr]`, else `[controller.lqr]`.
    pub fn fallback_weights(&self) -> Option<&QuadraticWeights> {
        self.fallback.lqr.as_ref().or(self.controller.lqr.as_ref())
    }
}

/// Scheduling of one process (all optional; refused settings are a warning, not a failure).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct ProcessRt {
    /// CPUs to pin the process to.
    #[serde(default)]
    pub cpus: Option<Vec<usize>>,
    /// SCHED_FIFO priority (1-99); none keeps the default scheduler.
    #[serde(default)]
    pub fifo_priority: Option<i32>,
}

/// Real-time settings.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RealtimeConfig {
    /// The controller's deadline for tick k is `t_{k+1} - margin_ms` (real-time mode).
    #[serde(default = "default_margin_ms")]
    pub margin_ms: f64,
    /// Budget the Newton iterations against that deadline (real-time mode).
    #[serde(default = "yes")]
    pub budget: bool,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)` in every process.
    #[serde(default)]
    pub lock_memory: bool,
    /// Hold `/dev/cpu_dma_latency` at 0 in every process (as cyclictest does).
    #[serde(default)]
    pub dma_latency_zero: bool,
    /// Benchmarking aid: busy work added to every Newton iteration, µs (0 = none).
    #[serde(default)]
    pub synthetic_iteration_load_us: f64,
    /// Plant scheduling.
    #[serde(default)]
    pub plant: ProcessRt,
    /// Estimator scheduling.
    #[serde(default)]
    pub estimator: ProcessRt,
    /// Controller scheduling.
    #[serde(default)]
    pub controller: ProcessRt,
}

fn default_margin_ms() -> f64 {
    0.1
}
fn yes() -> bool {
    true
}

impl Default for RealtimeConfig {
    fn default() -> Self {
        RealtimeConfig {
            margin_ms: default_margin_ms(),
            budget: true,
            lock_memory: false,
            dma_latency_zero: false,
            synthetic_iteration_load_us: 0.0,
            plant: ProcessRt::default(),
            estimator: ProcessRt::default(),
            controller: ProcessRt::default(),
        }
    }
}

/// Which equations the plant integrates.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum Dynamics {
    /// The nonlinear equations of motion, RK4 with sub-steps.
    #[default]
    Nonlinear,
    /// The linearisation about upright, stepped exactly with the discretised matrices (what the
    /// thesis simulates; estimator and plant then share one model).
    Linear,
}

/// Plant settings.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct PlantConfig {
    /// Nonlinear (default) or linear body.
    #[serde(default)]
    pub dynamics: Dynamics,
    /// RK4 sub-steps per sample (default: enough for a step of at most 1 ms).
    #[serde(default)]
    pub substeps: Option<usize>,
}

/// Per-joint PID on the estimate: `u_i = -(kp_i q_i + ki_i ∫q_i dt + kd_i q̇_i)`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PidConfig {
    /// Proportional gains, N·m/rad, one per input (joint).
    pub kp_nm_per_rad: Vec<f64>,
    /// Integral gains, N·m/(rad·s), one per input.
    pub ki_nm_per_rad_s: Vec<f64>,
    /// Derivative gains, N·m·s/rad, one per input.
    pub kd_nm_s_per_rad: Vec<f64>,
}

/// The body model, by `model = "..."`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(tag = "model", rename_all = "snake_case", deny_unknown_fields)]
pub enum BodyConfig {
    /// Single inverted pendulum (chapter 4).
    Sip {
        /// Body mass above the ankles, kg.
        mass_kg: f64,
        /// Moment of inertia about the ankle axis, kg·m².
        inertia_kg_m2: f64,
        /// COM height over the ankle axis, m.
        com_height_m: f64,
        /// Gravitational acceleration, m/s².
        gravity_m_s2: f64,
    },
    /// Ankle-hip double pendulum (chapter 6); with `[body.foot]`, the COP model of chapter 7.
    AnkleHip {
        /// Total body mass M, kg.
        mass_kg: f64,
        /// Body height L, m.
        height_m: f64,
        /// Gravitational acceleration, m/s².
        gravity_m_s2: f64,
        /// Leg mass as a fraction of M (chapter 6: 1/3).
        leg_mass_fraction: f64,
        /// Trunk mass as a fraction of M (chapter 6: 2/3, chapter 7: 13/20).
        trunk_mass_fraction: f64,
        /// Leg COM height over the ankle as a fraction of L (0.424).
        leg_com_fraction: f64,
        /// Leg length, ankle to hip, as a fraction of L (0.53).
        leg_length_fraction: f64,
        /// Trunk COM distance over the hip as a fraction of L (the thesis's L2 = 0.47).
        trunk_com_fraction: f64,
        /// Leg inertia about its COM, kg·m² (Table 6.1: 60; erratum 8).
        leg_inertia_kg_m2: f64,
        /// Trunk inertia about its COM, kg·m² (Table 6.1: 45).
        trunk_inertia_kg_m2: f64,
        /// The foot (chapter 7).
        #[serde(default)]
        foot: Option<FootConfig>,
    },
}

/// The foot of chapter 7.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FootConfig {
    /// Foot mass as a fraction of M (1/60).
    pub mass_fraction: f64,
    /// Ankle axis height over the ground as a fraction of L.
    pub ankle_height_fraction: f64,
    /// Foot COM ahead of the ankle as a fraction of L.
    pub com_forward_fraction: f64,
}

/// Which controller closes the loop.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// Newton-KKT model predictive control on the stage cost.
    #[default]
    Mpc,
    /// Infinite-horizon LQR on the true (delayed-compensated) state estimate, no filtering.
    Lqr,
    /// LQR on the Kalman estimate.
    Lqg,
    /// Peterka-style PID on the estimate.
    Pid,
    /// The thesis's chapter 4 law: the MPC's first torque tabulated over Table 4.2's grid
    /// (`stance torque-map`) and interpolated bilinearly; a live solve off the grid. SIP only.
    Map,
}

/// Controller and solver settings.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    /// Which controller.
    #[serde(default)]
    pub kind: ControllerKind,
    /// Horizon N, stages.
    pub horizon: usize,
    /// Cap on Newton iterations per solve.
    #[serde(default = "default_max_iterations")]
    pub max_iterations: usize,
    /// Stop when half the squared Newton decrement is at most this times |J| (relative).
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// Quadratic weights for the LQR / LQG baselines.
    #[serde(default)]
    pub lqr: Option<QuadraticWeights>,
    /// Gains of the PID baseline.
    #[serde(default)]
    pub pid: Option<PidConfig>,
    /// For `kind = "map"`: every n-th point of each axis of Table 4.2's grid (1: 201 × 601).
    #[serde(default = "default_map_coarsen")]
    pub map_coarsen: usize,
}

fn default_map_coarsen() -> usize {
    1
}

fn default_max_iterations() -> usize {
    50
}
fn default_tolerance() -> f64 {
    1e-12
}

/// Diagonal quadratic weights `x' diag(q) x + u' diag(r) u`, SI units.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct QuadraticWeights {
    /// Diagonal of Q, one per state.
    pub state_weights: Vec<f64>,
    /// Diagonal of R, one per input (each > 0).
    pub input_weights: Vec<f64>,
}

/// One stage-cost term: `weight × (v / scale)^power`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum CostTermConfig {
    /// A state.
    State {
        /// State index (0-based).
        index: usize,
        /// Weight, ≥ 0.
        weight: f64,
        /// Even power ≥ 2.
        power: u32,
        /// Reference scale in the state's SI unit (rad or rad/s); default 1.
        #[serde(default = "one")]
        scale: f64,
    },
    /// An input.
    Input {
        /// Input index (0-based).
        index: usize,
        /// Weight, ≥ 0.
        weight: f64,
        /// Even power ≥ 2.
        power: u32,
        /// Reference scale in N·m; default 1.
        #[serde(default = "one")]
        scale: f64,
    },
    /// The model's linearised COP deviation, m.
    Cop {
        /// Weight, ≥ 0.
        weight: f64,
        /// Even power ≥ 2.
        power: u32,
        /// Reference scale, m; default 1.
        #[serde(default = "one")]
        scale: f64,
    },
    /// A linear form `c·x + e·u`.
    Linear {
        /// Coefficients on the state.
        c: Vec<f64>,
        /// Coefficients on the input.
        e: Vec<f64>,
        /// Weight, ≥ 0.
        weight: f64,
        /// Even power ≥ 2.
        power: u32,
        /// Reference scale of the form's value; default 1.
        #[serde(default = "one")]
        scale: f64,
    },
}

fn one() -> f64 {
    1.0
}

/// The terminal cost `x_N' P x_N`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TerminalConfig {
    /// `P` solves the DARE of the stated quadratic cost (the infinite-horizon LQR cost-to-go).
    Dare {
        /// Diagonal of Q, SI.
        state_weights: Vec<f64>,
        /// Diagonal of R, SI, each > 0.
        input_weights: Vec<f64>,
    },
    /// `P` given (symmetric positive semidefinite, SI).
    Matrix {
        /// Rows of P.
        p: Vec<Vec<f64>>,
    },
}

/// The initial state: `state` in SI, or `state_deg` in degrees and degrees per second.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct InitialConfig {
    /// Initial state, SI (rad, rad/s).
    #[serde(default)]
    pub state: Option<Vec<f64>>,
    /// Initial state in degrees and degrees per second (converted by π/180).
    #[serde(default)]
    pub state_deg: Option<Vec<f64>>,
}

/// Noise. Process noise is a disturbance torque on each joint, held over each sample;
/// measurement noise is added to each measured state.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct NoiseConfig {
    /// Standard deviation of the disturbance torque per input, N·m.
    #[serde(default)]
    pub process_torque_std_nm: Vec<f64>,
    /// Standard deviation of the measurement noise per state, SI.
    #[serde(default)]
    pub measurement_std: Vec<f64>,
    /// A change of noise level during the run (thesis Table 6.4: 0.01 for 10 s, then 0.1).
    #[serde(default)]
    pub step: Option<NoiseStep>,
}

/// `[noise.step]`: from `at_s` on, the noise has these standard deviations. The estimator's
/// steady-state gain stays the one of the initial levels.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct NoiseStep {
    /// Time of the change, s.
    pub at_s: f64,
    /// Disturbance torque standard deviation per input from then on, N·m.
    pub process_torque_std_nm: Vec<f64>,
    /// Measurement noise standard deviation per state from then on, SI.
    pub measurement_std: Vec<f64>,
}

/// Delays, in milliseconds, rounded to whole samples.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct DelayConfig {
    /// Sensory delay, ms.
    #[serde(default)]
    pub sensory_ms: f64,
    /// Motor delay, ms.
    #[serde(default)]
    pub motor_ms: f64,
}

struct Checker<'a> {
    file: &'a str,
}

impl Checker<'_> {
    fn fail(
        &self,
        key: impl Into<String>,
        value: impl std::fmt::Debug,
        expected: &str,
    ) -> ScenarioError {
        ScenarioError::Invalid {
            file: self.file.to_string(),
            key: key.into(),
            value: format!("{value:?}"),
            expected: expected.to_string(),
        }
    }
    fn positive(&self, key: &str, v: f64) -> Result<(), ScenarioError> {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(self.fail(key, v, "a finite number > 0"))
        }
    }
    fn nonneg(&self, key: &str, v: f64) -> Result<(), ScenarioError> {
        if v.is_finite() && v >= 0.0 {
            Ok(())
        } else {
            Err(self.fail(key, v, "a finite number ≥ 0"))
        }
    }
    fn finite(&self, key: &str, v: f64) -> Result<(), ScenarioError> {
        if v.is_finite() {
            Ok(())
        } else {
            Err(self.fail(key, v, "a finite number"))
        }
    }
    fn fraction(&self, key: &str, v: f64) -> Result<(), ScenarioError> {
        if v.is_finite() && v > 0.0 && v <= 1.0 {
            Ok(())
        } else {
            Err(self.fail(key, v, "a fraction in (0, 1]"))
        }
    }
    fn power(&self, key: &str, p: u32) -> Result<(), ScenarioError> {
        if p >= 2 && p.is_multiple_of(2) && p <= 16 {
            Ok(())
        } else {
            Err(self.fail(key, p, "an even power from 2 to 16"))
        }
    }
    fn len(&self, key: &str, v: &[f64], n: usize, what: &str) -> Result<(), ScenarioError> {
        if v.len() != n {
            return Err(self.fail(key, v, &format!("{n} numbers, one per {what}")));
        }
        for (i, x) in v.iter().enumerate() {
            self.finite(&format!("{key}[{i}]"), *x)?;
        }
        Ok(())
    }
}

impl Scenario {
    /// Reads, parses and validates a scenario file.
    pub fn load(path: impl AsRef<Path>) -> Result<Scenario, ScenarioError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Read {
            file: file.clone(),
            source,
        })?;
        Scenario::from_toml_str(&text, &file)
    }

    /// Parses and validates scenario text; `file` names it in errors.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Scenario, ScenarioError> {
        let s: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            file: file.to_string(),
            message: e.to_string().trim_end().to_string(),
        })?;
        s.validate(file)?;
        Ok(s)
    }

    /// Checks every value; `file` names the scenario in errors.
    pub fn validate(&self, file: &str) -> Result<(), ScenarioError> {
        let ck = Checker { file };
        if self.name.is_empty()
            || !self
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        {
            return Err(ck.fail(
                "name",
                &self.name,
                "a non-empty name of letters, digits, '-', '_' or '.'",
            ));
        }
        ck.positive("dt_s", self.dt_s)?;
        if self.dt_s > 1.0 {
            return Err(ck.fail("dt_s", self.dt_s, "a sampling interval of at most 1 s"));
        }
        ck.positive("duration_s", self.duration_s)?;
        if self.duration_s / self.dt_s > 1e8 {
            return Err(ck.fail("duration_s", self.duration_s, "at most 1e8 samples of dt_s"));
        }
        match &self.body {
            BodyConfig::Sip {
                mass_kg,
                inertia_kg_m2,
                com_height_m,
                gravity_m_s2,
            } => {
                ck.positive("body.mass_kg", *mass_kg)?;
                ck.positive("body.inertia_kg_m2", *inertia_kg_m2)?;
                ck.positive("body.com_height_m", *com_height_m)?;
                ck.positive("body.gravity_m_s2", *gravity_m_s2)?;
            }
            BodyConfig::AnkleHip {
                mass_kg,
                height_m,
                gravity_m_s2,
                leg_mass_fraction,
                trunk_mass_fraction,
                leg_com_fraction,
                leg_length_fraction,
                trunk_com_fraction,
                leg_inertia_kg_m2,
                trunk_inertia_kg_m2,
                foot,
            } => {
                ck.positive("body.mass_kg", *mass_kg)?;
                ck.positive("body.height_m", *height_m)?;
                ck.positive("body.gravity_m_s2", *gravity_m_s2)?;
                ck.fraction("body.leg_mass_fraction", *leg_mass_fraction)?;
                ck.fraction("body.trunk_mass_fraction", *trunk_mass_fraction)?;
                ck.fraction("body.leg_com_fraction", *leg_com_fraction)?;
                ck.fraction("body.leg_length_fraction", *leg_length_fraction)?;
                ck.fraction("body.trunk_com_fraction", *trunk_com_fraction)?;
                ck.nonneg("body.leg_inertia_kg_m2", *leg_inertia_kg_m2)?;
                ck.nonneg("body.trunk_inertia_kg_m2", *trunk_inertia_kg_m2)?;
                let mut total = leg_mass_fraction + trunk_mass_fraction;
                if let Some(f) = foot {
                    ck.fraction("body.foot.mass_fraction", f.mass_fraction)?;
                    ck.nonneg("body.foot.ankle_height_fraction", f.ankle_height_fraction)?;
                    ck.finite("body.foot.com_forward_fraction", f.com_forward_fraction)?;
                    total += f.mass_fraction;
                }
                if total > 1.0 + 1e-9 {
                    return Err(ck.fail(
                        "body.trunk_mass_fraction",
                        trunk_mass_fraction,
                        "mass fractions that sum to at most 1",
                    ));
                }
            }
        }
        let model = self.model();
        let (nx, nu) = (model.nx(), model.nu());
        let c = &self.controller;
        if c.horizon == 0 || c.horizon > MAX_HORIZON {
            return Err(ck.fail(
                "controller.horizon",
                c.horizon,
                &format!("a horizon from 1 to {MAX_HORIZON} stages"),
            ));
        }
        if c.max_iterations == 0 || c.max_iterations > 10_000 {
            return Err(ck.fail(
                "controller.max_iterations",
                c.max_iterations,
                "from 1 to 10000",
            ));
        }
        if !(c.tolerance.is_finite() && c.tolerance > 0.0 && c.tolerance < 1.0) {
            return Err(ck.fail("controller.tolerance", c.tolerance, "a number in (0, 1)"));
        }
        if let Some(w) = &c.lqr {
            check_quadratic(&ck, "controller.lqr", w, nx, nu)?;
        }
        if matches!(c.kind, ControllerKind::Lqr | ControllerKind::Lqg) && c.lqr.is_none() {
            return Err(ck.fail("controller.lqr", "missing", "a [controller.lqr] table with state_weights and input_weights for an lqr or lqg controller"));
        }
        if c.kind == ControllerKind::Map && !matches!(self.body, BodyConfig::Sip { .. }) {
            return Err(ck.fail(
                "controller.kind",
                "map",
                "a sip body for a torque-map controller (the map is over the SIP's two states)",
            ));
        }
        if !(1..=100).contains(&c.map_coarsen) {
            return Err(ck.fail("controller.map_coarsen", c.map_coarsen, "from 1 to 100"));
        }
        if let Some(w) = &self.fallback.lqr {
            check_quadratic(&ck, "fallback.lqr", w, nx, nu)?;
        }
        if self.fallback.kind == FallbackKind::Lqr && self.fallback_weights().is_none() {
            return Err(ck.fail("fallback.lqr", "missing", "a [fallback.lqr] (or [controller.lqr]) table with state_weights and input_weights for an lqr fallback"));
        }
        if let Some(p) = &c.pid {
            ck.len(
                "controller.pid.kp_nm_per_rad",
                &p.kp_nm_per_rad,
                nu,
                "input",
            )?;
            ck.len(
                "controller.pid.ki_nm_per_rad_s",
                &p.ki_nm_per_rad_s,
                nu,
                "input",
            )?;
            ck.len(
                "controller.pid.kd_nm_s_per_rad",
                &p.kd_nm_s_per_rad,
                nu,
                "input",
            )?;
        }
        if c.kind == ControllerKind::Pid && c.pid.is_none() {
            return Err(ck.fail("controller.pid", "missing", "a [controller.pid] table with kp_nm_per_rad, ki_nm_per_rad_s and kd_nm_s_per_rad for a pid controller"));
        }
        if let Some(n) = self.plant.substeps
            && (n == 0 || n > 10_000)
        {
            return Err(ck.fail("plant.substeps", n, "from 1 to 10000"));
        }
        let rt = &self.realtime;
        ck.nonneg("realtime.margin_ms", rt.margin_ms)?;
        if rt.margin_ms / 1000.0 >= self.dt_s {
            return Err(ck.fail(
                "realtime.margin_ms",
                rt.margin_ms,
                &format!(
                    "a margin shorter than the sampling interval ({} ms)",
                    self.dt_s * 1000.0
                ),
            ));
        }
        ck.nonneg(
            "realtime.synthetic_iteration_load_us",
            rt.synthetic_iteration_load_us,
        )?;
        for (role, p) in [
            ("plant", &rt.plant),
            ("estimator", &rt.estimator),
            ("controller", &rt.controller),
        ] {
            if let Some(pr) = p.fifo_priority
                && !(1..=99).contains(&pr)
            {
                return Err(ck.fail(
                    format!("realtime.{role}.fifo_priority"),
                    pr,
                    "a SCHED_FIFO priority from 1 to 99",
                ));
            }
            if let Some(c) = &p.cpus
                && (c.is_empty() || c.iter().any(|&x| x >= 1024))
            {
                return Err(ck.fail(
                    format!("realtime.{role}.cpus"),
                    c,
                    "a non-empty list of CPU numbers below 1024",
                ));
            }
        }
        if c.kind == ControllerKind::Mpc && self.cost.is_empty() {
            return Err(ck.fail(
                "cost",
                "[]",
                "at least one [[cost]] term for an mpc controller",
            ));
        }
        let mut has_input_quadratic = vec![false; nu];
        for (i, t) in self.cost.iter().enumerate() {
            let key = |f: &str| format!("cost[{i}].{f}");
            let (weight, power, scale) = match t {
                CostTermConfig::State {
                    index,
                    weight,
                    power,
                    scale,
                } => {
                    if *index >= nx {
                        return Err(ck.fail(
                            key("index"),
                            index,
                            &format!("a state index below {nx} for model {}", model.name()),
                        ));
                    }
                    (*weight, *power, *scale)
                }
                CostTermConfig::Input {
                    index,
                    weight,
                    power,
                    scale,
                } => {
                    if *index >= nu {
                        return Err(ck.fail(
                            key("index"),
                            index,
                            &format!("an input index below {nu} for model {}", model.name()),
                        ));
                    }
                    if *power == 2 && *weight > 0.0 {
                        has_input_quadratic[*index] = true;
                    }
                    (*weight, *power, *scale)
                }
                CostTermConfig::Cop {
                    weight,
                    power,
                    scale,
                } => (*weight, *power, *scale),
                CostTermConfig::Linear {
                    c,
                    e,
                    weight,
                    power,
                    scale,
                } => {
                    ck.len(&key("c"), c, nx, "state")?;
                    ck.len(&key("e"), e, nu, "input")?;
                    (*weight, *power, *scale)
                }
            };
            ck.nonneg(&key("weight"), weight)?;
            ck.power(&key("power"), power)?;
            ck.positive(&key("scale"), scale)?;
            if !(weight / scale.powi(power as i32)).is_finite() {
                return Err(ck.fail(
                    key("scale"),
                    scale,
                    "a scale whose weight / scale^power is finite",
                ));
            }
        }
        if let (ControllerKind::Mpc, Some(j)) =
            (c.kind, has_input_quadratic.iter().position(|h| !h))
        {
            return Err(ck.fail(
                "cost",
                format!("no quadratic term on input {j}"),
                "a `kind = \"input\"` term with power 2 and weight > 0 on every input (it makes each Newton step well defined)",
            ));
        }
        match &self.terminal {
            Some(TerminalConfig::Dare {
                state_weights,
                input_weights,
            }) => check_quadratic(
                &ck,
                "terminal",
                &QuadraticWeights {
                    state_weights: state_weights.clone(),
                    input_weights: input_weights.clone(),
                },
                nx,
                nu,
            )?,
            Some(TerminalConfig::Matrix { p }) => {
                if p.len() != nx || p.iter().any(|r| r.len() != nx) {
                    return Err(ck.fail("terminal.p", p, &format!("a {nx}x{nx} matrix")));
                }
                for (i, r) in p.iter().enumerate() {
                    for (j, v) in r.iter().enumerate() {
                        ck.finite(&format!("terminal.p[{i}][{j}]"), *v)?;
                        if (v - p[j][i]).abs() > 1e-12 * v.abs().max(1.0) {
                            return Err(ck.fail(
                                format!("terminal.p[{i}][{j}]"),
                                v,
                                &format!("a symmetric matrix (p[{j}][{i}] = {})", p[j][i]),
                            ));
                        }
                    }
                }
            }
            None => {}
        }
        match (&self.initial.state, &self.initial.state_deg) {
            (Some(v), None) => ck.len("initial.state", v, nx, "state")?,
            (None, Some(v)) => ck.len("initial.state_deg", v, nx, "state")?,
            (Some(_), Some(_)) => {
                return Err(ck.fail(
                    "initial",
                    "state and state_deg",
                    "one of `state` (SI) or `state_deg`, not both",
                ));
            }
            (None, None) => return Err(ck.fail("initial", "{}", "`state` (SI) or `state_deg`")),
        }
        let n = &self.noise;
        if !n.process_torque_std_nm.is_empty() {
            ck.len(
                "noise.process_torque_std_nm",
                &n.process_torque_std_nm,
                nu,
                "input",
            )?;
        }
        for (i, v) in n.process_torque_std_nm.iter().enumerate() {
            ck.nonneg(&format!("noise.process_torque_std_nm[{i}]"), *v)?;
        }
        if !n.measurement_std.is_empty() {
            ck.len("noise.measurement_std", &n.measurement_std, nx, "state")?;
        }
        for (i, v) in n.measurement_std.iter().enumerate() {
            ck.nonneg(&format!("noise.measurement_std[{i}]"), *v)?;
        }
        if let Some(st) = &n.step {
            ck.nonneg("noise.step.at_s", st.at_s)?;
            ck.len(
                "noise.step.process_torque_std_nm",
                &st.process_torque_std_nm,
                nu,
                "input",
            )?;
            ck.len(
                "noise.step.measurement_std",
                &st.measurement_std,
                nx,
                "state",
            )?;
            for (i, v) in st.process_torque_std_nm.iter().enumerate() {
                ck.nonneg(&format!("noise.step.process_torque_std_nm[{i}]"), *v)?;
            }
            for (i, v) in st.measurement_std.iter().enumerate() {
                ck.nonneg(&format!("noise.step.measurement_std[{i}]"), *v)?;
            }
        }
        for (key, ms) in [
            ("delay.sensory_ms", self.delay.sensory_ms),
            ("delay.motor_ms", self.delay.motor_ms),
        ] {
            ck.nonneg(key, ms)?;
            let samples = (ms / 1000.0 / self.dt_s).round();
            if samples > MAX_DELAY_SAMPLES as f64 {
                return Err(ck.fail(
                    key,
                    ms,
                    &format!(
                        "a delay of at most {MAX_DELAY_SAMPLES} samples ({} ms at dt_s = {})",
                        MAX_DELAY_SAMPLES as f64 * self.dt_s * 1000.0,
                        self.dt_s
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The body model with its parameters resolved to SI.
    pub fn model(&self) -> Model {
        match &self.body {
            BodyConfig::Sip {
                mass_kg,
                inertia_kg_m2,
                com_height_m,
                gravity_m_s2,
            } => Model::Sip(Sip {
                mass_kg: *mass_kg,
                inertia_kg_m2: *inertia_kg_m2,
                com_height_m: *com_height_m,
                gravity_m_s2: *gravity_m_s2,
            }),
            BodyConfig::AnkleHip {
                mass_kg: m,
                height_m: l,
                gravity_m_s2,
                leg_mass_fraction,
                trunk_mass_fraction,
                leg_com_fraction,
                leg_length_fraction,
                trunk_com_fraction,
                leg_inertia_kg_m2,
                trunk_inertia_kg_m2,
                foot,
            } => Model::AnkleHip(AnkleHip {
                m1: m * leg_mass_fraction,
                m2: m * trunk_mass_fraction,
                k1: l * leg_com_fraction,
                l1: l * leg_length_fraction,
                k2: l * trunk_com_fraction,
                i1: *leg_inertia_kg_m2,
                i2: *trunk_inertia_kg_m2,
                g: *gravity_m_s2,
                foot: foot.as_ref().map(|f| Foot {
                    mass_kg: m * f.mass_fraction,
                    ankle_height_m: l * f.ankle_height_fraction,
                    com_forward_m: l * f.com_forward_fraction,
                }),
            }),
        }
    }

    /// The initial state in SI units.
    pub fn initial_state(&self) -> Vec<f64> {
        match (&self.initial.state, &self.initial.state_deg) {
            (Some(v), _) => v.clone(),
            (None, Some(v)) => v.iter().map(|d| d.to_radians()).collect(),
            (None, None) => vec![0.0; self.model().nx()],
        }
    }

    /// Sensory and motor delays in whole samples (rounded).
    pub fn delay_samples(&self) -> (usize, usize) {
        let s = |ms: f64| (ms / 1000.0 / self.dt_s).round() as usize;
        (s(self.delay.sensory_ms), s(self.delay.motor_ms))
    }

    /// Disturbance torque standard deviation per input, N·m (zeros when not given).
    pub fn process_torque_std(&self) -> Vec<f64> {
        let n = &self.noise.process_torque_std_nm;
        if n.is_empty() {
            vec![0.0; self.model().nu()]
        } else {
            n.clone()
        }
    }

    /// Measurement noise standard deviation per state, SI (zeros when not given).
    pub fn measurement_std(&self) -> Vec<f64> {
        let n = &self.noise.measurement_std;
        if n.is_empty() {
            vec![0.0; self.model().nx()]
        } else {
            n.clone()
        }
    }

    /// RK4 sub-steps per sample.
    pub fn substeps(&self) -> usize {
        self.plant
            .substeps
            .unwrap_or_else(|| (self.dt_s / 1e-3).ceil().max(1.0) as usize)
    }

    /// Number of samples in the run.
    pub fn samples(&self) -> usize {
        (self.duration_s / self.dt_s).round() as usize
    }

    /// The stage terms resolved to SI with scales folded in (the terminal matrix is resolved
    /// by the controller, which owns the DARE).
    pub fn stage_terms(&self) -> Vec<Term> {
        let model = self.model();
        self.cost
            .iter()
            .map(|t| {
                let (kind, weight, power, scale) = match t {
                    CostTermConfig::State {
                        index,
                        weight,
                        power,
                        scale,
                    } => (TermKind::State { index: *index }, *weight, *power, *scale),
                    CostTermConfig::Input {
                        index,
                        weight,
                        power,
                        scale,
                    } => (TermKind::Input { index: *index }, *weight, *power, *scale),
                    CostTermConfig::Cop {
                        weight,
                        power,
                        scale,
                    } => {
                        let (c, e) = model.cop_linear();
                        (TermKind::Linear { c, e }, *weight, *power, *scale)
                    }
                    CostTermConfig::Linear {
                        c,
                        e,
                        weight,
                        power,
                        scale,
                    } => (
                        TermKind::Linear {
                            c: c.clone(),
                            e: e.clone(),
                        },
                        *weight,
                        *power,
                        *scale,
                    ),
                };
                Term {
                    kind,
                    weight: weight / scale.powi(power as i32),
                    power,
                }
            })
            .collect()
    }

    /// The cost with an explicit terminal matrix, or `None` for a DARE terminal (resolved by the
    /// controller).
    pub fn cost_spec_without_dare(&self) -> CostSpec {
        CostSpec {
            terms: self.stage_terms(),
            terminal: match &self.terminal {
                Some(TerminalConfig::Matrix { p }) => Some(p.clone()),
                _ => None,
            },
        }
    }
}

fn check_quadratic(
    ck: &Checker<'_>,
    key: &str,
    w: &QuadraticWeights,
    nx: usize,
    nu: usize,
) -> Result<(), ScenarioError> {
    ck.len(
        &format!("{key}.state_weights"),
        &w.state_weights,
        nx,
        "state",
    )?;
    ck.len(
        &format!("{key}.input_weights"),
        &w.input_weights,
        nu,
        "input",
    )?;
    for (i, v) in w.state_weights.iter().enumerate() {
        ck.nonneg(&format!("{key}.state_weights[{i}]"), *v)?;
    }
    for (i, v) in w.input_weights.iter().enumerate() {
        ck.positive(&format!("{key}.input_weights[{i}]"), *v)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const SIP: &str = r#"
name = "t"
dt_s = 0.02
duration_s = 1.0
[body]
model = "sip"
mass_kg = 76.0
inertia_kg_m2 = 66.0
com_height_m = 0.87
gravity_m_s2 = 9.8
[controller]
horizon = 20
[[cost]]
kind = "state"
index = 0
weight = 0.1
power = 4
scale = 0.017453292519943295
[[cost]]
kind = "input"
index = 0
weight = 1.0
power = 2
[initial]
state_deg = [3.0, 0.1]
"#;

    #[test]
    fn a_valid_scenario_loads_and_folds_scales() {
        let s = Scenario::from_toml_str(SIP, "t.toml").unwrap();
        let terms = s.stage_terms();
        assert!((terms[0].weight - 0.1 / 0.017453292519943295f64.powi(4)).abs() < 1e-6);
        assert!((s.initial_state()[0] - 3f64.to_radians()).abs() < 1e-16);
    }

    #[test]
    fn unknown_keys_are_refused_with_the_key_named() {
        let text = SIP.replace("horizon = 20", "horizon = 20\nhorizn = 3");
        let e = Scenario::from_toml_str(&text, "t.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.toml") && e.contains("horizn"), "{e}");
        let text = SIP.replace("mass_kg = 76.0", "mass_kg = 76.0\nmass_lb = 3.0");
        let e = Scenario::from_toml_str(&text, "t.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("mass_lb"), "{e}");
    }

    #[test]
    fn odd_powers_are_refused_with_key_value_and_expectation() {
        let text = SIP.replace("power = 4", "power = 3");
        let e = Scenario::from_toml_str(&text, "t.toml")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "t.toml: `cost[0].power` = 3: expected an even power from 2 to 16"
        );
    }
}
