//! The `stance` package's integration tests that run real-time loops, external programs and the
//! command line, as one test binary.
//!
//! One binary, not one per file: cargo runs test binaries one after another, and most of these
//! tests wait on real time (a 60-s quiet-standing run, tunnel outages, Python peers at 50 Hz),
//! so, one binary each, the machine sat idle (a quarter of two cores busy over eight minutes).
//! Here libtest runs two tests at a time, and the rule of [`support::serial`] (one
//! timing-sensitive loop at a time) holds across all of them.
//!
//! Separate binaries, on purpose: `clock.rs` and `timing.rs` measure wake-up lateness and miss
//! causes and so run with nothing beside them; `population.rs` and `slurm.rs` keep both cores
//! busy fitting, which the loops here must not share; `fmu_no_alloc.rs` counts allocations with
//! a global allocator.
//!
//! Filter by module: `cargo test -p stance --test integration c_plant::`.
#![allow(missing_docs)]

#[path = "../support/mod.rs"]
mod support;

mod c_plant;
mod cli;
mod cross_host;
mod experiments;
mod faults;
mod fmu;
mod hostile;
mod human;
mod monitor;
mod mujoco;
mod python;
mod readme_commands;
mod replay;
mod report;
mod rogue;
mod supervision;
mod three_process_loop;
