//! The FMU plant's tick allocates nothing after start-up: the plant's begin and end of a
//! tick with examples/fmu's SIP FMU as the body (inputs set, the COP output read,
//! `fmi2DoStep`, the state outputs read), counted by a global allocator, as the built-in
//! body's tick is in tests/tests/no_alloc_loop.rs.
#![allow(missing_docs)]

#[path = "../../controller/tests/alloc_counter/mod.rs"]
mod alloc_counter;
mod support;

use alloc_counter::{Counting, count};
use nalgebra::SVector;
use stance_common::Scenario;
use support::*;

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn an_fmu_bodys_tick_allocates_nothing() {
    let dir = tmp("fmu-no-alloc");
    build_example_fmus(&dir);
    let sc = Scenario::load(scenario("sip-2-2-transient.toml")).unwrap();
    let mut plant = stance_plant::fmu::plant_with_fmu::<2, 1>(&sc, &dir.join("sip.fmu")).unwrap();
    // Start-up: the first ticks fill the delay lines.
    for _ in 0..5 {
        plant.begin_tick(Some(SVector::from([1.0])));
        plant.end_tick();
    }
    let (cops, n) = count(|| {
        let mut cops = 0.0;
        for k in 0..500 {
            let tick = plant.begin_tick(Some(SVector::from([(k as f64 * 0.01).sin()])));
            cops += tick.cop_m.abs();
            plant.end_tick();
        }
        cops
    });
    assert!(plant.fmu_failure().is_none(), "{:?}", plant.fmu_failure());
    assert!(cops > 0.0, "the FMU's COP output was read");
    assert_eq!(n, 0, "allocations in 500 FMU ticks");
    std::fs::remove_dir_all(&dir).ok();
}
