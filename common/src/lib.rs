//! Shared pieces of stance: scenarios (TOML), the body models of the dissertation with their
//! linearisations and discretisation, and the cost terms of the optimal-control problem.
//!
//! Everything here is plain library code: no process, no IPC. The plant, estimator and
//! controller processes, the `stance` launcher and the tests all build on it.
//!
//! Units are SI in every interface (rad, rad/s, N·m, m, s) unless a name says otherwise
//! (`_deg`, `_ms`, `_ns`).

pub mod analysis;
pub mod body;
pub mod cost;
pub mod discretize;
pub mod histograms;
pub mod messages;
pub mod scenario;
pub mod services;
pub mod table;

pub use body::{AnkleHip, Body, Model, Sip};
pub use cost::{CostSpec, Term, TermKind};
pub use discretize::{Discrete, discretize};
pub use scenario::{Scenario, ScenarioError};
