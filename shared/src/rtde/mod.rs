//! UR's Real-Time Data Exchange (RTDE), protocol version 2: the package codec, the data types,
//! recipes and the controller's field and mode tables, without I/O.
//!
//! The edge's UR driver is a client of it; the simulated controller (`agile-sim serve`) is a
//! controller of it. Both are built on these types, and checked against clients we did not
//! write (ur_rtde), so a disagreement with UR's guide shows up as a failing test on one side.

mod fields;
mod modes;
mod package;
mod recipe;
pub mod registers;
mod value;

pub use fields::{input_type, output_type};
pub use modes::{robot_status, RobotMode, RuntimeState, SafetyMode};
pub use package::{
    split, Reply, Request, Split, TextLevel, TextMessage, DATA_PACKAGE, GET_URCONTROL_VERSION,
    PAUSE, REQUEST_PROTOCOL_VERSION, SETUP_INPUTS, SETUP_OUTPUTS, START, TEXT_MESSAGE,
};
pub use recipe::Recipe;
pub use value::{RtdeType, Value};

/// The RTDE TCP port.
pub const PORT: u16 = 30004;
/// The protocol version spoken here.
pub const PROTOCOL_VERSION: u16 = 2;
/// The largest package the 16-bit size field allows (bytes, header included).
pub const MAX_PACKAGE: usize = u16::MAX as usize;
/// A recipe answer's type for a name the controller does not know.
pub const NOT_FOUND: &str = "NOT_FOUND";
/// A recipe answer's type for an input another client or a fieldbus already writes.
pub const IN_USE: &str = "IN_USE";

/// Why bytes are not a valid RTDE package or recipe.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RtdeError {
    /// A header's size field below the header's own 3 bytes.
    #[error("package size {0} is below the 3-byte header: the stream is not RTDE or lost sync")]
    BadSize(usize),
    /// A package over 65,535 bytes, or a text field over 255.
    #[error("{0} bytes do not fit an RTDE package field")]
    TooLarge(usize),
    /// A package type this protocol does not have.
    #[error("unknown package type {0} ({c:?})", c = *.0 as char)]
    UnknownType(u8),
    /// A payload whose length does not fit its package type.
    #[error("package '{kind}' with a {len}-byte payload is malformed")]
    BadPayload {
        /// Package type.
        kind: char,
        /// Payload length.
        len: usize,
    },
    /// Fewer bytes than a value needs.
    #[error("{what} needs {need} bytes, {have} left")]
    Truncated {
        /// The type being read.
        what: &'static str,
        /// Bytes needed.
        need: usize,
        /// Bytes there.
        have: usize,
    },
    /// A `BOOL` byte other than 0 or 1.
    #[error("BOOL byte {0} is neither 0 nor 1")]
    BadBool(u8),
    /// A text message level outside 0..=3.
    #[error("text message level {0} is outside 0..=3")]
    BadTextLevel(u8),
    /// Bytes that should be ASCII text are not.
    #[error("the {0} is not text")]
    NotText(&'static str),
    /// A field name that cannot travel in a comma-separated list.
    #[error("field name {0:?} is empty, not ASCII or contains a comma")]
    BadName(String),
    /// The controller does not know a field.
    #[error("the controller does not know RTDE field `{field}` (NOT_FOUND); check the name and its PolyScope version")]
    NotFound {
        /// The field.
        field: String,
    },
    /// Another client or a fieldbus (EtherNet/IP, PROFINET, Modbus) already writes an input.
    #[error("RTDE input `{field}` is in use by another client or a fieldbus (IN_USE); disable that adapter or use other registers")]
    InUse {
        /// The field.
        field: String,
    },
    /// A recipe answer with a type name RTDE does not have.
    #[error("field `{field}` answered with type {ty:?}, which RTDE does not have")]
    UnknownTypeName {
        /// The field.
        field: String,
        /// The type as answered.
        ty: String,
    },
    /// A recipe answer listing a different number of types than fields asked for.
    #[error("asked for {asked} fields, the answer lists {answered} types")]
    CountMismatch {
        /// Fields asked for.
        asked: usize,
        /// Types answered.
        answered: usize,
    },
    /// The controller refused a recipe without saying which field (id 0).
    #[error("the controller refused the recipe (id 0)")]
    Refused,
    /// A data package for a recipe this side never set up.
    #[error("data package for unknown recipe {0}")]
    UnknownRecipe(u8),
    /// A data package whose length does not fit its recipe.
    #[error("recipe {recipe} packs {expected} bytes, the package carries {got}")]
    WrongLength {
        /// Recipe id.
        recipe: u8,
        /// Bytes the recipe packs.
        expected: usize,
        /// Bytes there.
        got: usize,
    },
    /// A value of the wrong type for its field.
    #[error("field `{field}` is {expected}, the value is {got}")]
    WrongType {
        /// The field.
        field: String,
        /// Its type.
        expected: &'static str,
        /// The value's type.
        got: &'static str,
    },
}

#[cfg(test)]
mod tests;
