//! The one JSON codec: typed messages, schema check, no panics on bad bytes.

use super::common::Header;
use serde::{de::DeserializeOwned, Serialize};

/// A message type of the protocol.
pub trait WireMessage: Serialize + DeserializeOwned {
    /// Short name used in errors ("state", "anchor", ...).
    const NAME: &'static str;
    /// The schema version this build writes and accepts.
    const SCHEMA: u32;
    /// The message's header.
    fn header(&self) -> &Header;
}

/// Why a message could not be encoded or decoded.
#[derive(Debug, thiserror::Error)]
pub enum WireError {
    /// The bytes are not a valid JSON message of this type.
    #[error("{name} message: {source}")]
    Malformed {
        /// Message type.
        name: &'static str,
        /// What serde_json found.
        #[source]
        source: serde_json::Error,
    },
    /// The message speaks another schema version.
    #[error("{name} message has schema {got}, this build speaks {expected}")]
    Schema {
        /// Message type.
        name: &'static str,
        /// Version this build speaks.
        expected: u32,
        /// Version found.
        got: u32,
    },
    /// A value cannot be represented in JSON (NaN or infinity).
    #[error("{name} message cannot be encoded: {source} (a NaN or infinite value?)")]
    NotRepresentable {
        /// Message type.
        name: &'static str,
        /// What serde_json found when reading the encoding back.
        #[source]
        source: serde_json::Error,
    },
}

/// Encodes a message as JSON. Non-finite floats are refused here rather than turned into `null`
/// and rejected by the receiver.
pub fn encode<T: WireMessage>(msg: &T) -> Result<Vec<u8>, WireError> {
    let bytes = serde_json::to_vec(msg).map_err(|source| WireError::Malformed {
        name: T::NAME,
        source,
    })?;
    // serde_json writes NaN/inf as `null`; reading back is the cheapest exhaustive check.
    if let Err(source) = serde_json::from_slice::<T>(&bytes) {
        return Err(WireError::NotRepresentable {
            name: T::NAME,
            source,
        });
    }
    Ok(bytes)
}

/// Decodes a message, rejecting trailing bytes and other schema versions.
pub fn decode<T: WireMessage>(bytes: &[u8]) -> Result<T, WireError> {
    let msg: T = serde_json::from_slice(bytes).map_err(|source| WireError::Malformed {
        name: T::NAME,
        source,
    })?;
    let got = msg.header().schema;
    if got != T::SCHEMA {
        return Err(WireError::Schema {
            name: T::NAME,
            expected: T::SCHEMA,
            got,
        });
    }
    Ok(msg)
}

/// Implements [`WireMessage`] for a struct with a `header` field.
macro_rules! wire_message {
    ($t:ty, $name:literal, $schema:literal) => {
        impl $crate::wire::WireMessage for $t {
            const NAME: &'static str = $name;
            const SCHEMA: u32 = $schema;
            fn header(&self) -> &$crate::wire::Header {
                &self.header
            }
        }
    };
}
pub(crate) use wire_message;
