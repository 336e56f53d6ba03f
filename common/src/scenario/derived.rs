//! Quantities derived from a validated scenario: the body model in SI, the initial state,
//! delays in samples, noise levels, the discrete model and the resolved cost.

use super::*;
use crate::lq::cost::{CostSpec, Term, TermKind};
use crate::lq::discretize::{Discrete, discretize};
use crate::lq::lqr::{self, DareError};
use nalgebra::DMatrix;

impl Scenario {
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
        given_or_zeros(&self.noise.process_torque_std_nm, self.model().nu())
    }

    /// External disturbance standard deviation per input, N·m (zeros when not given).
    pub fn external_torque_std(&self) -> Vec<f64> {
        given_or_zeros(&self.noise.external_torque_std_nm, self.model().nu())
    }

    /// Sensory drift standard deviation per joint angle, rad (zeros when not given).
    pub fn sensory_drift_std(&self) -> Vec<f64> {
        given_or_zeros(&self.noise.sensory_drift_std_rad, self.model().nu())
    }

    /// Motor noise standard deviation per input, N·m (zeros when not given).
    pub fn motor_noise_std(&self) -> Vec<f64> {
        given_or_zeros(&self.actuation.motor_noise_std_nm, self.model().nu())
    }

    /// The torque noise the estimator designs its Kalman gain for, per input, N·m: the three
    /// sources (joint disturbance, external disturbance, motor noise) as one white torque
    /// whose variance is the sum of theirs. (The coloured external disturbance is treated as
    /// white of its full variance: a conservative choice, the filter then trusts the
    /// measurements a little more.) Equal to `process_torque_std` when only that is given
    /// (the correctly rounded square root of `p²` is `p`).
    pub fn estimator_torque_std(&self) -> Vec<f64> {
        let (p, e, m) = (
            self.process_torque_std(),
            self.external_torque_std(),
            self.motor_noise_std(),
        );
        p.iter()
            .zip(&e)
            .zip(&m)
            .map(|((p, e), m)| (p * p + e * e + m * m).sqrt())
            .collect()
    }

    /// Measurement noise standard deviation per state, SI (zeros when not given).
    pub fn measurement_std(&self) -> Vec<f64> {
        given_or_zeros(&self.noise.measurement_std, self.model().nx())
    }

    /// The joint torque limits, N·m, one per input (`[plant] torque_limit_nm`, default
    /// [`super::DEFAULT_TORQUE_LIMIT_NM`] each).
    pub fn torque_limits(&self) -> Vec<f64> {
        self.plant
            .torque_limit_nm
            .clone()
            .unwrap_or_else(|| vec![super::DEFAULT_TORQUE_LIMIT_NM; self.model().nu()])
    }

    /// RK4 sub-steps per sample.
    pub fn substeps(&self) -> usize {
        self.plant
            .substeps
            .unwrap_or_else(|| (self.dt_s / 1e-3).ceil().max(1.0) as usize)
    }

    /// The scenario with the defaults a program taking one of the loop's places must match
    /// written out (`[plant] torque_limit_nm`, `substeps`): what a run directory's
    /// `scenario.toml` holds. Behaves exactly as `self`.
    pub fn resolved(&self) -> Scenario {
        let mut s = self.clone();
        s.plant.torque_limit_nm = Some(self.torque_limits());
        s.plant.substeps = Some(self.substeps());
        s
    }

    /// Number of samples in the run.
    pub fn samples(&self) -> usize {
        (self.duration_s / self.dt_s).round() as usize
    }

    /// The stage terms resolved to SI with scales folded in.
    pub fn stage_terms(&self) -> Vec<Term> {
        let model = self.model();
        self.cost
            .iter()
            .map(|t| {
                let (kind, weight, power, scale) = resolve_term(t, &model);
                Term {
                    kind,
                    weight: weight / scale.powi(power as i32),
                    power,
                }
            })
            .collect()
    }

    /// The stage cost's quadratic counterpart `Σ x'Qx + 2 x'N u + u'Ru` (SI): every term
    /// `weight (v / scale)^p` taken as `weight (v / scale)²`, equal to it where `|v|` is the
    /// term's scale (and the term itself when `p = 2`). A linear form `v = c·x + e·u` (the
    /// COP) gives `Q += w c c'`, `N += w c e'`, `R += w e e'`, `w = weight / scale²`.
    /// `(Q, R, N)`: nx × nx, nu × nu, nx × nu. Its LQR law is the law of `[terminal]
    /// kind = "tail"` ([`Scenario::tail_terminal`]).
    pub fn quadratic_counterpart(&self) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
        let model = self.model();
        let (nx, nu) = (model.nx(), model.nu());
        let (mut q, mut r, mut n) = (
            DMatrix::zeros(nx, nx),
            DMatrix::zeros(nu, nu),
            DMatrix::zeros(nx, nu),
        );
        for t in &self.cost {
            let (kind, weight, _, scale) = resolve_term(t, &model);
            let w = weight / (scale * scale);
            match kind {
                TermKind::State { index } => q[(index, index)] += w,
                TermKind::Input { index } => r[(index, index)] += w,
                TermKind::Linear { c, e } => {
                    for i in 0..nx {
                        for j in 0..nx {
                            q[(i, j)] += w * c[i] * c[j];
                        }
                        for j in 0..nu {
                            n[(i, j)] += w * c[i] * e[j];
                        }
                    }
                    for i in 0..nu {
                        for j in 0..nu {
                            r[(i, j)] += w * e[i] * e[j];
                        }
                    }
                }
            }
        }
        (q, r, n)
    }

    /// The terminal cost of `[terminal] kind = "tail"` on `d`: the stage cost summed over every
    /// stage after the horizon along the LQR law `u = −K x` of the stage cost's quadratic
    /// counterpart ([`Scenario::quadratic_counterpart`], its DARE with the cross term),
    /// `V_f(x) = Σ_{k≥0} ℓ(x_k, −K x_k)`, `x_{k+1} = (A − B K) x_k`, less the terms the
    /// objective already applies at `x_N` (states, input-free linear forms). It satisfies
    /// `V_f((A − BK) x) = V_f(x) − ℓ(x, −Kx)` at every `x`, the terminal condition under which the
    /// MPC's optimal cost falls along the nominal closed loop at every horizon (Mayne et al.
    /// 2000, "Constrained model predictive control: stability and optimality", Automatica
    /// 36, assumption A4 with equality; no constraints here, so it holds at every state).
    ///
    /// The quadratic terms give `P` (the Lyapunov sum `Σ A_K'^k Q_K A_K^k`, `Q_K` their
    /// weight under the law); each term `w v^p` with `p ≥ 4`, `v = a_x·x + a_u·u`, gives the
    /// linear forms `w (g_k·x)^p`, `g_k' = (a_x' − a_u' K) A_K^k`, for `k` until
    /// `‖g_k‖^p ≤ 1e-13 Σ_{j<k} ‖g_j‖^p` (the rest of a geometric tail), at most 20000 of them.
    pub fn tail_terminal(&self, d: &Discrete) -> Result<(DMatrix<f64>, Vec<Term>), DareError> {
        let (q, r, n) = self.quadratic_counterpart();
        let (k, _) = lqr::lqr_cross(&d.a, &d.b, &q, &r, &n)?;
        let (a, b) = (&d.a, &d.b);
        let acl = a - b * &k;
        let nx = a.nrows();
        // The quadratic terms' weight under the law, and what the objective applies at x_N.
        let (mut q2, mut at_n) = (DMatrix::<f64>::zeros(nx, nx), DMatrix::<f64>::zeros(nx, nx));
        let mut terms = Vec::new();
        for t in self.stage_terms() {
            let (ax, au) = term_map(&t.kind, nx, b.ncols());
            let gx = &ax - k.transpose() * &au; // v = gx·x under u = −K x
            let input_free = au.iter().all(|v| *v == 0.0);
            if t.power == 2 {
                q2 += &gx * gx.transpose() * t.weight;
                if input_free {
                    at_n += &ax * ax.transpose() * t.weight;
                }
                continue;
            }
            let mut gk = gx.transpose();
            let (mut sum, mut converged) = (0.0, false);
            for step in 0..20_000usize {
                let size = gk.norm().powi(t.power as i32);
                if step > 0 && size <= 1e-13 * sum {
                    converged = true;
                    break;
                }
                if step > 0 || !input_free {
                    terms.push(Term {
                        kind: TermKind::Linear {
                            c: gk.iter().copied().collect(),
                            e: vec![0.0; b.ncols()],
                        },
                        weight: t.weight,
                        power: t.power,
                    });
                }
                sum += size;
                gk = &gk * &acl;
            }
            if !converged {
                return Err(DareError::NoConvergence {
                    iterations: 20_000,
                    residual: gk.norm(),
                });
            }
        }
        // P = Σ_k A_K'^k q2 A_K^k by doubling (the sum of 2^j terms after j steps).
        let (mut sum, mut m) = (q2, acl.clone());
        for _ in 0..64 {
            let next = &sum + m.transpose() * &sum * &m;
            let change = (&next - &sum).amax() / next.amax().max(1e-300);
            sum = (&next + next.transpose()) * 0.5;
            m = &m * &m;
            if change < 1e-16 {
                break;
            }
        }
        Ok((sum - at_n, terms))
    }

    /// Each stage term's reference scale (its unit of `v`: rad, rad/s, N·m, m), in the order
    /// of [`Scenario::stage_terms`].
    pub fn stage_term_scales(&self) -> Vec<f64> {
        let model = self.model();
        self.cost
            .iter()
            .map(|t| resolve_term(t, &model).3)
            .collect()
    }

    /// The scenario's model linearised about upright and discretised at `dt_s` (zero-order
    /// hold; the scenario's own `dt_s`, or an overriding rate).
    pub fn discrete_model(&self, dt_s: f64) -> Discrete {
        let (a, b) = self.model().continuous();
        discretize(&a, &b, dt_s)
    }

    /// The resolved cost on the discrete model `d`: the stage terms, and the terminal `P`
    /// built once (an explicit matrix, or the DARE of the stated quadratic cost on `d`, so a
    /// re-discretised scenario gets the DARE of its own interval).
    pub fn cost(&self, d: &Discrete) -> Result<CostSpec, DareError> {
        let mut terminal_terms = Vec::new();
        let terminal = match &self.terminal {
            None => None,
            Some(TerminalConfig::Matrix { p }) => {
                Some(DMatrix::from_fn(p.len(), p.len(), |i, j| p[i][j]))
            }
            Some(TerminalConfig::Dare {
                state_weights,
                input_weights,
            }) => Some(lqr::dare_from_weights(
                d,
                &QuadraticWeights {
                    state_weights: state_weights.clone(),
                    input_weights: input_weights.clone(),
                },
            )?),
            Some(TerminalConfig::Tail) => {
                let (p, terms) = self.tail_terminal(d)?;
                terminal_terms = terms;
                Some(p)
            }
        };
        Ok(CostSpec {
            terms: self.stage_terms(),
            terminal,
            terminal_terms,
        })
    }

    /// The weights of the `lqr` fallback: `[fallback.lqr]`, else `[controller.lqr]`.
    pub fn fallback_weights(&self) -> Option<&QuadraticWeights> {
        self.fallback.lqr.as_ref().or(self.controller.lqr.as_ref())
    }
}

/// A resolved term's `v = a_x·x + a_u·u` as the column vectors `(a_x, a_u)`.
fn term_map(kind: &TermKind, nx: usize, nu: usize) -> (DMatrix<f64>, DMatrix<f64>) {
    let (mut ax, mut au) = (DMatrix::zeros(nx, 1), DMatrix::zeros(nu, 1));
    match kind {
        TermKind::State { index } => ax[*index] = 1.0,
        TermKind::Input { index } => au[*index] = 1.0,
        TermKind::Linear { c, e } => {
            ax.copy_from_slice(c);
            au.copy_from_slice(e);
        }
    }
    (ax, au)
}

/// A cost term's kind (the COP's linear form from `model`), weight, power and scale as written.
fn resolve_term(t: &CostTermConfig, model: &Model) -> (TermKind, f64, u32, f64) {
    match t {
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
    }
}

/// A per-input (or per-state) list as given, or `n` zeros when the scenario leaves it out.
fn given_or_zeros(v: &[f64], n: usize) -> Vec<f64> {
    if v.is_empty() {
        vec![0.0; n]
    } else {
        v.to_vec()
    }
}
