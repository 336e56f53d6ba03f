//! The bottom layer of the `stance` command, used by every room above it: the error type,
//! the roles, the run directory's format (tables per role, the merged trajectory, the
//! summary), and the dispatch from a model's sizes to the fixed-size libraries.

pub mod error;
pub mod records;
pub mod role;
pub mod rundir;
pub mod sizes;
pub mod timeline;

pub use error::Failure;
pub use role::Role;
