//! Modbus RTU framing for the two functions a Robotiq gripper uses — 04 (read input registers)
//! and 16 (write multiple registers) — and exception answers: `slave, function, data, CRC-16`
//! (polynomial 0xA001 reflected, initial 0xFFFF, low byte first), as the Modbus over serial
//! line specification defines it. No I/O: the gripper driver and the simulated gripper frame
//! and parse with it over whatever carries the bytes.

/// Read input registers.
pub const READ_INPUT_REGISTERS: u8 = 0x04;
/// Write multiple registers.
pub const WRITE_MULTIPLE_REGISTERS: u8 = 0x10;

/// Why bytes are not the Modbus frame expected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ModbusError {
    /// The CRC does not match.
    #[error("Modbus CRC mismatch: frame says {got:04X}, bytes give {want:04X}")]
    Crc {
        /// CRC in the frame.
        got: u16,
        /// CRC of the bytes.
        want: u16,
    },
    /// A frame too short for its function.
    #[error("Modbus frame of {0} bytes is too short")]
    Short(usize),
    /// The slave answered with an exception.
    #[error("Modbus exception {code:02X} ({}) to function {function:02X}", exception_name(*.code))]
    Exception {
        /// The function asked for.
        function: u8,
        /// The exception code.
        code: u8,
    },
    /// An answer from another slave, or to another function, or of another size.
    #[error("Modbus answer does not match the request: {0}")]
    Mismatch(&'static str),
    /// More registers than one frame carries.
    #[error("{0} registers do not fit one Modbus frame (at most 123 written, 125 read)")]
    TooMany(usize),
}

/// The name of an exception code.
pub fn exception_name(code: u8) -> &'static str {
    match code {
        1 => "illegal function",
        2 => "illegal data address",
        3 => "illegal data value",
        4 => "slave device failure",
        6 => "slave device busy",
        _ => "unknown exception",
    }
}

/// CRC-16/MODBUS of `bytes`.
pub fn crc16(bytes: &[u8]) -> u16 {
    let mut crc: u16 = 0xFFFF;
    for &b in bytes {
        crc ^= u16::from(b);
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xA001
            } else {
                crc >> 1
            };
        }
    }
    crc
}

fn seal(mut frame: Vec<u8>) -> Vec<u8> {
    let crc = crc16(&frame);
    frame.extend_from_slice(&crc.to_le_bytes());
    frame
}

/// Checks the CRC and returns the frame without it.
pub fn unseal(frame: &[u8]) -> Result<&[u8], ModbusError> {
    if frame.len() < 4 {
        return Err(ModbusError::Short(frame.len()));
    }
    let (body, crc) = frame.split_at(frame.len() - 2);
    let got = u16::from_le_bytes([crc[0], crc[1]]);
    let want = crc16(body);
    if got != want {
        return Err(ModbusError::Crc { got, want });
    }
    Ok(body)
}

/// Function 04 request.
pub fn read_input_registers(slave: u8, address: u16, count: u16) -> Result<Vec<u8>, ModbusError> {
    if count == 0 || count > 125 {
        return Err(ModbusError::TooMany(usize::from(count)));
    }
    let mut f = vec![slave, READ_INPUT_REGISTERS];
    f.extend_from_slice(&address.to_be_bytes());
    f.extend_from_slice(&count.to_be_bytes());
    Ok(seal(f))
}

/// Function 16 request.
pub fn write_multiple_registers(
    slave: u8,
    address: u16,
    values: &[u16],
) -> Result<Vec<u8>, ModbusError> {
    if values.is_empty() || values.len() > 123 {
        return Err(ModbusError::TooMany(values.len()));
    }
    let mut f = vec![slave, WRITE_MULTIPLE_REGISTERS];
    f.extend_from_slice(&address.to_be_bytes());
    // At most 123 registers (checked above): the counts fit their fields.
    f.extend_from_slice(&(values.len() as u16).to_be_bytes());
    f.push((2 * values.len()) as u8);
    for v in values {
        f.extend_from_slice(&v.to_be_bytes());
    }
    Ok(seal(f))
}

/// The length of the answer to `function` (for `count` registers read), known from its first
/// two bytes: exceptions are 5 bytes.
pub fn answer_len(function: u8, count: u16, second_byte: u8) -> usize {
    if second_byte & 0x80 != 0 {
        5
    } else if function == READ_INPUT_REGISTERS {
        5 + 2 * usize::from(count)
    } else {
        8
    }
}

fn check_answer(slave: u8, function: u8, frame: &[u8]) -> Result<&[u8], ModbusError> {
    let body = unseal(frame)?;
    if body[0] != slave {
        return Err(ModbusError::Mismatch("another slave answered"));
    }
    if body[1] == function | 0x80 {
        return Err(ModbusError::Exception {
            function,
            code: body.get(2).copied().unwrap_or(0),
        });
    }
    if body[1] != function {
        return Err(ModbusError::Mismatch("answer to another function"));
    }
    Ok(&body[2..])
}

/// The registers of a function 04 answer.
pub fn parse_read_answer(slave: u8, count: u16, frame: &[u8]) -> Result<Vec<u16>, ModbusError> {
    let data = check_answer(slave, READ_INPUT_REGISTERS, frame)?;
    let n = usize::from(count);
    if data.first().copied().map(usize::from) != Some(2 * n) || data.len() != 1 + 2 * n {
        return Err(ModbusError::Mismatch("register count"));
    }
    Ok(data[1..]
        .chunks(2)
        .map(|c| u16::from_be_bytes([c[0], c[1]]))
        .collect())
}

/// Checks a function 16 answer (it echoes address and count).
pub fn parse_write_answer(
    slave: u8,
    address: u16,
    count: u16,
    frame: &[u8],
) -> Result<(), ModbusError> {
    let data = check_answer(slave, WRITE_MULTIPLE_REGISTERS, frame)?;
    let mut want = address.to_be_bytes().to_vec();
    want.extend_from_slice(&count.to_be_bytes());
    if data != want.as_slice() {
        return Err(ModbusError::Mismatch("address or count echo"));
    }
    Ok(())
}

/// A request as a slave reads it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SlaveRequest {
    /// Function 04.
    ReadInput {
        /// First register.
        address: u16,
        /// How many.
        count: u16,
    },
    /// Function 16.
    Write {
        /// First register.
        address: u16,
        /// The values.
        values: Vec<u16>,
    },
    /// Any other function (answered with exception 1).
    Other(u8),
}

/// The length of the request whose first bytes are `head` (at least 7 bytes for function 16,
/// 2 otherwise), or `None` when more bytes are needed to know.
pub fn request_len(head: &[u8]) -> Option<usize> {
    match *head.get(1)? {
        READ_INPUT_REGISTERS => Some(8),
        WRITE_MULTIPLE_REGISTERS => head.get(6).map(|&n| 9 + usize::from(n)),
        // Unknown functions: the common 8-byte request shape.
        _ => Some(8),
    }
}

/// Reads a whole request frame (slave, request).
pub fn parse_request(frame: &[u8]) -> Result<(u8, SlaveRequest), ModbusError> {
    let body = unseal(frame)?;
    if body.len() < 2 {
        return Err(ModbusError::Short(frame.len()));
    }
    let be = |i: usize| u16::from_be_bytes([body[i], body[i + 1]]);
    let req = match body[1] {
        READ_INPUT_REGISTERS if body.len() == 6 => SlaveRequest::ReadInput {
            address: be(2),
            count: be(4),
        },
        WRITE_MULTIPLE_REGISTERS if body.len() >= 7 => {
            let count = usize::from(be(4));
            if usize::from(body[6]) != 2 * count || body.len() != 7 + 2 * count {
                return Err(ModbusError::Mismatch("byte count"));
            }
            SlaveRequest::Write {
                address: be(2),
                values: (0..count).map(|i| be(7 + 2 * i)).collect(),
            }
        }
        READ_INPUT_REGISTERS | WRITE_MULTIPLE_REGISTERS => {
            return Err(ModbusError::Short(frame.len()))
        }
        other => SlaveRequest::Other(other),
    };
    Ok((body[0], req))
}

/// A function 04 answer.
pub fn read_answer(slave: u8, values: &[u16]) -> Vec<u8> {
    // A slave answers at most 125 registers (its caller checks the request).
    let mut f = vec![
        slave,
        READ_INPUT_REGISTERS,
        (2 * values.len().min(125)) as u8,
    ];
    for v in values.iter().take(125) {
        f.extend_from_slice(&v.to_be_bytes());
    }
    seal(f)
}

/// A function 16 answer.
pub fn write_answer(slave: u8, address: u16, count: u16) -> Vec<u8> {
    let mut f = vec![slave, WRITE_MULTIPLE_REGISTERS];
    f.extend_from_slice(&address.to_be_bytes());
    f.extend_from_slice(&count.to_be_bytes());
    seal(f)
}

/// An exception answer.
pub fn exception(slave: u8, function: u8, code: u8) -> Vec<u8> {
    seal(vec![slave, function | 0x80, code])
}

#[cfg(test)]
mod tests {
    use super::*;

    // The 2F-85 instruction manual's Modbus RTU examples (slave 9).
    const CLEAR_ACT: [u8; 15] = [
        0x09, 0x10, 0x03, 0xE8, 0x00, 0x03, 0x06, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x73, 0x30,
    ];
    const SET_ACT: [u8; 15] = [
        0x09, 0x10, 0x03, 0xE8, 0x00, 0x03, 0x06, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x72, 0xE1,
    ];
    const READ_STATUS: [u8; 8] = [0x09, 0x04, 0x07, 0xD0, 0x00, 0x03, 0xB1, 0xCE];

    #[test]
    fn requests_match_the_grippers_manual_byte_for_byte() {
        assert_eq!(
            write_multiple_registers(9, 0x03E8, &[0, 0, 0]).unwrap(),
            CLEAR_ACT
        );
        assert_eq!(
            write_multiple_registers(9, 0x03E8, &[0x0100, 0, 0]).unwrap(),
            SET_ACT
        );
        assert_eq!(read_input_registers(9, 0x07D0, 3).unwrap(), READ_STATUS);
        assert_eq!(
            parse_request(&SET_ACT).unwrap(),
            (
                9,
                SlaveRequest::Write {
                    address: 0x03E8,
                    values: vec![0x0100, 0, 0]
                }
            )
        );
        assert_eq!(request_len(&SET_ACT[..7]), Some(15));
        assert_eq!(request_len(&READ_STATUS[..2]), Some(8));
    }

    #[test]
    fn answers_round_trip_and_a_bad_crc_or_an_exception_is_named() {
        let a = read_answer(9, &[0x3100, 0x0000, 0x0000]);
        assert_eq!(answer_len(READ_INPUT_REGISTERS, 3, a[1]), a.len());
        assert_eq!(
            parse_read_answer(9, 3, &a).unwrap(),
            vec![0x3100, 0x0000, 0x0000]
        );
        let w = write_answer(9, 0x03E8, 3);
        parse_write_answer(9, 0x03E8, 3, &w).unwrap();
        let mut bad = w.clone();
        bad[3] ^= 1;
        assert!(matches!(
            parse_write_answer(9, 0x03E8, 3, &bad),
            Err(ModbusError::Crc { .. })
        ));
        let e = exception(9, WRITE_MULTIPLE_REGISTERS, 2);
        assert_eq!(answer_len(WRITE_MULTIPLE_REGISTERS, 3, e[1]), 5);
        let err = parse_write_answer(9, 0x03E8, 3, &e).unwrap_err();
        assert!(err.to_string().contains("illegal data address"), "{err}");
        assert_eq!(
            parse_write_answer(8, 0x03E8, 3, &w),
            Err(ModbusError::Mismatch("another slave answered"))
        );
    }
}
