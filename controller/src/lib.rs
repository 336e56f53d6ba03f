//! The controller library of stance: model predictive control with costs of high even order,
//! solved by a structured Newton-KKT method (Riccati recursion over the stages), and the
//! baseline laws it is compared with (LQR / LQG, PID, the thesis's torque map). The DARE and
//! LQR algebra they share with the estimator and the plant is in `stance_common::lq::lqr`.
//!
//! Pure library: nothing here knows about processes or IPC.
//!
//! Notation follows the thesis and the DESIGN notes: `A`, `B` are the discrete dynamics,
//! `Q_k`, `S_k`, `R_k` the stage Hessian blocks, `P_k` the Riccati cost-to-go.
#![allow(non_snake_case)] // matrix names as in the equations (A, B, Q_k, P_k, ...)

pub mod dense;
pub mod from_scenario;
pub mod local;
pub mod map;
pub mod policy;
pub mod problem;
pub mod solver;

pub use problem::{Problem, ProblemError, StageDerivatives, StageTerm, StageTermKind};
pub use solver::{Settings, SolveInfo, Solver, Status, WarmStart};
