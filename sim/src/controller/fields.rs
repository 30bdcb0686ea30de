//! RTDE field names mapped onto the simulated controller's state, resolved once when a recipe
//! is set up so that streaming does no string work.
//!
//! Fields the model computes: time, joint targets and positions and velocities, TCP pose,
//! speed and wrench, modes, status bits, registers. Fields it does not model (currents,
//! voltages, temperatures, analog I/O, accelerometer, payload) are streamed as zeros of their
//! type, and inputs it does not model (digital and analog outputs, speed slider, external
//! wrench) are accepted and have no effect.

use super::core::{Core, REGISTERS};
use agile_shared::rtde::{
    input_type, output_type, robot_status, RobotMode, RtdeType, RuntimeState, Value,
};

/// An output field, resolved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Out {
    /// `timestamp`.
    Timestamp,
    /// `target_q`.
    TargetQ,
    /// `target_qd`, `target_qdd` and other targets the model does not separate: the actual.
    TargetQd,
    /// `actual_q`.
    ActualQ,
    /// `actual_qd`.
    ActualQd,
    /// `actual_TCP_pose` / `target_TCP_pose`.
    TcpPose,
    /// `actual_TCP_speed` / `target_TCP_speed`.
    TcpSpeed,
    /// `actual_TCP_force` (and `ft_raw_wrench`).
    TcpForce,
    /// `tcp_force_scalar`.
    TcpForceScalar,
    /// `robot_mode`.
    RobotMode,
    /// `joint_mode`.
    JointMode,
    /// `safety_mode` / `safety_status`.
    SafetyMode,
    /// `safety_status_bits`.
    SafetyStatusBits,
    /// `robot_status_bits`.
    RobotStatusBits,
    /// `runtime_state`.
    RuntimeState,
    /// `speed_scaling` / `target_speed_fraction` (no slider in the model: 1).
    Unity,
    /// `output_int_register_N`.
    OutInt(usize),
    /// `output_double_register_N`.
    OutDouble(usize),
    /// `input_int_register_N` read back.
    InInt(usize),
    /// `input_double_register_N` read back.
    InDouble(usize),
    /// `output_bit_registers0_to_31` (0) / `32_to_63` (1).
    OutBitWord(usize),
    /// `input_bit_registers…` read back.
    InBitWord(usize),
    /// `output_bit_register_N`.
    OutBit(usize),
    /// `input_bit_register_N` read back.
    InBit(usize),
    /// A field the model does not compute.
    Zero(RtdeType),
}

/// An input field, resolved.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum In {
    /// `input_int_register_N`.
    Int(usize),
    /// `input_double_register_N`.
    Double(usize),
    /// `input_bit_registers0_to_31` / `32_to_63`.
    BitWord(usize),
    /// `input_bit_register_N`.
    Bit(usize),
    /// Accepted, no effect in the model.
    Unmodelled,
}

fn index(name: &str, prefix: &str) -> Option<usize> {
    name.strip_prefix(prefix)
        .and_then(|n| n.parse::<usize>().ok())
        .filter(|&n| n < 128)
}

/// The output field `name`, or `None` when a controller would answer `NOT_FOUND`.
pub fn resolve_output(name: &str) -> Option<(Out, RtdeType)> {
    let ty = output_type(name)?;
    let out = match name {
        "timestamp" => Out::Timestamp,
        "target_q" => Out::TargetQ,
        "target_qd" => Out::TargetQd,
        "actual_q" => Out::ActualQ,
        "actual_qd" => Out::ActualQd,
        "actual_TCP_pose" | "target_TCP_pose" => Out::TcpPose,
        "actual_TCP_speed" | "target_TCP_speed" => Out::TcpSpeed,
        "actual_TCP_force" | "ft_raw_wrench" => Out::TcpForce,
        "tcp_force_scalar" => Out::TcpForceScalar,
        "robot_mode" => Out::RobotMode,
        "joint_mode" => Out::JointMode,
        "safety_mode" | "safety_status" => Out::SafetyMode,
        "safety_status_bits" => Out::SafetyStatusBits,
        "robot_status_bits" => Out::RobotStatusBits,
        "runtime_state" => Out::RuntimeState,
        "speed_scaling" | "target_speed_fraction" => Out::Unity,
        "output_bit_registers0_to_31" => Out::OutBitWord(0),
        "output_bit_registers32_to_63" => Out::OutBitWord(1),
        "input_bit_registers0_to_31" => Out::InBitWord(0),
        "input_bit_registers32_to_63" => Out::InBitWord(1),
        n => {
            if let Some(i) = index(n, "output_int_register_") {
                Out::OutInt(i)
            } else if let Some(i) = index(n, "output_double_register_") {
                Out::OutDouble(i)
            } else if let Some(i) = index(n, "input_int_register_") {
                Out::InInt(i)
            } else if let Some(i) = index(n, "input_double_register_") {
                Out::InDouble(i)
            } else if let Some(i) = index(n, "output_bit_register_") {
                Out::OutBit(i)
            } else if let Some(i) = index(n, "input_bit_register_") {
                Out::InBit(i)
            } else {
                Out::Zero(ty)
            }
        }
    };
    Some((out, ty))
}

/// The input field `name`, or `None` when a controller would answer `NOT_FOUND`.
pub fn resolve_input(name: &str) -> Option<(In, RtdeType)> {
    let ty = input_type(name)?;
    let i = match name {
        "input_bit_registers0_to_31" => In::BitWord(0),
        "input_bit_registers32_to_63" => In::BitWord(1),
        n => {
            if let Some(i) = index(n, "input_int_register_") {
                In::Int(i)
            } else if let Some(i) = index(n, "input_double_register_") {
                In::Double(i)
            } else if let Some(i) = index(n, "input_bit_register_") {
                In::Bit(i)
            } else {
                In::Unmodelled
            }
        }
    };
    Some((i, ty))
}

fn bit(words: &[u64; 2], i: usize) -> bool {
    words[i / 64] >> (i % 64) & 1 == 1
}

fn word32(words: &[u64; 2], half: usize) -> u32 {
    // Bits 0..=31 and 32..=63 are the low word's halves.
    (words[0] >> (32 * half)) as u32
}

/// The value of `out` now. Register indices were range-checked by the field catalog.
pub fn value(core: &Core, out: Out) -> Value {
    let r = &core.regs;
    let reg = |i: usize| i.min(REGISTERS - 1);
    match out {
        Out::Timestamp => Value::Double(core.time_s),
        Out::TargetQ => Value::Vector6d(core.world.target_q()),
        Out::TargetQd | Out::ActualQd => Value::Vector6d(core.world.qd()),
        Out::ActualQ => Value::Vector6d(core.world.q()),
        Out::TcpPose => Value::Vector6d(core.tcp_pose),
        Out::TcpSpeed => Value::Vector6d(core.tcp_speed),
        Out::TcpForce => {
            let w = core.world.wrench();
            let (f, t) = (w.force_n, w.torque_nm);
            Value::Vector6d([f[0], f[1], f[2], t[0], t[1], t[2]])
        }
        Out::TcpForceScalar => {
            let f = core.world.wrench().force_n;
            Value::Double((f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt())
        }
        Out::RobotMode => Value::Int32(core.robot_mode.code()),
        Out::JointMode => {
            // 253 JOINT_RUNNING_MODE with brakes released, 255 JOINT_IDLE_MODE powered,
            // 239 JOINT_POWER_OFF_MODE.
            let m = match core.robot_mode {
                RobotMode::Running => 253,
                RobotMode::Idle | RobotMode::PowerOn => 255,
                _ => 239,
            };
            Value::Vector6Int32([m; 6])
        }
        Out::SafetyMode => Value::Int32(core.safety.code()),
        Out::SafetyStatusBits => Value::Uint32(core.safety.status_bits()),
        Out::RobotStatusBits => {
            let mut b = 0;
            if matches!(
                core.robot_mode,
                RobotMode::PowerOn | RobotMode::Idle | RobotMode::Running | RobotMode::Backdrive
            ) {
                b |= robot_status::POWER_ON;
            }
            if core.runtime == RuntimeState::Playing {
                b |= robot_status::PROGRAM_RUNNING;
            }
            Value::Uint32(b)
        }
        Out::RuntimeState => Value::Uint32(core.runtime.code()),
        Out::Unity => Value::Double(1.0),
        Out::OutInt(i) => Value::Int32(r.out_int[reg(i)]),
        Out::OutDouble(i) => Value::Double(r.out_double[reg(i)]),
        Out::InInt(i) => Value::Int32(r.in_int[reg(i)]),
        Out::InDouble(i) => Value::Double(r.in_double[reg(i)]),
        Out::OutBitWord(h) => Value::Uint32(word32(&r.out_bits, h)),
        Out::InBitWord(h) => Value::Uint32(word32(&r.in_bits, h)),
        Out::OutBit(i) => Value::Bool(bit(&r.out_bits, i)),
        Out::InBit(i) => Value::Bool(bit(&r.in_bits, i)),
        Out::Zero(ty) => Value::zero(ty),
    }
}

/// Writes an input value (its type was checked against the recipe when it was unpacked).
pub fn write(core: &mut Core, field: In, v: Value) {
    let r = &mut core.regs;
    match (field, v) {
        (In::Int(i), Value::Int32(x)) if i < REGISTERS => {
            r.in_int[i] = x;
            core.in_int_stamp_s[i] = core.time_s;
        }
        (In::Double(i), Value::Double(x)) if i < REGISTERS => r.in_double[i] = x,
        (In::BitWord(h), Value::Uint32(x)) => {
            let shift = 32 * h;
            r.in_bits[0] = (r.in_bits[0] & !(0xFFFF_FFFFu64 << shift)) | (u64::from(x) << shift);
        }
        (In::Bit(i), Value::Bool(b)) => {
            let (w, s) = (i / 64, i % 64);
            if w < 2 {
                r.in_bits[w] = (r.in_bits[w] & !(1 << s)) | (u64::from(b) << s);
            }
        }
        _ => {}
    }
}
