//! Watching, recording and replaying a running loop: the live statistics every process
//! publishes (`stance top`), every sample of an instance into MCAP (`stance record`, `stance
//! run --record`), and a fresh estimator or controller fed a recording's inputs, its answers
//! compared bit for bit (`stance replay`).

pub mod check_peer;
pub mod codec;
pub mod discover;
pub mod record;
pub mod replay;
pub mod top;
pub mod tui;
