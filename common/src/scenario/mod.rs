//! Scenario files (TOML): one experiment per file.
//!
//! Every key is SI unless its name says otherwise (`_deg`, `_ms`); unknown keys are refused.
//! [`Scenario::load`] parses and validates; every refusal names the file, the key, the value
//! and what was expected. See `docs/scenarios.md` for the full key reference.

use crate::body::{AnkleHip, Foot, Model, Sip};
use serde::{Deserialize, Serialize};
use std::path::Path;

mod derived;
mod fmu;
mod realtime;
mod validate;

pub use fmu::FmuConfig;
pub use realtime::{ProcessRt, RealtimeConfig, RtProfile, RtRole, TWO_CORE_PRIORITIES, loop_cpu};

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
    /// Between the command and the joint torque: muscle activation and motor noise.
    #[serde(default)]
    pub actuation: ActuationConfig,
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
    /// The largest joint torque, N·m, one per input (`inf` for none): every command is
    /// saturated to it by the controller and by the plant, which count it. Default
    /// [`DEFAULT_TORQUE_LIMIT_NM`] per joint.
    #[serde(default)]
    pub torque_limit_nm: Option<Vec<f64>>,
    /// The body as an FMI 2.0 co-simulation FMU (`stance run --fmu MODEL.fmu`): which of its
    /// variables are the joints' torques and the measured states (docs/fmu.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fmu: Option<FmuConfig>,
}

/// The default joint torque limit, N·m: a round figure of the order of the maximal voluntary
/// isometric torques young adults reach at the ankle (plantarflexion, both legs) and the hip
/// (extension), 100-300 N·m; not a subject's. Set `[plant] torque_limit_nm` for one, or
/// `[inf, ...]` to leave the body unlimited (the thesis's experiments).
pub const DEFAULT_TORQUE_LIMIT_NM: f64 = 250.0;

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

/// `[controller] line_search`.
#[derive(Clone, Copy, Debug, Deserialize, Serialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum LineSearchKind {
    /// Armijo backtracking from the Newton step (the thesis's Alg. 4.2; default).
    #[default]
    Armijo,
    /// The exact minimiser along the Newton direction.
    Exact,
}

impl LineSearchKind {
    /// Every kind, in the spelling of the scenario files.
    pub const ALL: [LineSearchKind; 2] = [LineSearchKind::Armijo, LineSearchKind::Exact];

    /// The name in the scenario files (`"armijo"`, `"exact"`).
    pub fn as_str(self) -> &'static str {
        match self {
            LineSearchKind::Armijo => "armijo",
            LineSearchKind::Exact => "exact",
        }
    }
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
    /// The Newton iterations' line search: `"armijo"` (backtracking from the Newton step, the
    /// thesis's Alg. 4.2; default) or `"exact"` (the exact minimiser of the cost along the
    /// Newton direction, a polynomial in the step; steps longer than 1 allowed).
    #[serde(default)]
    pub line_search: LineSearchKind,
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
    /// The stage cost's own tail: every `[[cost]]` term summed over the stages after the
    /// horizon along the LQR law of the stage cost's quadratic counterpart (each term
    /// `weight (v / scale)^p` taken as `weight (v / scale)²`, a linear form such as the COP
    /// with its state-input cross term), so the cost after the horizon prices what the stage
    /// cost prices inside it at every amplitude ([`Scenario::tail_terminal`]). No fields.
    Tail,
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
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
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
    /// Standard deviation of an external disturbance per joint coordinate, N·m: pure couples
    /// on the segments from outside the body (no net force), so they move the body but are
    /// not in the centre of pressure, unlike `process_torque_std_nm` (a torque produced at the
    /// joint, which the ground pushes back). Empty: none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub external_torque_std_nm: Vec<f64>,
    /// Time constant of the external disturbance, ms: white noise through a first-order
    /// low-pass, discretised exactly (`e_{k+1} = φ e_k + sqrt(1-φ²) σ n_k`, `φ = exp(-δ/τ)`),
    /// so `external_torque_std_nm` is its stationary standard deviation at any δ. 0: white.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub external_tau_ms: f64,
    /// Standard deviation of a slow drift of the sensed joint angles, rad, per joint: a bias
    /// added to each measured angle (not to the rates), which the estimator and the
    /// controller do not know of (a drift of the sensed vertical cannot be known to the one
    /// it misleads), so the body is held about a slowly wandering reference: the "rambling"
    /// of the COP (Zatsiorsky & Duarte 1999) beside the fast sway about it. Empty: none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sensory_drift_std_rad: Vec<f64>,
    /// Time constant of the sensory drift, ms (AR(1) as the external disturbance's; > 0
    /// when a drift is given).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub sensory_drift_tau_ms: f64,
    /// 1 (default): the drift is white noise through one first-order low-pass of
    /// `sensory_drift_tau_ms` (rough at short lags: its increments are white); 2: through two
    /// such stages (smooth: its increments are themselves low-passed, as a drift of a sensed
    /// reference is). Either way `sensory_drift_std_rad` is its stationary standard deviation.
    #[serde(default = "one_stage", skip_serializing_if = "is_one_stage")]
    pub sensory_drift_order: u32,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

fn one_stage() -> u32 {
    1
}

fn is_one_stage(v: &u32) -> bool {
    *v == 1
}

impl Default for NoiseConfig {
    fn default() -> Self {
        NoiseConfig {
            process_torque_std_nm: Vec::new(),
            measurement_std: Vec::new(),
            step: None,
            external_torque_std_nm: Vec::new(),
            external_tau_ms: 0.0,
            sensory_drift_std_rad: Vec::new(),
            sensory_drift_tau_ms: 0.0,
            sensory_drift_order: 1,
        }
    }
}

impl Default for ActuationConfig {
    fn default() -> Self {
        ActuationConfig {
            activation_ms: 0.0,
            activation_order: 1,
            motor_noise_std_nm: Vec::new(),
            motor_noise_fraction: 0.0,
        }
    }
}

/// `[actuation]`: what lies between the neural command and the torque a joint produces
/// (none by default: the thesis's torque is the command).
///
/// Per sample, the command `u_k` leaving the motor delay gets motor noise,
/// `c_k = u_k + (σ_m + κ |u_k|) n_k`, and the produced torque follows it through first-order
/// activation dynamics `τ_a ȧ = c - a`, discretised per sample as
/// `a_k = φ a_{k-1} + (1-φ) c_k`, `φ = exp(-δ/τ_a)` (with `activation_order = 2`, two such
/// stages in cascade). The plant applies `a_k` and reports it as
/// the applied torque. The estimator and the controller do not model the activation: it is
/// a lag they do not know (the estimator's Kalman gain counts the motor noise as process
/// noise).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ActuationConfig {
    /// Activation time constant `τ_a`, ms (0: the torque is the command).
    #[serde(default)]
    pub activation_ms: f64,
    /// Stages of the activation low-pass: 1 (first order), or 2 (two first-order stages of
    /// `τ_a` in cascade, critically damped: the twitch of a muscle, whose force peaks `τ_a`
    /// after an impulse of excitation).
    #[serde(default = "one_stage", skip_serializing_if = "is_one_stage")]
    pub activation_order: u32,
    /// Motor noise standard deviation `σ_m` per joint, N·m (empty: none).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub motor_noise_std_nm: Vec<f64>,
    /// Signal-dependent motor noise `κ`: the standard deviation grows by `κ |u_k|`.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub motor_noise_fraction: f64,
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
        validate::validate(self, file)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_searchs_name_is_its_spelling_in_the_scenario_files() {
        // The CLI's `--line-search` takes `as_str`; the files are read by serde.
        for k in LineSearchKind::ALL {
            assert_eq!(serde_json::to_value(k).unwrap(), k.as_str());
            let back: LineSearchKind = serde_json::from_value(k.as_str().into()).unwrap();
            assert_eq!(back, k);
        }
    }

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
    fn the_resolved_scenario_writes_out_its_defaults_and_behaves_the_same() {
        let s = Scenario::from_toml_str(SIP, "t.toml").unwrap();
        assert_eq!(
            (s.plant.torque_limit_nm.clone(), s.plant.substeps),
            (None, None)
        );
        let text = toml::to_string_pretty(&s.resolved()).unwrap();
        assert!(text.contains("torque_limit_nm = [250.0]"), "{text}");
        // 20 ms in steps of at most 1 ms.
        assert!(text.contains("substeps = 20"), "{text}");
        let back = Scenario::from_toml_str(&text, "resolved.toml").unwrap();
        assert_eq!(back, s.resolved());
        assert_eq!(
            (back.torque_limits(), back.substeps()),
            (s.torque_limits(), s.substeps())
        );
    }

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
