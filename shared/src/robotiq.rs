//! The Robotiq 2F-85's registers, as its instruction manual defines them, and their units:
//! what both gripper transports (the URCap's socket on TCP 63352 and Modbus RTU) carry.
//!
//! Requests: `rACT` activate, `rGTO` go to the request, `rATR` automatic release, `rPR`
//! position (0 open … 255 closed), `rSP` speed, `rFR` force. Status: `gACT`, `gGTO`, `gSTA`
//! (0 reset, 1 activating, 3 activated), `gOBJ` (object detection), `gFLT` (fault), `gPR` (the
//! position request echoed), `gPO` (finger position), `gCU` (current).

use crate::tool::{FORCE_N, SPEED_MM_S, STROKE_MM};

/// The URCap socket's port.
pub const SOCKET_PORT: u16 = 63352;

/// The 2F-85's Modbus slave id.
pub const MODBUS_SLAVE: u8 = 9;
/// First output (request) register, written with function 16.
pub const MODBUS_REQUEST_REGISTER: u16 = 0x03E8;
/// First input (status) register, read with function 4.
pub const MODBUS_STATUS_REGISTER: u16 = 0x07D0;

/// The position byte (0 open, 255 closed) for an opening.
pub fn position_byte(width_mm: f64) -> u8 {
    ((STROKE_MM - width_mm.clamp(0.0, STROKE_MM)) / STROKE_MM * 255.0).round() as u8
}

/// The opening (mm) a position byte stands for.
pub fn width_mm(byte: u8) -> f64 {
    STROKE_MM * (1.0 - f64::from(byte) / 255.0)
}

fn to_byte(v: f64, (lo, hi): (f64, f64)) -> u8 {
    ((v.clamp(lo, hi) - lo) / (hi - lo) * 255.0).round() as u8
}

fn from_byte(b: u8, (lo, hi): (f64, f64)) -> f64 {
    lo + f64::from(b) / 255.0 * (hi - lo)
}

/// The speed byte for a finger speed (mm/s), 20–150 mm/s.
pub fn speed_byte(mm_s: f64) -> u8 {
    to_byte(mm_s, SPEED_MM_S)
}

/// The finger speed (mm/s) a speed byte stands for.
pub fn speed_mm_s(byte: u8) -> f64 {
    from_byte(byte, SPEED_MM_S)
}

/// The force byte for a grip force (N), 20–235 N.
pub fn force_byte(n: f64) -> u8 {
    to_byte(n, FORCE_N)
}

/// The grip force (N) a force byte stands for.
pub fn force_n(byte: u8) -> f64 {
    from_byte(byte, FORCE_N)
}

/// `gSTA` once activation is complete.
pub const STA_ACTIVATED: u8 = 3;

/// `gOBJ`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObjectStatus {
    /// 0: fingers moving toward the request.
    Moving,
    /// 1: stopped on an object while opening.
    StoppedOpening,
    /// 2: stopped on an object while closing (a grasp).
    StoppedClosing,
    /// 3: at the request, no object.
    AtRequest,
}

impl ObjectStatus {
    /// From the register's two bits.
    pub fn from_code(c: u8) -> Self {
        match c & 3 {
            0 => ObjectStatus::Moving,
            1 => ObjectStatus::StoppedOpening,
            2 => ObjectStatus::StoppedClosing,
            _ => ObjectStatus::AtRequest,
        }
    }

    /// The register value.
    pub fn code(self) -> u8 {
        match self {
            ObjectStatus::Moving => 0,
            ObjectStatus::StoppedOpening => 1,
            ObjectStatus::StoppedClosing => 2,
            ObjectStatus::AtRequest => 3,
        }
    }

    /// Whether the fingers stopped on something.
    pub fn object(self) -> bool {
        matches!(
            self,
            ObjectStatus::StoppedOpening | ObjectStatus::StoppedClosing
        )
    }
}

/// What a `gFLT` code means (the 2F-85 manual's fault table); `None` for 0 (no fault).
pub fn fault_name(code: u8) -> Option<&'static str> {
    Some(match code {
        0x00 => return None,
        0x05 => "action delayed: activation (reactivation) must complete first",
        0x07 => "the activation bit must be set before an action",
        0x08 => "maximum operating temperature exceeded: let it cool",
        0x09 => "no communication for at least one second",
        0x0A => "under minimum operating voltage",
        0x0B => "automatic release in progress",
        0x0C => "internal fault: contact Robotiq support",
        0x0D => "activation fault: check that nothing obstructs the fingers",
        0x0E => "overcurrent triggered",
        0x0F => "automatic release completed",
        _ => "unknown fault code",
    })
}

/// A variable of the URCap socket protocol (`GET VAR` / `SET VAR value`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Var {
    /// rACT / gACT.
    Act,
    /// rGTO / gGTO.
    Gto,
    /// rATR.
    Atr,
    /// rARD (release direction).
    Ard,
    /// rPR (set) / gPO (get): position.
    Pos,
    /// rSP.
    Spe,
    /// rFR.
    For,
    /// gSTA.
    Sta,
    /// gPR: the position request echoed.
    Pre,
    /// gOBJ.
    Obj,
    /// gFLT.
    Flt,
}

impl Var {
    const ALL: [(Var, &'static str); 11] = [
        (Var::Act, "ACT"),
        (Var::Gto, "GTO"),
        (Var::Atr, "ATR"),
        (Var::Ard, "ARD"),
        (Var::Pos, "POS"),
        (Var::Spe, "SPE"),
        (Var::For, "FOR"),
        (Var::Sta, "STA"),
        (Var::Pre, "PRE"),
        (Var::Obj, "OBJ"),
        (Var::Flt, "FLT"),
    ];

    /// The name on the socket.
    pub fn name(self) -> &'static str {
        Self::ALL.iter().find(|e| e.0 == self).map_or("?", |e| e.1)
    }

    /// The variable a name stands for.
    pub fn from_name(n: &str) -> Option<Var> {
        Self::ALL.iter().find(|e| e.1 == n).map(|e| e.0)
    }
}

/// The request registers (what the driver writes to 0x03E8…0x03EA).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Request {
    /// rACT.
    pub act: bool,
    /// rGTO.
    pub gto: bool,
    /// rATR.
    pub atr: bool,
    /// rARD.
    pub ard: bool,
    /// rPR.
    pub pr: u8,
    /// rSP.
    pub sp: u8,
    /// rFR.
    pub fr: u8,
}

impl Request {
    /// The three registers: action request and a reserved byte, a reserved byte and rPR,
    /// rSP and rFR (each register's high byte first).
    pub fn to_registers(self) -> [u16; 3] {
        let action = u16::from(self.act)
            | u16::from(self.gto) << 3
            | u16::from(self.atr) << 4
            | u16::from(self.ard) << 5;
        [
            action << 8,
            u16::from(self.pr),
            u16::from(self.sp) << 8 | u16::from(self.fr),
        ]
    }

    /// The request three registers carry.
    pub fn from_registers(r: [u16; 3]) -> Self {
        let action = (r[0] >> 8) as u8;
        Self {
            act: action & 1 != 0,
            gto: action & 1 << 3 != 0,
            atr: action & 1 << 4 != 0,
            ard: action & 1 << 5 != 0,
            pr: (r[1] & 0xFF) as u8,
            sp: (r[2] >> 8) as u8,
            fr: (r[2] & 0xFF) as u8,
        }
    }
}

/// The status registers (0x07D0…0x07D2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Status {
    /// gACT.
    pub act: bool,
    /// gGTO.
    pub gto: bool,
    /// gSTA.
    pub sta: u8,
    /// gOBJ.
    pub obj: u8,
    /// gFLT.
    pub flt: u8,
    /// gPR.
    pub gpr: u8,
    /// gPO.
    pub po: u8,
    /// gCU.
    pub cu: u8,
}

impl Status {
    /// The three registers: gripper status and a reserved byte, fault status and gPR, gPO and
    /// gCU.
    pub fn to_registers(self) -> [u16; 3] {
        let status = u16::from(self.act)
            | u16::from(self.gto) << 3
            | u16::from(self.sta & 3) << 4
            | u16::from(self.obj & 3) << 6;
        [
            status << 8,
            u16::from(self.flt & 0x0F) << 8 | u16::from(self.gpr),
            u16::from(self.po) << 8 | u16::from(self.cu),
        ]
    }

    /// The status three registers carry.
    pub fn from_registers(r: [u16; 3]) -> Self {
        let status = (r[0] >> 8) as u8;
        Self {
            act: status & 1 != 0,
            gto: status & 1 << 3 != 0,
            sta: status >> 4 & 3,
            obj: status >> 6 & 3,
            flt: (r[1] >> 8) as u8 & 0x0F,
            gpr: (r[1] & 0xFF) as u8,
            po: (r[2] >> 8) as u8,
            cu: (r[2] & 0xFF) as u8,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_map_onto_bytes_at_the_ends_of_their_ranges() {
        assert_eq!(position_byte(85.0), 0);
        assert_eq!(position_byte(0.0), 255);
        assert_eq!(width_mm(0), 85.0);
        assert_eq!(speed_byte(20.0), 0);
        assert_eq!(speed_byte(150.0), 255);
        assert_eq!(force_byte(235.0), 255);
        assert!((force_n(force_byte(60.0)) - 60.0).abs() < 0.5);
        assert!((speed_mm_s(speed_byte(100.0)) - 100.0).abs() < 0.3);
        for b in [0u8, 1, 127, 254, 255] {
            assert_eq!(position_byte(width_mm(b)), b);
        }
    }

    #[test]
    fn registers_pack_as_the_manual_lays_them_out() {
        // The manual's activation request: rACT in the high byte of 0x03E8.
        let act = Request {
            act: true,
            ..Request::default()
        };
        assert_eq!(act.to_registers(), [0x0100, 0, 0]);
        // Its "close at full speed and force": rACT + rGTO, rPR 0xFF, rSP 0xFF, rFR 0xFF.
        let close = Request {
            act: true,
            gto: true,
            pr: 0xFF,
            sp: 0xFF,
            fr: 0xFF,
            ..Request::default()
        };
        assert_eq!(close.to_registers(), [0x0900, 0x00FF, 0xFFFF]);
        assert_eq!(Request::from_registers(close.to_registers()), close);
        // Activated (gACT, gSTA 3): 0x31 in the status byte.
        let st = Status {
            act: true,
            sta: 3,
            po: 0x20,
            ..Status::default()
        };
        assert_eq!(st.to_registers(), [0x3100, 0x0000, 0x2000]);
        assert_eq!(Status::from_registers(st.to_registers()), st);
    }

    #[test]
    fn faults_and_object_bits_are_named() {
        assert_eq!(fault_name(0), None);
        assert!(fault_name(0x07).unwrap().contains("activation bit"));
        assert!(ObjectStatus::from_code(2).object());
        assert!(!ObjectStatus::from_code(3).object());
        assert_eq!(Var::from_name("OBJ"), Some(Var::Obj));
        assert_eq!(Var::Flt.name(), "FLT");
    }
}
