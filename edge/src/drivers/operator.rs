//! Who sets the cell up for a task. On a factory cell a person (or a feeder) puts the part down
//! and the edge takes what is on the table; the simulated cell has an operator that loads the
//! part a `start_task` names. The link holds one when the cell has it.

use agile_shared::Face;
use std::error::Error;

/// Why the operator could not set the cell up.
#[derive(Debug, thiserror::Error)]
pub enum OperatorError {
    /// The cell does not know the part.
    #[error("unknown part `{part}`: the cell knows {known}")]
    UnknownPart {
        /// The part asked for.
        part: String,
        /// What it knows, for the person asking (`did-000..did-126`).
        known: String,
    },
    /// The part could not be put down.
    #[error("putting `{part}` down: {source}")]
    Place {
        /// The part.
        part: String,
        /// Why.
        #[source]
        source: Box<dyn Error + Send + Sync>,
    },
}

/// An operator that prepares the cell for a task.
pub trait CellOperator: Send {
    /// The parts it can put down (what `--auto-task` draws from).
    fn parts(&self) -> Vec<String>;
    /// Puts `part` on the table, with `face` up when given; keeps a part already there when no
    /// face is asked for.
    fn set_up(&mut self, part: &str, face: Option<Face>) -> Result<(), OperatorError>;
    /// Puts `part` down afresh at a new pose, with `face` up when given (either when not): what
    /// a person does between the frames taken of a new part.
    fn put_down(&mut self, part: &str, face: Option<Face>) -> Result<(), OperatorError>;
}
