//! What a run measures and how it is kept: the thesis's measures over trajectories
//! (`analysis`), the per-process column tables (`table`) and latency histograms
//! (`histograms`).

pub mod analysis;
pub mod histograms;
pub mod table;
