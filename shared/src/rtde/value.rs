//! RTDE data types and their big-endian packing (UR's RTDE guide, "Data types").

use super::RtdeError;

/// A type an RTDE field has, as its name appears in a recipe answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RtdeType {
    /// `BOOL`: one byte, 0 or 1.
    Bool,
    /// `UINT8`.
    Uint8,
    /// `UINT32`.
    Uint32,
    /// `UINT64`.
    Uint64,
    /// `INT32`.
    Int32,
    /// `DOUBLE`: IEEE 754 binary64.
    Double,
    /// `VECTOR3D`: three doubles.
    Vector3d,
    /// `VECTOR6D`: six doubles.
    Vector6d,
    /// `VECTOR6INT32`: six INT32.
    Vector6Int32,
    /// `VECTOR6UINT32`: six UINT32.
    Vector6Uint32,
}

impl RtdeType {
    /// Every type, in the guide's order.
    pub const ALL: [RtdeType; 10] = [
        RtdeType::Bool,
        RtdeType::Uint8,
        RtdeType::Uint32,
        RtdeType::Uint64,
        RtdeType::Int32,
        RtdeType::Double,
        RtdeType::Vector3d,
        RtdeType::Vector6d,
        RtdeType::Vector6Int32,
        RtdeType::Vector6Uint32,
    ];

    /// The name in a recipe answer.
    pub fn name(self) -> &'static str {
        match self {
            RtdeType::Bool => "BOOL",
            RtdeType::Uint8 => "UINT8",
            RtdeType::Uint32 => "UINT32",
            RtdeType::Uint64 => "UINT64",
            RtdeType::Int32 => "INT32",
            RtdeType::Double => "DOUBLE",
            RtdeType::Vector3d => "VECTOR3D",
            RtdeType::Vector6d => "VECTOR6D",
            RtdeType::Vector6Int32 => "VECTOR6INT32",
            RtdeType::Vector6Uint32 => "VECTOR6UINT32",
        }
    }

    /// The type a recipe answer names, if it is one.
    pub fn from_name(name: &str) -> Option<RtdeType> {
        RtdeType::ALL.into_iter().find(|t| t.name() == name)
    }

    /// Packed size (bytes).
    pub fn size(self) -> usize {
        match self {
            RtdeType::Bool | RtdeType::Uint8 => 1,
            RtdeType::Uint32 | RtdeType::Int32 => 4,
            RtdeType::Uint64 | RtdeType::Double => 8,
            RtdeType::Vector3d => 24,
            RtdeType::Vector6d => 48,
            RtdeType::Vector6Int32 | RtdeType::Vector6Uint32 => 24,
        }
    }
}

/// One field's value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// `BOOL`.
    Bool(bool),
    /// `UINT8`.
    Uint8(u8),
    /// `UINT32`.
    Uint32(u32),
    /// `UINT64`.
    Uint64(u64),
    /// `INT32`.
    Int32(i32),
    /// `DOUBLE`.
    Double(f64),
    /// `VECTOR3D`.
    Vector3d([f64; 3]),
    /// `VECTOR6D`.
    Vector6d([f64; 6]),
    /// `VECTOR6INT32`.
    Vector6Int32([i32; 6]),
    /// `VECTOR6UINT32`.
    Vector6Uint32([u32; 6]),
}

impl Value {
    /// The value's type.
    pub fn ty(&self) -> RtdeType {
        match self {
            Value::Bool(_) => RtdeType::Bool,
            Value::Uint8(_) => RtdeType::Uint8,
            Value::Uint32(_) => RtdeType::Uint32,
            Value::Uint64(_) => RtdeType::Uint64,
            Value::Int32(_) => RtdeType::Int32,
            Value::Double(_) => RtdeType::Double,
            Value::Vector3d(_) => RtdeType::Vector3d,
            Value::Vector6d(_) => RtdeType::Vector6d,
            Value::Vector6Int32(_) => RtdeType::Vector6Int32,
            Value::Vector6Uint32(_) => RtdeType::Vector6Uint32,
        }
    }

    /// The zero of `ty` (what a controller reports for a register nobody wrote).
    pub fn zero(ty: RtdeType) -> Value {
        match ty {
            RtdeType::Bool => Value::Bool(false),
            RtdeType::Uint8 => Value::Uint8(0),
            RtdeType::Uint32 => Value::Uint32(0),
            RtdeType::Uint64 => Value::Uint64(0),
            RtdeType::Int32 => Value::Int32(0),
            RtdeType::Double => Value::Double(0.0),
            RtdeType::Vector3d => Value::Vector3d([0.0; 3]),
            RtdeType::Vector6d => Value::Vector6d([0.0; 6]),
            RtdeType::Vector6Int32 => Value::Vector6Int32([0; 6]),
            RtdeType::Vector6Uint32 => Value::Vector6Uint32([0; 6]),
        }
    }

    /// Appends the big-endian packing.
    pub fn pack(&self, out: &mut Vec<u8>) {
        match *self {
            Value::Bool(b) => out.push(u8::from(b)),
            Value::Uint8(v) => out.push(v),
            Value::Uint32(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Uint64(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Int32(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Double(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Vector3d(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6d(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6Int32(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6Uint32(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
        }
    }

    /// Reads one `ty` from the front of `bytes`; returns it and the bytes it took.
    pub fn unpack(ty: RtdeType, bytes: &[u8]) -> Result<(Value, usize), RtdeError> {
        let n = ty.size();
        let b = bytes.get(..n).ok_or(RtdeError::Truncated {
            what: ty.name(),
            need: n,
            have: bytes.len(),
        })?;
        let v = match ty {
            RtdeType::Bool => match b[0] {
                0 => Value::Bool(false),
                1 => Value::Bool(true),
                other => return Err(RtdeError::BadBool(other)),
            },
            RtdeType::Uint8 => Value::Uint8(b[0]),
            RtdeType::Uint32 => Value::Uint32(u32::from_be_bytes(word(b))),
            RtdeType::Uint64 => Value::Uint64(u64::from_be_bytes(dword(b))),
            RtdeType::Int32 => Value::Int32(i32::from_be_bytes(word(b))),
            RtdeType::Double => Value::Double(f64::from_be_bytes(dword(b))),
            RtdeType::Vector3d => Value::Vector3d(std::array::from_fn(|i| {
                f64::from_be_bytes(dword(&b[8 * i..]))
            })),
            RtdeType::Vector6d => Value::Vector6d(std::array::from_fn(|i| {
                f64::from_be_bytes(dword(&b[8 * i..]))
            })),
            RtdeType::Vector6Int32 => Value::Vector6Int32(std::array::from_fn(|i| {
                i32::from_be_bytes(word(&b[4 * i..]))
            })),
            RtdeType::Vector6Uint32 => Value::Vector6Uint32(std::array::from_fn(|i| {
                u32::from_be_bytes(word(&b[4 * i..]))
            })),
        };
        Ok((v, n))
    }

    /// The value as a double, for `DOUBLE` fields.
    pub fn as_f64(&self) -> Option<f64> {
        match *self {
            Value::Double(v) => Some(v),
            _ => None,
        }
    }

    /// The value as six doubles, for `VECTOR6D` fields.
    pub fn as_vector6d(&self) -> Option<[f64; 6]> {
        match *self {
            Value::Vector6d(v) => Some(v),
            _ => None,
        }
    }

    /// The value as an integer, for the integer scalar types (`UINT64` above `i64::MAX` is
    /// not an integer here).
    pub fn as_i64(&self) -> Option<i64> {
        match *self {
            Value::Bool(b) => Some(i64::from(b)),
            Value::Uint8(v) => Some(i64::from(v)),
            Value::Uint32(v) => Some(i64::from(v)),
            Value::Int32(v) => Some(i64::from(v)),
            Value::Uint64(v) => i64::try_from(v).ok(),
            _ => None,
        }
    }
}

// The callers slice `b` to at least the type's size first, so these copies cannot run short;
// `copy_from_slice` on exact 4- and 8-byte windows states that.
fn word(b: &[u8]) -> [u8; 4] {
    let mut w = [0; 4];
    w.copy_from_slice(&b[..4]);
    w
}

fn dword(b: &[u8]) -> [u8; 8] {
    let mut w = [0; 8];
    w.copy_from_slice(&b[..8]);
    w
}
