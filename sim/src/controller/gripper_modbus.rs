//! The 2F-85 as a Modbus RTU slave (id 9): function 04 on the status registers 0x07D0…0x07D2,
//! function 16 on the request registers 0x03E8…0x03EA, over any byte stream — the controller's
//! tool-communication bridge on TCP, or a serial line.

use super::Shared;
use agile_shared::modbus_rtu::{self, SlaveRequest};
use agile_shared::robotiq::{
    Request, Var, MODBUS_REQUEST_REGISTER, MODBUS_SLAVE, MODBUS_STATUS_REGISTER,
};
use std::io::{Read, Write};
use std::net::TcpStream;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

/// Serves one TCP client of the tool bridge.
pub(crate) fn serve(stream: TcpStream, shared: Arc<Shared>, _id: u64) {
    let _ = stream.set_read_timeout(Some(Duration::from_millis(200)));
    let Ok(w) = stream.try_clone() else {
        return;
    };
    serve_stream(stream, w, &shared);
}

/// Answers requests on `r` / `w` until the stream closes or the controller stops.
pub(crate) fn serve_stream(mut r: impl Read, mut w: impl Write, shared: &Shared) {
    let mut buf: Vec<u8> = Vec::with_capacity(256);
    let mut chunk = [0u8; 256];
    while !shared.stop.load(Ordering::Relaxed) {
        match r.read(&mut chunk) {
            Ok(0) => return,
            Ok(n) => buf.extend_from_slice(&chunk[..n]),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                // A silence ends a frame on a serial line: what is left is garbage.
                buf.clear();
                continue;
            }
            Err(_) => return,
        }
        while let Some(len) = modbus_rtu::request_len(&buf) {
            if buf.len() < len {
                break;
            }
            let frame: Vec<u8> = buf.drain(..len).collect();
            // Frames with a bad CRC, or for another slave, get no answer (as on a bus).
            let Ok((slave, req)) = modbus_rtu::parse_request(&frame) else {
                continue;
            };
            if slave != MODBUS_SLAVE {
                continue;
            }
            let answer = answer(shared, req);
            if w.write_all(&answer).is_err() {
                return;
            }
        }
        if buf.len() > 512 {
            buf.clear();
        }
    }
}

fn answer(shared: &Shared, req: SlaveRequest) -> Vec<u8> {
    const ILLEGAL_FUNCTION: u8 = 1;
    const ILLEGAL_ADDRESS: u8 = 2;
    let s = MODBUS_SLAVE;
    match req {
        SlaveRequest::ReadInput { address, count } => {
            let first = usize::from(address.wrapping_sub(MODBUS_STATUS_REGISTER));
            let n = usize::from(count);
            if address < MODBUS_STATUS_REGISTER || first + n > 3 || n == 0 {
                return modbus_rtu::exception(s, modbus_rtu::READ_INPUT_REGISTERS, ILLEGAL_ADDRESS);
            }
            let regs = shared.core().gripper_status().to_registers();
            modbus_rtu::read_answer(s, &regs[first..first + n])
        }
        SlaveRequest::Write { address, values } => {
            // The driver writes the three request registers from the first (the manual's
            // examples do); a partial write keeps the others.
            let first = usize::from(address.wrapping_sub(MODBUS_REQUEST_REGISTER));
            if address < MODBUS_REQUEST_REGISTER || first + values.len() > 3 {
                return modbus_rtu::exception(
                    s,
                    modbus_rtu::WRITE_MULTIPLE_REGISTERS,
                    ILLEGAL_ADDRESS,
                );
            }
            let mut core = shared.core();
            let mut regs = core.gripper_request().to_registers();
            regs[first..first + values.len()].copy_from_slice(&values);
            let r = Request::from_registers(regs);
            let pairs = [
                (Var::Act, u8::from(r.act)),
                (Var::Atr, u8::from(r.atr)),
                (Var::Ard, u8::from(r.ard)),
                (Var::Pos, r.pr),
                (Var::Spe, r.sp),
                (Var::For, r.fr),
                (Var::Gto, u8::from(r.gto)),
            ];
            core.gripper_set(&pairs);
            // At most three registers (checked above).
            modbus_rtu::write_answer(s, address, values.len() as u16)
        }
        SlaveRequest::Other(f) => modbus_rtu::exception(s, f, ILLEGAL_FUNCTION),
    }
}
