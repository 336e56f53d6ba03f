//! The settings a sweep tries: each a change of a scenario along one choice the thesis
//! leaves open.

use stance_common::Scenario;
use stance_common::scenario::{ControllerKind, CostTermConfig, Dynamics, TerminalConfig};
use stance_loop::core::Failure;
use stance_loop::core::sizes::with_sizes;
use stance_loop::launcher::simulate;

/// A change of a claim's whole set of scenarios.
pub(super) type SetChange = fn(&mut [Scenario]) -> Result<bool, Failure>;

/// One setting of the open choices: how it changes a scenario (`false`: it does not apply
/// to this scenario, which then runs as committed).
pub(super) struct Setting {
    pub(super) name: &'static str,
    pub(super) what: &'static str,
    pub(super) apply: fn(&mut Scenario) -> bool,
    /// A change that needs the claim's whole set of scenarios (and runs of them): `Ok(false)`
    /// when it does not apply to the set.
    pub(super) on_set: Option<SetChange>,
}

fn is_mpc(s: &Scenario) -> bool {
    s.controller.kind == ControllerKind::Mpc
}

fn scale_horizon(s: &mut Scenario, f: f64) -> bool {
    if !is_mpc(s) {
        return false;
    }
    s.controller.horizon = ((s.controller.horizon as f64 * f).round() as usize).max(2);
    true
}

/// The DARE terminal cost of the quadratic counterpart of the stage cost: each term
/// `w (x_i / s)^(2m)` contributes `w / s²` to `Q_ii` (the same for the inputs), so near
/// upright the terminal cost is the infinite-horizon LQR cost-to-go of the weights the
/// thesis's cost has at its reference scale. Not for a cost with COP or linear-form terms
/// (their quadratic counterparts are not diagonal).
fn dare_terminal(s: &mut Scenario) -> bool {
    if !is_mpc(s) || s.terminal.is_some() {
        return false;
    }
    let m = s.model();
    let (mut q, mut r) = (vec![0.0; m.nx()], vec![0.0; m.nu()]);
    for t in &s.cost {
        match *t {
            CostTermConfig::State {
                index,
                weight,
                scale,
                ..
            } => q[index] += weight / (scale * scale),
            CostTermConfig::Input {
                index,
                weight,
                scale,
                ..
            } => r[index] += weight / (scale * scale),
            _ => return false,
        }
    }
    if r.iter().any(|v| *v <= 0.0) {
        return false;
    }
    s.terminal = Some(TerminalConfig::Dare {
        state_weights: q,
        input_weights: r,
    });
    true
}

/// Every noise level times `f`: joint disturbance, external disturbance, measurement
/// noise, motor noise and the noise step's levels.
fn scale_noise(s: &mut Scenario, f: f64) -> bool {
    let n = &mut s.noise;
    let mut any = false;
    for v in n
        .process_torque_std_nm
        .iter_mut()
        .chain(n.measurement_std.iter_mut())
        .chain(n.external_torque_std_nm.iter_mut())
        .chain(s.actuation.motor_noise_std_nm.iter_mut())
    {
        any |= *v > 0.0;
        *v *= f;
    }
    if let Some(st) = n.step.as_mut() {
        for v in st
            .process_torque_std_nm
            .iter_mut()
            .chain(st.measurement_std.iter_mut())
        {
            any |= *v > 0.0;
            *v *= f;
        }
    }
    any
}

/// The cost in radians and N·m instead of degrees and the gravity torque of a 1° lean:
/// every reference scale 1 (the thesis prints its weights without units, erratum 3).
fn cost_in_si(s: &mut Scenario) -> bool {
    let mut any = false;
    for t in &mut s.cost {
        if let CostTermConfig::State { scale, .. } | CostTermConfig::Input { scale, .. } = t
            && *scale != 1.0
        {
            *scale = 1.0;
            any = true;
        }
    }
    any && is_mpc(s)
}

/// "LQR" as the finite-horizon optimum of the same quadratic weights at the MPC's horizon
/// (the thesis's chapter-5 LQR is not defined beyond its name) instead of the
/// infinite-horizon gain.
fn finite_horizon_lqr(s: &mut Scenario) -> bool {
    if s.controller.kind != ControllerKind::Lqr {
        return false;
    }
    let Some(w) = s.controller.lqr.clone() else {
        return false;
    };
    s.controller.kind = ControllerKind::Mpc;
    s.cost =
        w.state_weights
            .iter()
            .enumerate()
            .map(|(index, weight)| CostTermConfig::State {
                index,
                weight: *weight,
                power: 2,
                scale: 1.0,
            })
            .chain(w.input_weights.iter().enumerate().map(|(index, weight)| {
                CostTermConfig::Input {
                    index,
                    weight: *weight,
                    power: 2,
                    scale: 1.0,
                }
            }))
            .collect();
    true
}

pub(super) const SETTINGS: &[Setting] = &[
    Setting {
        name: "committed",
        what: "the committed scenario",
        apply: |_| true,
        on_set: None,
    },
    Setting {
        name: "horizon ×2",
        what: "twice the MPC horizon (stages)",
        apply: |s| scale_horizon(s, 2.0),
        on_set: None,
    },
    Setting {
        name: "horizon ×4",
        what: "four times the MPC horizon",
        apply: |s| scale_horizon(s, 4.0),
        on_set: None,
    },
    Setting {
        name: "horizon ×½",
        what: "half the MPC horizon",
        apply: |s| scale_horizon(s, 0.5),
        on_set: None,
    },
    Setting {
        name: "terminal DARE",
        what: "a terminal cost: the DARE of the stage cost's quadratic counterpart",
        apply: dare_terminal,
        on_set: None,
    },
    Setting {
        name: "horizon ×2 + terminal DARE",
        what: "both (the pair that interacts)",
        apply: |s| scale_horizon(s, 2.0) & dare_terminal(s),
        on_set: None,
    },
    Setting {
        name: "cost in rad, N·m",
        what: "the cost's reference scales all 1 (radians, N·m) instead of 1° and the 1° gravity torque",
        apply: cost_in_si,
        on_set: None,
    },
    Setting {
        name: "noise ×½",
        what: "every noise level halved",
        apply: |s| scale_noise(s, 0.5),
        on_set: None,
    },
    Setting {
        name: "noise ×2",
        what: "every noise level doubled",
        apply: |s| scale_noise(s, 2.0),
        on_set: None,
    },
    Setting {
        name: "noise as a push",
        what: "the joint disturbance torque entering instead as an external push on the segments (white, same level): it moves the body but is not in the COP",
        apply: noise_as_push,
        on_set: None,
    },
    Setting {
        name: "noise at the ankle",
        what: "the joint disturbance at the ankle only (the hip's 0), ankle-hip body",
        apply: noise_at_ankle,
        on_set: None,
    },
    Setting {
        name: "muscle activation",
        what: "the produced torque follows the command through a 40-ms activation low-pass (the sway issue's `[actuation] activation_ms`, `scenarios/quiet-standing.toml`'s value)",
        apply: |s| {
            if s.actuation.activation_ms > 0.0 {
                return false;
            }
            s.actuation.activation_ms = 40.0;
            true
        },
        on_set: None,
    },
    Setting {
        name: "linear plant",
        what: "the body linearised about upright (the controller's model)",
        apply: |s| {
            let was = s.plant.dynamics;
            s.plant.dynamics = Dynamics::Linear;
            was != Dynamics::Linear
        },
        on_set: None,
    },
    Setting {
        name: "δ ×½",
        what: "half the sampling interval, the horizon doubled in stages (the same horizon in seconds), delays kept in ms",
        apply: |s| {
            s.dt_s /= 2.0;
            if is_mpc(s) {
                s.controller.horizon *= 2;
            }
            true
        },
        on_set: None,
    },
    Setting {
        name: "LQR matched to equal sway",
        what: "each `lqr` run's input weights scaled (bisection on the factor) until its rms x1 equals that of the SDHOC run from the same initial state, so the energies compare at equal sway",
        apply: |_| true,
        on_set: Some(lqr_matched_to_sway),
    },
    Setting {
        name: "finite-horizon LQR",
        what: "an `lqr` controller replaced by the finite-horizon optimum of its quadratic weights at horizon N",
        apply: finite_horizon_lqr,
        on_set: None,
    },
];

/// Noise that entered as a torque at the joints (which the ground pushes back, so it is in
/// the COP) entering instead as an external push on the segments (white, the same level;
/// not in the COP).
fn noise_as_push(s: &mut Scenario) -> bool {
    let p = s.process_torque_std();
    if p.iter().all(|v| *v == 0.0)
        || s.noise.step.is_some()
        || !s.noise.external_torque_std_nm.is_empty()
    {
        return false;
    }
    s.noise.external_torque_std_nm = p;
    s.noise.external_tau_ms = 0.0;
    s.noise.process_torque_std_nm.clear();
    true
}

/// The joint noise at the ankle alone (the hip's set to 0), for the ankle-hip body.
fn noise_at_ankle(s: &mut Scenario) -> bool {
    if s.model().nu() < 2 {
        return false;
    }
    let mut any = false;
    for v in s.noise.process_torque_std_nm.iter_mut().skip(1) {
        any |= *v > 0.0;
        *v = 0.0;
    }
    if let Some(st) = s.noise.step.as_mut() {
        for v in st.process_torque_std_nm.iter_mut().skip(1) {
            any |= *v > 0.0;
            *v = 0.0;
        }
    }
    any
}

/// The rms of the first joint angle over a run of `s` (NaN if the body fell), rad.
fn rms_x1(s: &Scenario) -> Result<f64, Failure> {
    let model = s.model();
    with_sizes!(model, |NX, NU| {
        let n = s.samples();
        let mut sum = 0.0;
        let done = simulate::step::<NX, NU>(s, n, |st| sum += st.tick.x[0] * st.tick.x[0])?;
        Ok(if done.fell_at_s.is_some() {
            f64::NAN
        } else {
            (sum / n as f64).sqrt()
        })
    })
}

/// For every `ch5-lqr-X` with a `ch5-sdhoc-X` beside it: the LQR's input weights times the
/// factor `c` at which its rms x1 equals the SDHOC's (a larger input weight, a lazier
/// restoration, more sway), by bisection on `ln c` in [−12, 12] to 10⁻⁴ relative.
fn lqr_matched_to_sway(set: &mut [Scenario]) -> Result<bool, Failure> {
    let mut any = false;
    for i in 0..set.len() {
        let Some(x) = set[i].name.strip_prefix("ch5-lqr-").map(str::to_string) else {
            continue;
        };
        let Some(j) = set.iter().position(|s| s.name == format!("ch5-sdhoc-{x}")) else {
            continue;
        };
        if set[i].controller.kind != ControllerKind::Lqr {
            continue;
        }
        let want = rms_x1(&set[j])?;
        let base = set[i].clone();
        let with = |c: f64| {
            let mut s = base.clone();
            if let Some(w) = s.controller.lqr.as_mut() {
                w.input_weights.iter_mut().for_each(|r| *r *= c);
            }
            s
        };
        let (mut lo, mut hi) = (-12.0f64, 12.0f64);
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            let got = rms_x1(&with(mid.exp()))?;
            // A fall (NaN) counts as too much sway.
            if got.is_nan() || got > want {
                hi = mid;
            } else {
                lo = mid;
            }
            if hi - lo < 1e-4 {
                break;
            }
        }
        set[i] = with((0.5 * (lo + hi)).exp());
        any = true;
    }
    Ok(any)
}
