//! Shared pieces of stance: scenarios (TOML), the body models of the dissertation with their
//! linearisations and discretisation, the LQ algebra (DARE, LQR gains), the cost terms of the
//! optimal-control problem, the thesis's measures, run tables and histograms, and the wire:
//! the loop's messages and every iceoryx2 service, declared once.
//!
//! The plant, estimator and controller libraries stand on this crate only (never on each
//! other); the `stance` launcher and the tests build on all of them. The algebra, the body
//! and the measures are plain library code; `messages` and `services` are the one place that
//! knows iceoryx2.
//!
//! Units are SI in every interface (rad, rad/s, N·m, m, s) unless a name says otherwise
//! (`_deg`, `_ms`, `_ns`).

pub mod analysis;
pub mod body;
pub mod clock;
pub mod cost;
pub mod discretize;
pub mod histograms;
pub mod housekeeping;
pub mod limits;
pub mod link;
pub mod lqr;
pub mod messages;
pub mod mode;
pub mod scenario;
pub mod services;
pub mod signals;
pub mod stats;
pub mod table;

pub use body::{AnkleHip, Body, Model, Sip};
pub use cost::{CostSpec, Term, TermKind};
pub use discretize::{Discrete, discretize};
pub use mode::Mode;
pub use scenario::{Scenario, ScenarioError};
