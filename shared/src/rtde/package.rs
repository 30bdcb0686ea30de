//! RTDE packages: a 3-byte header (`uint16` size including the header, `uint8` type), then the
//! payload. The payload's layout depends on the direction, so a client decodes [`Reply`] and a
//! controller decodes [`Request`].

use super::{RtdeError, MAX_PACKAGE};

/// `RTDE_REQUEST_PROTOCOL_VERSION` ('V').
pub const REQUEST_PROTOCOL_VERSION: u8 = b'V';
/// `RTDE_GET_URCONTROL_VERSION` ('v').
pub const GET_URCONTROL_VERSION: u8 = b'v';
/// `RTDE_TEXT_MESSAGE` ('M').
pub const TEXT_MESSAGE: u8 = b'M';
/// `RTDE_DATA_PACKAGE` ('U').
pub const DATA_PACKAGE: u8 = b'U';
/// `RTDE_CONTROL_PACKAGE_SETUP_OUTPUTS` ('O').
pub const SETUP_OUTPUTS: u8 = b'O';
/// `RTDE_CONTROL_PACKAGE_SETUP_INPUTS` ('I').
pub const SETUP_INPUTS: u8 = b'I';
/// `RTDE_CONTROL_PACKAGE_START` ('S').
pub const START: u8 = b'S';
/// `RTDE_CONTROL_PACKAGE_PAUSE` ('P').
pub const PAUSE: u8 = b'P';

/// The level of a text message (protocol v2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TextLevel {
    /// 0: an exception in the controller.
    Exception,
    /// 1.
    Error,
    /// 2.
    Warning,
    /// 3.
    Info,
}

impl TextLevel {
    fn code(self) -> u8 {
        match self {
            TextLevel::Exception => 0,
            TextLevel::Error => 1,
            TextLevel::Warning => 2,
            TextLevel::Info => 3,
        }
    }

    fn from_code(c: u8) -> Result<Self, RtdeError> {
        Ok(match c {
            0 => TextLevel::Exception,
            1 => TextLevel::Error,
            2 => TextLevel::Warning,
            3 => TextLevel::Info,
            other => return Err(RtdeError::BadTextLevel(other)),
        })
    }
}

/// A text message (protocol v2 layout: message, source, level).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TextMessage {
    /// The message.
    pub message: String,
    /// Who sent it.
    pub source: String,
    /// Its level.
    pub level: TextLevel,
}

/// A package a client sends.
#[derive(Debug, Clone, PartialEq)]
pub enum Request {
    /// Asks to speak `version`.
    ProtocolVersion(u16),
    /// Asks for the controller's software version.
    ControllerVersion,
    /// Subscribes to `names` at `frequency_hz` (protocol v2).
    SetupOutputs {
        /// Output rate (Hz), at most the controller's rate.
        frequency_hz: f64,
        /// Field names.
        names: Vec<String>,
    },
    /// Declares an input recipe.
    SetupInputs {
        /// Field names.
        names: Vec<String>,
    },
    /// Starts the output stream.
    Start,
    /// Pauses it.
    Pause,
    /// Values of an input recipe, packed in its order.
    Data {
        /// The recipe's id.
        recipe: u8,
        /// The packed values.
        payload: Vec<u8>,
    },
    /// A message for the controller's log.
    Text(TextMessage),
}

/// A package a controller sends.
#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    /// Whether the requested protocol version is spoken.
    ProtocolVersion {
        /// Accepted.
        accepted: bool,
    },
    /// The controller's software version.
    ControllerVersion {
        /// Major (3 = CB3, 5 = e-Series).
        major: u32,
        /// Minor.
        minor: u32,
        /// Bugfix.
        bugfix: u32,
        /// Build.
        build: u32,
    },
    /// An output recipe's id and its field types (`NOT_FOUND` for a name the controller lacks).
    SetupOutputs {
        /// Recipe id (0 when refused).
        recipe: u8,
        /// One type name per field asked for.
        types: Vec<String>,
    },
    /// An input recipe's id and its field types (`NOT_FOUND`, or `IN_USE` for a field another
    /// client or fieldbus writes).
    SetupInputs {
        /// Recipe id (0 when refused).
        recipe: u8,
        /// One type name per field asked for.
        types: Vec<String>,
    },
    /// Whether the stream started.
    Start {
        /// Accepted.
        accepted: bool,
    },
    /// Whether the stream paused.
    Pause {
        /// Accepted.
        accepted: bool,
    },
    /// One output recipe's values, packed in its order.
    Data {
        /// The recipe's id.
        recipe: u8,
        /// The packed values.
        payload: Vec<u8>,
    },
    /// A message from the controller.
    Text(TextMessage),
}

/// One package found at the front of a buffer: its type, its payload, and the bytes it took.
pub type Split<'a> = (u8, &'a [u8], usize);

/// Splits the first whole package off `buf`, or `None` when more bytes are needed.
pub fn split(buf: &[u8]) -> Result<Option<Split<'_>>, RtdeError> {
    if buf.len() < 3 {
        return Ok(None);
    }
    let size = usize::from(u16::from_be_bytes([buf[0], buf[1]]));
    if size < 3 {
        return Err(RtdeError::BadSize(size));
    }
    if buf.len() < size {
        return Ok(None);
    }
    Ok(Some((buf[2], &buf[3..size], size)))
}

fn frame(kind: u8, payload: &[u8], out: &mut Vec<u8>) -> Result<(), RtdeError> {
    let size = payload.len() + 3;
    if size > MAX_PACKAGE {
        return Err(RtdeError::TooLarge(size));
    }
    // `size` ≤ MAX_PACKAGE = u16::MAX, checked above.
    out.extend_from_slice(&(size as u16).to_be_bytes());
    out.push(kind);
    out.extend_from_slice(payload);
    Ok(())
}

fn names_csv(names: &[String]) -> Result<String, RtdeError> {
    if let Some(bad) = names
        .iter()
        .find(|n| n.is_empty() || n.contains(',') || !n.is_ascii())
    {
        return Err(RtdeError::BadName(bad.clone()));
    }
    Ok(names.join(","))
}

fn split_csv(bytes: &[u8]) -> Result<Vec<String>, RtdeError> {
    let s = std::str::from_utf8(bytes).map_err(|_| RtdeError::NotText("field list"))?;
    // One trailing comma is tolerated, as controllers do: ur_rtde ends every list with one.
    let s = s.strip_suffix(',').unwrap_or(s);
    if s.is_empty() {
        return Ok(Vec::new());
    }
    // What a list may not carry it may not bring either: "a,,b" names no field.
    match s.split(',').find(|n| n.is_empty() || !n.is_ascii()) {
        Some(bad) => Err(RtdeError::BadName(bad.to_owned())),
        None => Ok(s.split(',').map(str::to_owned).collect()),
    }
}

fn one_byte(kind: u8, p: &[u8]) -> Result<u8, RtdeError> {
    match p {
        [b] => Ok(*b),
        _ => Err(RtdeError::BadPayload {
            kind: kind as char,
            len: p.len(),
        }),
    }
}

fn pack_text(t: &TextMessage, out: &mut Vec<u8>) -> Result<(), RtdeError> {
    for s in [&t.message, &t.source] {
        let n = u8::try_from(s.len()).map_err(|_| RtdeError::TooLarge(s.len()))?;
        out.push(n);
        out.extend_from_slice(s.as_bytes());
    }
    out.push(t.level.code());
    Ok(())
}

fn unpack_text(p: &[u8]) -> Result<TextMessage, RtdeError> {
    let bad = || RtdeError::BadPayload {
        kind: TEXT_MESSAGE as char,
        len: p.len(),
    };
    let (&n, rest) = p.split_first().ok_or_else(bad)?;
    let message = rest.get(..usize::from(n)).ok_or_else(bad)?;
    let rest = &rest[usize::from(n)..];
    let (&m, rest) = rest.split_first().ok_or_else(bad)?;
    let source = rest.get(..usize::from(m)).ok_or_else(bad)?;
    let level = match &rest[usize::from(m)..] {
        [l] => TextLevel::from_code(*l)?,
        _ => return Err(bad()),
    };
    let text =
        |b: &[u8]| String::from_utf8(b.to_vec()).map_err(|_| RtdeError::NotText("text message"));
    Ok(TextMessage {
        message: text(message)?,
        source: text(source)?,
        level,
    })
}

impl Request {
    /// Appends the framed package.
    pub fn encode(&self, out: &mut Vec<u8>) -> Result<(), RtdeError> {
        let mut p = Vec::new();
        let kind = match self {
            Request::ProtocolVersion(v) => {
                p.extend_from_slice(&v.to_be_bytes());
                REQUEST_PROTOCOL_VERSION
            }
            Request::ControllerVersion => GET_URCONTROL_VERSION,
            Request::SetupOutputs {
                frequency_hz,
                names,
            } => {
                p.extend_from_slice(&frequency_hz.to_be_bytes());
                p.extend_from_slice(names_csv(names)?.as_bytes());
                SETUP_OUTPUTS
            }
            Request::SetupInputs { names } => {
                p.extend_from_slice(names_csv(names)?.as_bytes());
                SETUP_INPUTS
            }
            Request::Start => START,
            Request::Pause => PAUSE,
            Request::Data { recipe, payload } => {
                p.push(*recipe);
                p.extend_from_slice(payload);
                DATA_PACKAGE
            }
            Request::Text(t) => {
                pack_text(t, &mut p)?;
                TEXT_MESSAGE
            }
        };
        frame(kind, &p, out)
    }

    /// Decodes a package a client sent (as [`split`] returned it).
    pub fn decode(kind: u8, p: &[u8]) -> Result<Request, RtdeError> {
        let bad = || RtdeError::BadPayload {
            kind: kind as char,
            len: p.len(),
        };
        Ok(match kind {
            REQUEST_PROTOCOL_VERSION => match p {
                [a, b] => Request::ProtocolVersion(u16::from_be_bytes([*a, *b])),
                _ => return Err(bad()),
            },
            GET_URCONTROL_VERSION if p.is_empty() => Request::ControllerVersion,
            SETUP_OUTPUTS => {
                let f = p.get(..8).ok_or_else(bad)?;
                let mut b = [0; 8];
                b.copy_from_slice(f);
                Request::SetupOutputs {
                    frequency_hz: f64::from_be_bytes(b),
                    names: split_csv(&p[8..])?,
                }
            }
            SETUP_INPUTS => Request::SetupInputs {
                names: split_csv(p)?,
            },
            START if p.is_empty() => Request::Start,
            PAUSE if p.is_empty() => Request::Pause,
            DATA_PACKAGE => {
                let (&recipe, rest) = p.split_first().ok_or_else(bad)?;
                Request::Data {
                    recipe,
                    payload: rest.to_vec(),
                }
            }
            TEXT_MESSAGE => Request::Text(unpack_text(p)?),
            GET_URCONTROL_VERSION | START | PAUSE => return Err(bad()),
            other => return Err(RtdeError::UnknownType(other)),
        })
    }
}

impl Reply {
    /// Appends the framed package.
    pub fn encode(&self, out: &mut Vec<u8>) -> Result<(), RtdeError> {
        let mut p = Vec::new();
        let kind = match self {
            Reply::ProtocolVersion { accepted } => {
                p.push(u8::from(*accepted));
                REQUEST_PROTOCOL_VERSION
            }
            Reply::ControllerVersion {
                major,
                minor,
                bugfix,
                build,
            } => {
                for v in [major, minor, bugfix, build] {
                    p.extend_from_slice(&v.to_be_bytes());
                }
                GET_URCONTROL_VERSION
            }
            Reply::SetupOutputs { recipe, types } | Reply::SetupInputs { recipe, types } => {
                p.push(*recipe);
                p.extend_from_slice(types.join(",").as_bytes());
                if matches!(self, Reply::SetupOutputs { .. }) {
                    SETUP_OUTPUTS
                } else {
                    SETUP_INPUTS
                }
            }
            Reply::Start { accepted } => {
                p.push(u8::from(*accepted));
                START
            }
            Reply::Pause { accepted } => {
                p.push(u8::from(*accepted));
                PAUSE
            }
            Reply::Data { recipe, payload } => {
                p.push(*recipe);
                p.extend_from_slice(payload);
                DATA_PACKAGE
            }
            Reply::Text(t) => {
                pack_text(t, &mut p)?;
                TEXT_MESSAGE
            }
        };
        frame(kind, &p, out)
    }

    /// Decodes a package a controller sent (as [`split`] returned it).
    pub fn decode(kind: u8, p: &[u8]) -> Result<Reply, RtdeError> {
        let bad = || RtdeError::BadPayload {
            kind: kind as char,
            len: p.len(),
        };
        Ok(match kind {
            REQUEST_PROTOCOL_VERSION => Reply::ProtocolVersion {
                accepted: one_byte(kind, p)? != 0,
            },
            GET_URCONTROL_VERSION => {
                if p.len() != 16 {
                    return Err(bad());
                }
                let v = |i: usize| u32::from_be_bytes([p[i], p[i + 1], p[i + 2], p[i + 3]]);
                Reply::ControllerVersion {
                    major: v(0),
                    minor: v(4),
                    bugfix: v(8),
                    build: v(12),
                }
            }
            SETUP_OUTPUTS | SETUP_INPUTS => {
                let (&recipe, rest) = p.split_first().ok_or_else(bad)?;
                let types = split_csv(rest)?;
                if kind == SETUP_OUTPUTS {
                    Reply::SetupOutputs { recipe, types }
                } else {
                    Reply::SetupInputs { recipe, types }
                }
            }
            START => Reply::Start {
                accepted: one_byte(kind, p)? != 0,
            },
            PAUSE => Reply::Pause {
                accepted: one_byte(kind, p)? != 0,
            },
            DATA_PACKAGE => {
                let (&recipe, rest) = p.split_first().ok_or_else(bad)?;
                Reply::Data {
                    recipe,
                    payload: rest.to_vec(),
                }
            }
            TEXT_MESSAGE => Reply::Text(unpack_text(p)?),
            other => return Err(RtdeError::UnknownType(other)),
        })
    }
}
