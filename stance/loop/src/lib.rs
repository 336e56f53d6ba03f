//! The stance loop as a library: what `stance run` and `stance simulate` do, below any
//! command line.
//!
//! Rooms, top to bottom (each imports only from rooms below it; `docs/architecture.md`):
//! `launcher` (run, supervise, simulate) → `procs` (the three processes, as wiring) → `core`
//! (error type, roles, run directory, records).

pub mod core;
pub mod launcher;
pub mod procs;
