//! The one error type of the `stance` command: a message and the exit code it maps to.

use stance_common::ScenarioError;
use stance_common::wire::services::IpcError;

/// A failure with the exit code it maps to.
#[derive(Debug)]
pub struct Failure {
    /// 2 for bad input, 1 otherwise (3 for a run that ended before its last tick, 130 for an
    /// interrupted one).
    pub code: u8,
    /// What to tell the user.
    pub message: String,
}

impl Failure {
    /// Bad arguments or a bad scenario (exit code 2).
    pub fn usage(message: impl Into<String>) -> Self {
        Failure {
            code: 2,
            message: message.into(),
        }
    }
    /// A failure while running (exit code 1).
    pub fn runtime(message: impl Into<String>) -> Self {
        Failure {
            code: 1,
            message: message.into(),
        }
    }
    /// The run ended before the scenario's last tick (exit code 3): the body fell, or an
    /// external plant stopped early. The run directory is written; nothing failed.
    pub fn ended_early(message: impl Into<String>) -> Self {
        Failure {
            code: 3,
            message: message.into(),
        }
    }
    /// The run was interrupted by SIGINT / SIGTERM (exit code 130) after writing its files.
    pub fn interrupted() -> Self {
        Failure {
            code: 130,
            message: "interrupted".into(),
        }
    }
    /// An I/O error on `path`, as a runtime failure naming it.
    pub fn io(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> Failure + '_ {
        move |e| Failure::runtime(format!("{}: {e}", path.display()))
    }
}

impl From<ScenarioError> for Failure {
    fn from(e: ScenarioError) -> Self {
        Failure::usage(e.to_string())
    }
}

impl From<IpcError> for Failure {
    fn from(e: IpcError) -> Self {
        Failure::runtime(format!("iceoryx2: {e}"))
    }
}
