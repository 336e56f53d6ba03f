//! The controller library of stance: model predictive control with costs of high even order,
//! solved by a structured Newton-KKT method (Riccati recursion over the stages), and the
//! baselines it is compared with (LQR by DARE, finite-horizon LQR).
//!
//! Pure library: nothing here knows about processes or IPC.
//!
//! Notation follows the thesis and the DESIGN notes: `A`, `B` are the discrete dynamics,
//! `Q_k`, `S_k`, `R_k` the stage Hessian blocks, `P_k` the Riccati cost-to-go.
#![allow(non_snake_case)] // matrix names as in the equations (A, B, Q_k, P_k, ...)

pub mod dense;
pub mod lqr;
pub mod map;
pub mod policy;
pub mod problem;
pub mod setup;
pub mod solver;

pub use problem::{Problem, ProblemError, StageTerm, StageTermKind};
pub use solver::{Settings, SolveInfo, Solver, Status, WarmStart};
