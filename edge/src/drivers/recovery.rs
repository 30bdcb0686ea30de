//! An operator's recovery steps on the arm's controller (a UR's dashboard server): unlocking a
//! protective stop, powering on, releasing the brakes. They come only from a person, as a `cmd`,
//! after the cell was inspected; the edge never sends them by itself.

use agile_shared::wire::RecoverAction;

/// Why a recovery step did not happen.
#[derive(Debug, thiserror::Error)]
pub enum RecoveryError {
    /// The controller answered, and not with yes.
    #[error("the controller refused `{command}`: {answer}")]
    Refused {
        /// The dashboard command.
        command: &'static str,
        /// What it said.
        answer: String,
    },
    /// The controller could not be asked.
    #[error("asking the controller: {0}")]
    Unreachable(#[source] Box<dyn std::error::Error + Send + Sync>),
}

/// Performs recovery steps on the cell's controller.
pub trait CellRecovery: Send {
    /// Performs `action`; the controller's answer when it accepted.
    fn recover(&mut self, action: RecoverAction) -> Result<String, RecoveryError>;
}
