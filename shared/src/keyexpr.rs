//! Zenoh key expressions of the wire protocol: `agile/robot/<id>/<topic>`.

use serde::{Deserialize, Serialize};
use std::fmt;

/// Prefix every key expression shares.
pub const PREFIX: &str = "agile/robot";

/// Why a robot id or key expression is rejected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    /// The id is empty.
    #[error("robot id must not be empty")]
    EmptyId,
    /// The id is too long.
    #[error("robot id `{0}` is longer than 64 characters")]
    TooLong(String),
    /// The id contains a character Zenoh reserves or that would split the key.
    #[error("robot id `{id}` contains `{ch}`; use only letters, digits, `-`, `_` and `.`")]
    BadChar {
        /// The id given.
        id: String,
        /// The first bad character.
        ch: char,
    },
    /// A key does not have the `agile/robot/<id>/<topic>` shape.
    #[error("key `{0}` is not agile/robot/<id>/<topic>")]
    NotOurs(String),
    /// The topic part is unknown.
    #[error("key `{key}` has unknown topic `{topic}`")]
    UnknownTopic {
        /// The whole key.
        key: String,
        /// The unknown topic part.
        topic: String,
    },
}

/// A validated robot id: safe to splice into a key expression.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct RobotId(String);

impl RobotId {
    /// Validates `id`: non-empty, at most 64 characters of `[A-Za-z0-9._-]` (so no `*`, `/`, `$`,
    /// `?`, `#` that Zenoh gives meaning to).
    pub fn new(id: impl Into<String>) -> Result<Self, KeyError> {
        let id = id.into();
        if id.is_empty() {
            return Err(KeyError::EmptyId);
        }
        if id.chars().count() > 64 {
            return Err(KeyError::TooLong(id));
        }
        if let Some(ch) = id
            .chars()
            .find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.')))
        {
            return Err(KeyError::BadChar { id, ch });
        }
        Ok(Self(id))
    }

    /// The id as text.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The key expression of one of this robot's topics.
    pub fn key(&self, topic: Topic) -> String {
        format!("{PREFIX}/{}/{}", self.0, topic.suffix())
    }
}

impl TryFrom<String> for RobotId {
    type Error = KeyError;
    fn try_from(s: String) -> Result<Self, KeyError> {
        Self::new(s)
    }
}

impl From<RobotId> for String {
    fn from(id: RobotId) -> String {
        id.0
    }
}

impl fmt::Display for RobotId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// One topic of a robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    /// 50 Hz robot state.
    State,
    /// 10 Hz anchor detections.
    Anchor,
    /// JPEG colour frames.
    CameraColor,
    /// 16-bit PNG depth frames, each beside the colour frame of the same capture.
    CameraDepth,
    /// Task, phase, outcome and fault events.
    Event,
    /// 1 Hz loop and inference metrics.
    Metrics,
    /// Liveliness token.
    Alive,
    /// Model deployment queryable.
    Model,
    /// Command queryable.
    Cmd,
    /// Full-resolution colour + depth frame on request (few-shot capture).
    Frame,
    /// The e-stop queryable: its own key so that an access list can let operators stop any
    /// robot without letting them command it (`cmd` is the station's).
    EStop,
    /// A candidate model in shadow: both models' reading of each frame and their agreement.
    Shadow,
}

impl Topic {
    /// Every topic, in protocol order.
    pub const ALL: [Topic; 12] = [
        Topic::State,
        Topic::Anchor,
        Topic::CameraColor,
        Topic::Event,
        Topic::Metrics,
        Topic::Alive,
        Topic::Model,
        Topic::Cmd,
        Topic::Frame,
        Topic::EStop,
        Topic::Shadow,
        Topic::CameraDepth,
    ];

    /// The key suffix after `agile/robot/<id>/`.
    pub fn suffix(self) -> &'static str {
        match self {
            Topic::State => "state",
            Topic::Anchor => "anchor",
            Topic::CameraColor => "camera/color",
            Topic::CameraDepth => "camera/depth",
            Topic::Event => "event",
            Topic::Metrics => "metrics",
            Topic::Alive => "alive",
            Topic::Model => "model",
            Topic::Cmd => "cmd",
            Topic::Frame => "frame",
            Topic::EStop => "estop",
            Topic::Shadow => "shadow",
        }
    }
}

/// Key expression matching every topic of every robot.
pub fn all_robots() -> String {
    format!("{PREFIX}/**")
}

/// Key expression matching every robot's liveliness token.
pub fn all_alive() -> String {
    format!("{PREFIX}/*/alive")
}

/// Splits a concrete key into its robot id and topic.
pub fn parse_key(key: &str) -> Result<(RobotId, Topic), KeyError> {
    let rest = key
        .strip_prefix(PREFIX)
        .and_then(|r| r.strip_prefix('/'))
        .ok_or_else(|| KeyError::NotOurs(key.to_owned()))?;
    let (id, topic) = rest
        .split_once('/')
        .ok_or_else(|| KeyError::NotOurs(key.to_owned()))?;
    let id = RobotId::new(id)?;
    let topic = Topic::ALL
        .into_iter()
        .find(|t| t.suffix() == topic)
        .ok_or_else(|| KeyError::UnknownTopic {
            key: key.to_owned(),
            topic: topic.to_owned(),
        })?;
    Ok((id, topic))
}
