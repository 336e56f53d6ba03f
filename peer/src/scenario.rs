//! The scenario a program must match, read from a TOML file (a run directory's
//! `scenario.toml`, which `stance run` writes fully resolved before any process starts) and
//! validated by stance's own loader: a program in C need not parse TOML.

use crate::stance_result::{self, *};
use crate::{STANCE_MAX_INPUTS, STANCE_MAX_STATES, fail, guard};
use stance_common::scenario::{BodyConfig, Dynamics};
use stance_common::{Scenario, discretize};
use std::ffi::{CStr, c_char};

/// Entries of [`stance_scenario_t::parameters`].
pub const STANCE_MAX_PARAMETERS: usize = 24;

/// One named body parameter, SI (`mass_kg`, `inertia_kg_m2`, `com_height_m`,
/// `gravity_m_s2`, ...: what `stance model SCENARIO` lists).
#[repr(C)]
#[derive(Clone, Copy)]
pub struct stance_parameter_t {
    /// NUL-terminated ASCII name.
    pub name: [c_char; 32],
    /// Its value, in the unit its name ends with.
    pub value: f64,
}

/// What a program taking one of the loop's places must match, SI unless a name says
/// otherwise. Arrays hold `n_states` / `n_inputs` valid entries (the rest 0); matrices are
/// row-major, entry `[i][j]` of row `i`.
#[repr(C)]
#[derive(Clone, Copy)]
pub struct stance_scenario_t {
    /// The scenario's name, NUL-terminated (cut to 63 bytes).
    pub name: [c_char; 64],
    /// 0: single inverted pendulum (`[θ, θ̇]`, input ankle torque); 1: ankle-hip double
    /// pendulum (`[q1, q2, q̇1, q̇2]`, inputs ankle and hip torque); 2: ankle-hip with a
    /// foot (the COP model of chapter 7).
    pub model: u32,
    /// States of the model (2 or 4).
    pub n_states: u32,
    /// Inputs (joint torques) of the model (1 or 2).
    pub n_inputs: u32,
    /// 0: the nonlinear equations of motion (RK4, `substeps` per sample); 1: the
    /// linearisation, stepped exactly with `a_discrete`, `b_discrete`.
    pub linear: u32,
    /// Sampling interval δ, s: a plant ticks every `dt_s`.
    pub dt_s: f64,
    /// Length of the run, s.
    pub duration_s: f64,
    /// Ticks of the run, `round(duration_s / dt_s)`: a plant publishes measurements
    /// `0 .. ticks-1`, then ends.
    pub ticks: u64,
    /// RK4 sub-steps per sample of stance's own plant.
    pub substeps: u32,
    /// Sensory delay in ticks, `round(sensory_delay_ms / 1000 / dt_s)`: a plant measures the
    /// state this many ticks old.
    pub sensory_delay_ticks: u32,
    /// Motor delay in ticks: a plant applies a torque this many ticks after its tick.
    pub motor_delay_ticks: u32,
    /// Reserved, 0.
    pub reserved: u32,
    /// Sensory delay, ms (as the scenario gives it).
    pub sensory_delay_ms: f64,
    /// Motor delay, ms.
    pub motor_delay_ms: f64,
    /// The run's random seed.
    pub seed: u64,
    /// Initial state, SI (rad, rad/s).
    pub initial_state: [f64; STANCE_MAX_STATES],
    /// The largest joint torque, N·m (`INFINITY`: none): a plant saturates what it applies.
    pub torque_limit_nm: [f64; STANCE_MAX_INPUTS],
    /// Standard deviation of the white joint disturbance torque of each input, N·m (drawn
    /// once per tick, held over it, added to the applied torque inside the body; not part of
    /// a measurement's `applied_torque_nm`).
    pub process_torque_std_nm: [f64; STANCE_MAX_INPUTS],
    /// Standard deviation of the white noise added to each measured state, SI.
    pub measurement_std: [f64; STANCE_MAX_STATES],
    /// 1 when the scenario uses noise or actuation this struct does not describe (an
    /// external coloured disturbance, sensory drift, motor noise, muscle activation
    /// dynamics, a step in the noise): a program that leaves those out is another plant
    /// than stance's (`stance model SCENARIO --json` gives them all).
    pub more_noise: u32,
    /// Valid entries of `parameters`.
    pub n_parameters: u32,
    /// Continuous-time linearisation about upright, `ẋ = A x + B u`.
    pub a_continuous: [[f64; STANCE_MAX_STATES]; STANCE_MAX_STATES],
    /// Its input matrix.
    pub b_continuous: [[f64; STANCE_MAX_INPUTS]; STANCE_MAX_STATES],
    /// Its zero-order-hold discretisation at `dt_s`, `x_{k+1} = A x_k + B u_k`.
    pub a_discrete: [[f64; STANCE_MAX_STATES]; STANCE_MAX_STATES],
    /// Its input matrix.
    pub b_discrete: [[f64; STANCE_MAX_INPUTS]; STANCE_MAX_STATES],
    /// The body's parameters by name, SI.
    pub parameters: [stance_parameter_t; STANCE_MAX_PARAMETERS],
}

/// Reads and validates the scenario at `path` into `*out`. [`STANCE_OK`], or
/// [`STANCE_ERROR_SCENARIO`] with a message naming the file, the key, the value and what
/// was expected. Give it the run directory's `scenario.toml`: it has every override of the
/// run (`--rate-hz`, `--duration`) applied and every default written out.
///
/// # Safety
/// `path` is a NUL-terminated string; `out` points to writable storage.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn stance_scenario_load(
    path: *const c_char,
    out: *mut stance_scenario_t,
) -> stance_result {
    guard(|| {
        if path.is_null() || out.is_null() {
            return fail(
                STANCE_ERROR_ARGUMENT,
                "stance_scenario_load: `path` and `out` must not be NULL",
            );
        }
        // SAFETY: checked non-null; NUL-terminated by the caller's contract.
        let path = unsafe { CStr::from_ptr(path) }
            .to_string_lossy()
            .into_owned();
        match Scenario::load(&path) {
            Ok(s) => {
                // SAFETY: checked non-null; writable by the caller's contract.
                unsafe { out.write(describe(&s)) };
                STANCE_OK
            }
            Err(e) => fail(STANCE_ERROR_SCENARIO, e.to_string()),
        }
    })
}

/// The parameter `name` of the scenario's body (`"mass_kg"`), or NaN when it has none of
/// that name (or an argument is NULL).
///
/// # Safety
/// `scenario` points to a loaded scenario; `name` is a NUL-terminated string.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn stance_scenario_parameter(
    scenario: *const stance_scenario_t,
    name: *const c_char,
) -> f64 {
    if scenario.is_null() || name.is_null() {
        return f64::NAN;
    }
    // SAFETY: checked non-null; the caller's contract.
    let (s, name) = unsafe { (&*scenario, CStr::from_ptr(name)) };
    s.parameters[..(s.n_parameters as usize).min(STANCE_MAX_PARAMETERS)]
        .iter()
        .find(|p| {
            // SAFETY: every name is NUL-terminated within its array (written by `describe`).
            let own = unsafe { CStr::from_ptr(p.name.as_ptr()) };
            own == name
        })
        .map_or(f64::NAN, |p| p.value)
}

fn text<const N: usize>(s: &str) -> [c_char; N] {
    let mut out = [0 as c_char; N];
    for (o, b) in out.iter_mut().zip(s.bytes().take(N - 1)) {
        *o = b as c_char;
    }
    out
}

fn fill<const N: usize>(v: &[f64]) -> [f64; N] {
    let mut out = [0.0; N];
    out[..v.len().min(N)].copy_from_slice(&v[..v.len().min(N)]);
    out
}

fn matrix<const R: usize, const C: usize>(m: &nalgebra::DMatrix<f64>) -> [[f64; C]; R] {
    let mut out = [[0.0; C]; R];
    for i in 0..m.nrows().min(R) {
        for j in 0..m.ncols().min(C) {
            out[i][j] = m[(i, j)];
        }
    }
    out
}

/// The C view of a validated scenario.
pub fn describe(s: &Scenario) -> stance_scenario_t {
    let model = s.model();
    let (a, b) = model.continuous();
    let d = discretize(&a, &b, s.dt_s);
    let (sensory, motor) = s.delay_samples();
    let kind = match &s.body {
        BodyConfig::Sip { .. } => 0,
        BodyConfig::AnkleHip { foot: None, .. } => 1,
        BodyConfig::AnkleHip { foot: Some(_), .. } => 2,
    };
    let n = &s.noise;
    let act = &s.actuation;
    let more_noise = !n.external_torque_std_nm.iter().all(|v| *v == 0.0)
        || !n.sensory_drift_std_rad.iter().all(|v| *v == 0.0)
        || n.step.is_some()
        || !act.motor_noise_std_nm.iter().all(|v| *v == 0.0)
        || act.motor_noise_fraction != 0.0
        || act.activation_ms != 0.0;
    let mut parameters = [stance_parameter_t {
        name: [0; 32],
        value: 0.0,
    }; STANCE_MAX_PARAMETERS];
    let mut count = 0;
    for ((k, v), slot) in model.parameters().into_iter().zip(parameters.iter_mut()) {
        *slot = stance_parameter_t {
            name: text(k),
            value: v,
        };
        count += 1;
    }
    stance_scenario_t {
        name: text(&s.name),
        model: kind,
        n_states: model.nx() as u32,
        n_inputs: model.nu() as u32,
        linear: u32::from(s.plant.dynamics == Dynamics::Linear),
        dt_s: s.dt_s,
        duration_s: s.duration_s,
        ticks: s.samples() as u64,
        substeps: s.substeps() as u32,
        sensory_delay_ticks: sensory as u32,
        motor_delay_ticks: motor as u32,
        reserved: 0,
        sensory_delay_ms: s.delay.sensory_ms,
        motor_delay_ms: s.delay.motor_ms,
        seed: s.seed,
        initial_state: fill(&s.initial_state()),
        torque_limit_nm: fill(&s.torque_limits()),
        process_torque_std_nm: fill(&s.process_torque_std()),
        measurement_std: fill(&s.measurement_std()),
        more_noise: u32::from(more_noise),
        n_parameters: count,
        a_continuous: matrix(&a),
        b_continuous: matrix(&b),
        a_discrete: matrix(&d.a),
        b_discrete: matrix(&d.b),
        parameters,
    }
}
