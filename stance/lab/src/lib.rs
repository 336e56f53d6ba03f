//! The researcher's tools around the loop: inspect a model (`model`) and one problem
//! (`solve`), measure a run (`analyze`), draw its report (`report`), the torque maps of
//! Fig. 4.4 (`torque-map`), and the whole reproduction of the thesis (`reproduce`). Every
//! picture is drawn by `plots`.

pub mod analyze;
pub mod bench_report;
pub mod fit;
pub mod human;
pub mod model;
pub mod plots;
pub mod population;
pub mod recording;
pub mod report;
pub mod reproduce;
pub mod solve;
pub mod spectrum;
pub mod torque_map;
