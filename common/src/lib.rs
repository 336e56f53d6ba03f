//! Shared pieces of stance: scenarios (TOML), the body models of the dissertation with their
//! linearisations and discretisation, the LQ algebra (DARE, LQR gains), the cost terms of the
//! optimal-control problem, the thesis's measures, run tables and histograms, and the wire:
//! the loop's messages and every iceoryx2 service, declared once.
//!
//! The plant, estimator and controller libraries stand on this crate only (never on each
//! other); the `stance` launcher and the tests build on all of them. The algebra, the body
//! and the measures are plain library code; the wire (`wire::messages`, `wire::services`) is
//! the one place that knows iceoryx2.
//!
//! Folders by layer: `wire` (payloads, services, stats, link), `body` (the models), `lq`
//! (discretisation, DARE / LQR, cost terms), `measures` (the thesis's measures, tables,
//! histograms), `scenario` (the TOML and what it derives); beside them the clock, the
//! signals, the torque limit and plausibility bounds (`limits`), the pacing mode.
//!
//! Units are SI in every interface (rad, rad/s, N·m, m, s) unless a name says otherwise
//! (`_deg`, `_ms`, `_ns`).

pub mod body;
pub mod clock;
pub mod housekeeping;
pub mod limits;
pub mod lq;
pub mod measures;
pub mod mode;
pub mod scenario;
pub mod signals;
pub mod wire;

pub use body::{AnkleHip, Body, Model, Sip};
pub use lq::cost::{CostSpec, Term, TermKind};
pub use lq::discretize::{Discrete, discretize};
pub use mode::Mode;
pub use scenario::{Scenario, ScenarioError};
