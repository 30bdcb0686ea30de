//! The 2F-85 at register level around the world's gripper: activation, go-to, the status
//! registers, and faults. Both of the controller's gripper ports (the URCap socket here, Modbus
//! later) read and write it.

use crate::world::World;
use agile_shared::robotiq::{
    force_n, position_byte, speed_mm_s, width_mm, ObjectStatus, Var, STA_ACTIVATED,
};

/// How long activation takes (s): the real gripper opens and closes fully, about 1–2 s.
pub const ACTIVATION_S: f64 = 1.0;

/// The gripper's registers.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct GripperRegisters {
    /// rACT.
    pub act: u8,
    /// rGTO.
    pub gto: u8,
    /// rATR.
    pub atr: u8,
    /// rARD.
    pub ard: u8,
    /// rPR.
    pub pr: u8,
    /// rSP.
    pub sp: u8,
    /// rFR.
    pub fr: u8,
    /// gSTA.
    pub sta: u8,
    /// gFLT.
    pub flt: u8,
    /// gPR: the request the fingers are going to (latched at go-to).
    pub gpr: u8,
    activating_s: f64,
}

impl GripperRegisters {
    /// Writes `var` (values are bytes: anything above 255 is refused by the caller).
    pub fn set(&mut self, var: Var, v: u8) -> bool {
        match var {
            Var::Act => {
                if v == 0 {
                    *self = GripperRegisters {
                        pr: self.pr,
                        sp: self.sp,
                        fr: self.fr,
                        ..GripperRegisters::default()
                    };
                } else if self.act == 0 {
                    self.act = 1;
                    self.sta = 1;
                    self.activating_s = ACTIVATION_S;
                }
            }
            Var::Gto => self.gto = u8::from(v != 0),
            Var::Atr => self.atr = u8::from(v != 0),
            Var::Ard => self.ard = u8::from(v != 0),
            Var::Pos => self.pr = v,
            Var::Spe => self.sp = v,
            Var::For => self.fr = v,
            // Status registers are read-only.
            Var::Sta | Var::Pre | Var::Obj | Var::Flt => return false,
        }
        true
    }

    /// After a write: a go-to on an activated gripper moves the fingers; one before activation
    /// is the manual's fault 0x07.
    pub fn apply(&mut self, world: &mut World) {
        if self.gto == 0 {
            return;
        }
        if self.act == 0 {
            self.flt = 0x07;
            return;
        }
        if self.sta != STA_ACTIVATED || self.flt != 0 {
            return;
        }
        self.gpr = self.pr;
        // Bytes map inside the gripper's ranges, so the world accepts them.
        let _ = world.grip(width_mm(self.pr), speed_mm_s(self.sp), force_n(self.fr));
    }

    /// Advances activation by `dt_s`.
    pub fn tick(&mut self, dt_s: f64, world: &mut World) {
        if self.act == 1 && self.sta != STA_ACTIVATED {
            self.activating_s -= dt_s;
            if self.activating_s <= 0.0 {
                self.sta = STA_ACTIVATED;
                self.flt = 0;
                // Activation ends with the fingers open.
                let _ = world.grip(width_mm(0), speed_mm_s(255), force_n(0));
                self.gpr = 0;
            }
        }
    }

    /// Reads `var`.
    pub fn get(&self, var: Var, world: &World) -> u8 {
        let g = world.gripper();
        match var {
            Var::Act => self.act,
            Var::Gto => self.gto,
            Var::Atr => self.atr,
            Var::Ard => self.ard,
            Var::Spe => self.sp,
            Var::For => self.fr,
            Var::Sta => self.sta,
            Var::Flt => self.flt,
            Var::Pre => self.gpr,
            Var::Pos => position_byte(g.width_mm()),
            Var::Obj => {
                let s = if self.sta != STA_ACTIVATED || self.gto == 0 {
                    ObjectStatus::Moving
                } else if g.object_detected() {
                    ObjectStatus::StoppedClosing
                } else if g.settled() {
                    ObjectStatus::AtRequest
                } else {
                    ObjectStatus::Moving
                };
                s.code()
            }
        }
    }
}
