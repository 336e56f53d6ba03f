//! Benchmarks of stance; see `benches/` and the README.
