//! `stance run` and `stance simulate`: the scenario with the command line's overrides, the
//! three processes started, supervised and stopped (`run`), or the same step code in one
//! process (`simulate`); either way one run directory, merged and summarised once.

pub mod children;
pub mod external;
pub mod overrides;
pub mod preflight;
pub mod run;
pub mod sentinel;
pub mod simulate;
pub mod supervise;

pub use overrides::Overrides;
