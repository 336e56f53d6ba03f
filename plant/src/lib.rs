//! The plant library: the simulated body (single inverted pendulum, ankle-hip, with foot and
//! COP) under noise and sensory and motor delay, and the rules of the plant's clock
//! (absolute deadlines, deadline misses, holding the last torque, the fallback law after
//! missed ticks, lockstep waiting). Pure library, standing on `stance_common` only; the
//! `stance plant` process wires it to the loop's channels.
//!
//! * [`simulation`]: [`Plant`], the body tick by tick (the timing of a tick is documented
//!   there), and [`Simulator`], the interface the process runs, with the bare chain's
//!   [`NoBody`];
//! * [`miss_policy`]: [`MissPolicy`], the `[fallback]` law;
//! * [`pacer`]: [`Pacer`], the clock: when a tick starts, which torque answers it, what a miss
//!   is; tested with a fake clock and a fake channel.

pub mod bare;
#[cfg(feature = "fmu")]
pub mod fmu;
pub mod miss_policy;
pub mod pacer;
pub mod simulation;

pub use bare::NoBody;
pub use miss_policy::MissPolicy;
pub use pacer::{Pacer, TickPlan, TorqueSource};
pub use simulation::{ExternalBody, Plant, Simulator, Tick};
