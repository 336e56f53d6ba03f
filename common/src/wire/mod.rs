//! The wire: the loop's payloads (`messages`) and their acceptance rules, every iceoryx2
//! service declared once (`services`: names, QoS, events, the channels as an enum), the roles
//! (`role`: who publishes on which channel),
//! the live statistics every process publishes (`stats`), the state a tunnel publishes
//! (`link`), and the rules for one wake-up's samples (`intake`: newest only, confirmed
//! deaths). The one part of `common` that knows iceoryx2.

pub mod intake;
pub mod link;
pub mod messages;
pub mod role;
pub mod services;
pub mod stats;
