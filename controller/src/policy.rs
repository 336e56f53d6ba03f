//! The control laws the loop can run: MPC (the Newton-KKT solver, warm-started from its
//! shifted previous plan), LQR / LQG (`u = -K x̂`, K from the DARE of the stated quadratic
//! cost), a per-joint PID on the estimate, and the thesis's interpolated torque map (SIP).
//!
//! `lqr` and `lqg` apply the same law; they differ in the estimator upstream (`lqr`: no
//! filtering, delay prediction on the raw measurement; `lqg`: the Kalman estimate).

use crate::from_scenario::{self, SetupError};
use crate::solver::budget::Budget;
use crate::solver::{SolveInfo, Solver, Unlimited, WarmStart};
use nalgebra::{SMatrix, SVector};
use stance_common::Scenario;
use stance_common::limits::{Plausible, TorqueLimit};
use stance_common::lq::lqr;
use stance_common::scenario::ControllerKind;

/// A control law for `NX` states and `NU` inputs, its output saturated to the scenario's
/// joint torque limits (`[plant] torque_limit_nm`; the plant saturates too, and counts).
///
/// Whatever the law returns, the torque is finite and within the limits: a non-finite one
/// becomes zero torque ([`TorqueLimit::apply`], counted). MPC's warm start is dropped for a
/// cold start where it is no plan for the new state (counted, [`Policy::dropped_warm_starts`]):
/// after a solve that returned no plan (`InvalidInput`, `NumericalFailure`), where the solver
/// finds the shifted plan non-finite, and where the estimate left the previous plan's path
/// by more than [`WARM_JUMP`] of a state's physical bound in one sample (an absurd estimate, or
/// the sane one after it: the plan made for the other is no start for this one).
pub struct Policy<const NX: usize, const NU: usize> {
    law: Law<NX, NU>,
    limit: TorqueLimit<NU>,
}

/// The jump of the estimate off the previous plan's next state, as a fraction of each state's
/// physical bound ([`Plausible`]: 0.31 rad of angle, 10 rad/s of rate), beyond which the
/// shifted plan is dropped for a cold start. A body moves a few mrad and tens of mrad/s from
/// its plan in one sample (noise, a push); an absurd sample, or the return from one, jumps by
/// its whole size.
pub const WARM_JUMP: f64 = 0.1;

/// The laws a [`Policy`] runs.
enum Law<const NX: usize, const NU: usize> {
    /// Model predictive control.
    Mpc {
        /// The solver, owning the plan.
        solver: Box<Solver<NX, NU>>,
        /// No plan (yet, or since a solve that returned none): the next solve is cold.
        cold: bool,
        /// The largest jump of the estimate off the plan that keeps the warm start, per state
        /// ([`WARM_JUMP`] of its bound).
        jump: SVector<f64, NX>,
        /// Warm starts dropped here for a jump or a plan-less solve.
        dropped: u64,
    },
    /// The torque map (`map.rs`) interpolated on the grid; the solver, cold, off it.
    Map {
        /// `u0` over the grid.
        map: Box<crate::map::TorqueMap>,
        /// For states off the grid.
        solver: Box<Solver<NX, NU>>,
    },
    /// Static state feedback `u = -K x`.
    Linear {
        /// Gain.
        k: SMatrix<f64, NU, NX>,
    },
    /// PID on each joint angle `i` (states `0..NU`) and its rate (states `NU..2NU`).
    Pid {
        /// Proportional gains.
        kp: SVector<f64, NU>,
        /// Integral gains.
        ki: SVector<f64, NU>,
        /// Derivative gains.
        kd: SVector<f64, NU>,
        /// Integral of each angle, rad·s.
        integral: SVector<f64, NU>,
        /// Sampling interval.
        dt_s: f64,
    },
}

impl<const NX: usize, const NU: usize> Policy<NX, NU> {
    /// The scenario's control law, built for sampling interval `dt_s` and horizon `horizon`.
    pub fn new(scenario: &Scenario, dt_s: f64, horizon: usize) -> Result<Self, SetupError> {
        Ok(Policy {
            law: Law::new(scenario, dt_s, horizon)?,
            limit: TorqueLimit::for_scenario(scenario),
        })
    }

    /// The torque for the estimate `x` (no deadline).
    pub fn compute(&mut self, x: &SVector<f64, NX>) -> (SVector<f64, NU>, SolveInfo) {
        self.compute_with_budget(x, &mut Unlimited)
    }

    /// The torque for the estimate `x`, the solver asking `budget` between iterations,
    /// saturated to the torque limits. Allocates nothing.
    pub fn compute_with_budget(
        &mut self,
        x: &SVector<f64, NX>,
        budget: &mut impl Budget,
    ) -> (SVector<f64, NU>, SolveInfo) {
        let (u, info) = self.law.compute_with_budget(x, budget);
        (self.limit.apply(u), info)
    }

    /// Commands saturated to the torque limits so far.
    pub fn saturated(&self) -> u64 {
        self.limit.saturated()
    }

    /// Non-finite commands of the law replaced by zero torque so far.
    pub fn non_finite(&self) -> u64 {
        self.limit.non_finite()
    }

    /// MPC warm starts dropped for a cold start so far (0 for the other laws).
    pub fn dropped_warm_starts(&self) -> u64 {
        match &self.law {
            Law::Mpc {
                solver, dropped, ..
            } => solver.dropped_warm_starts() + dropped,
            _ => 0,
        }
    }
}

impl<const NX: usize, const NU: usize> Law<NX, NU> {
    fn new(scenario: &Scenario, dt_s: f64, horizon: usize) -> Result<Self, SetupError> {
        let c = &scenario.controller;
        Ok(match c.kind {
            ControllerKind::Mpc => {
                let problem = from_scenario::problem::<NX, NU>(scenario, dt_s, horizon)?;
                let solver = Solver::new(problem, from_scenario::settings(scenario))?;
                let bounds = Plausible::for_scenario(scenario);
                Law::Mpc {
                    solver: Box::new(solver),
                    cold: true,
                    jump: SVector::from_fn(|i, _| WARM_JUMP * bounds.state_bounds()[i]),
                    dropped: 0,
                }
            }
            ControllerKind::Map => {
                assert!(
                    NX == 2 && NU == 1,
                    "validated: a map controller has a SIP body"
                );
                let (x1, x2) = crate::map::thesis_grid_deg(c.map_coarsen);
                let map = crate::map::TorqueMap::build(scenario, dt_s, horizon, &x1, &x2)?;
                let problem = from_scenario::problem::<NX, NU>(scenario, dt_s, horizon)?;
                Law::Map {
                    map: Box::new(map),
                    solver: Box::new(Solver::new(problem, from_scenario::settings(scenario))?),
                }
            }
            ControllerKind::Lqr | ControllerKind::Lqg => {
                let w = c.lqr.as_ref().expect("validated: lqr weights present");
                let k = lqr::gain_from_weights(&scenario.discrete_model(dt_s), w)?;
                Law::Linear {
                    k: SMatrix::from_fn(|i, j| k[(i, j)]),
                }
            }
            ControllerKind::Pid => {
                let p = c.pid.as_ref().expect("validated: pid gains present");
                Law::Pid {
                    kp: SVector::from_column_slice(&p.kp_nm_per_rad),
                    ki: SVector::from_column_slice(&p.ki_nm_per_rad_s),
                    kd: SVector::from_column_slice(&p.kd_nm_s_per_rad),
                    integral: SVector::zeros(),
                    dt_s,
                }
            }
        })
    }

    fn compute_with_budget(
        &mut self,
        x: &SVector<f64, NX>,
        budget: &mut impl Budget,
    ) -> (SVector<f64, NU>, SolveInfo) {
        let t0 = std::time::Instant::now();
        let plain = |objective: f64| {
            SolveInfo::without_iterations(objective, t0.elapsed().as_nanos() as u64)
        };
        match self {
            Law::Mpc {
                solver,
                cold,
                jump,
                dropped,
            } => {
                // The shifted plan starts at the previous plan's next state.
                let off_path = !*cold
                    && (x - solver.states()[1])
                        .iter()
                        .zip(jump.iter())
                        .any(|(d, j)| d.abs() > *j);
                if off_path {
                    *dropped += 1;
                }
                let warm = if *cold || off_path {
                    WarmStart::Cold
                } else {
                    WarmStart::Shifted
                };
                let info = solver.solve_with_budget(x, warm, budget);
                if info.status.gave_no_plan() {
                    // No plan: nothing to warm-start from (the gains of such a solve may be
                    // non-finite too).
                    *dropped += u64::from(!*cold);
                    *cold = true;
                    return (SVector::zeros(), info);
                }
                *cold = false;
                (solver.inputs()[0], info)
            }
            Law::Map { map, solver } => match map.interpolate(x[0], x[1]) {
                Some(u0) => (SVector::from_element(u0), plain(f64::NAN)),
                None => {
                    let info = solver.solve_with_budget(x, WarmStart::Cold, budget);
                    if info.status.gave_no_plan() {
                        return (SVector::zeros(), info);
                    }
                    (solver.inputs()[0], info)
                }
            },
            Law::Linear { k } => (-(*k * x), plain(f64::NAN)),
            Law::Pid {
                kp,
                ki,
                kd,
                integral,
                dt_s,
            } => {
                let mut u = SVector::<f64, NU>::zeros();
                for i in 0..NU {
                    integral[i] += x[i] * *dt_s;
                    u[i] = -(kp[i] * x[i] + ki[i] * integral[i] + kd[i] * x[NU + i]);
                }
                (u, plain(f64::NAN))
            }
        }
    }
}

/// What the controller process runs: a [`Policy`], or the bare chain's zero torque.
pub trait ControlLaw<const NX: usize, const NU: usize> {
    /// The torque for the estimate `x`, a solver asking `budget` between iterations.
    /// Allocates nothing.
    fn compute_with_budget(
        &mut self,
        x: &SVector<f64, NX>,
        budget: &mut impl Budget,
    ) -> (SVector<f64, NU>, SolveInfo);
    /// Commands saturated to the torque limits so far.
    fn saturated(&self) -> u64 {
        0
    }
    /// Non-finite commands replaced by zero torque so far.
    fn non_finite(&self) -> u64 {
        0
    }
    /// Warm starts dropped for a cold start so far.
    fn dropped_warm_starts(&self) -> u64 {
        0
    }
}

impl<const NX: usize, const NU: usize> ControlLaw<NX, NU> for Policy<NX, NU> {
    fn compute_with_budget(
        &mut self,
        x: &SVector<f64, NX>,
        budget: &mut impl Budget,
    ) -> (SVector<f64, NU>, SolveInfo) {
        Policy::compute_with_budget(self, x, budget)
    }
    fn saturated(&self) -> u64 {
        Policy::saturated(self)
    }
    fn non_finite(&self) -> u64 {
        Policy::non_finite(self)
    }
    fn dropped_warm_starts(&self) -> u64 {
        Policy::dropped_warm_starts(self)
    }
}

/// The bare chain's controller (the benchmark baseline): zero torque, no work.
#[derive(Clone, Copy, Debug, Default)]
pub struct ZeroTorque;

impl<const NX: usize, const NU: usize> ControlLaw<NX, NU> for ZeroTorque {
    fn compute_with_budget(
        &mut self,
        _x: &SVector<f64, NX>,
        _budget: &mut impl Budget,
    ) -> (SVector<f64, NU>, SolveInfo) {
        (SVector::zeros(), SolveInfo::without_iterations(f64::NAN, 0))
    }
}
