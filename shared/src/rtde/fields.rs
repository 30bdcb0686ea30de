//! The field names an e-Series controller (PolyScope 5.11+) knows, with their types (UR's
//! RTDE guide, "Field names and associated types"). A controller answers `NOT_FOUND` for any
//! other name; a client checks its recipe against the answer, not against this list.

use super::RtdeType;
use RtdeType::*;

/// Fixed-name output fields.
const OUTPUTS: &[(&str, RtdeType)] = &[
    ("timestamp", Double),
    ("target_q", Vector6d),
    ("target_qd", Vector6d),
    ("target_qdd", Vector6d),
    ("target_current", Vector6d),
    ("target_moment", Vector6d),
    ("actual_q", Vector6d),
    ("actual_qd", Vector6d),
    ("actual_current", Vector6d),
    ("actual_current_window", Vector6d),
    ("joint_control_output", Vector6d),
    ("actual_TCP_pose", Vector6d),
    ("actual_TCP_speed", Vector6d),
    ("actual_TCP_force", Vector6d),
    ("target_TCP_pose", Vector6d),
    ("target_TCP_speed", Vector6d),
    ("actual_digital_input_bits", Uint64),
    ("joint_temperatures", Vector6d),
    ("actual_execution_time", Double),
    ("robot_mode", Int32),
    ("joint_mode", Vector6Int32),
    ("safety_mode", Int32),
    ("safety_status", Int32),
    ("actual_tool_accelerometer", Vector3d),
    ("speed_scaling", Double),
    ("target_speed_fraction", Double),
    ("actual_momentum", Double),
    ("actual_main_voltage", Double),
    ("actual_robot_voltage", Double),
    ("actual_robot_current", Double),
    ("actual_joint_voltage", Vector6d),
    ("actual_digital_output_bits", Uint64),
    ("runtime_state", Uint32),
    ("elbow_position", Vector3d),
    ("elbow_velocity", Vector3d),
    ("robot_status_bits", Uint32),
    ("safety_status_bits", Uint32),
    ("analog_io_types", Uint32),
    ("standard_analog_input0", Double),
    ("standard_analog_input1", Double),
    ("standard_analog_output0", Double),
    ("standard_analog_output1", Double),
    ("io_current", Double),
    ("euromap67_input_bits", Uint32),
    ("euromap67_output_bits", Uint32),
    ("euromap67_24V_voltage", Double),
    ("euromap67_24V_current", Double),
    ("tool_mode", Uint32),
    ("tool_analog_input_types", Uint32),
    ("tool_analog_input0", Double),
    ("tool_analog_input1", Double),
    ("tool_output_voltage", Int32),
    ("tool_output_current", Double),
    ("tool_temperature", Double),
    ("tcp_force_scalar", Double),
    ("output_bit_registers0_to_31", Uint32),
    ("output_bit_registers32_to_63", Uint32),
    ("input_bit_registers0_to_31", Uint32),
    ("input_bit_registers32_to_63", Uint32),
    ("tool_output_mode", Uint8),
    ("tool_digital_output0_mode", Uint8),
    ("tool_digital_output1_mode", Uint8),
    ("payload", Double),
    ("payload_cog", Vector3d),
    ("payload_inertia", Vector6d),
    ("script_control_line", Uint32),
    ("ft_raw_wrench", Vector6d),
    ("joint_position_deviation_ratio", Vector6d),
    ("collision_detection_ratio", Double),
    ("time_scale_source", Int32),
];

/// Fixed-name input fields.
const INPUTS: &[(&str, RtdeType)] = &[
    ("speed_slider_mask", Uint32),
    ("speed_slider_fraction", Double),
    ("standard_digital_output_mask", Uint8),
    ("standard_digital_output", Uint8),
    ("configurable_digital_output_mask", Uint8),
    ("configurable_digital_output", Uint8),
    ("tool_digital_output_mask", Uint8),
    ("tool_digital_output", Uint8),
    ("standard_analog_output_mask", Uint8),
    ("standard_analog_output_type", Uint8),
    ("standard_analog_output_0", Double),
    ("standard_analog_output_1", Double),
    ("input_bit_registers0_to_31", Uint32),
    ("input_bit_registers32_to_63", Uint32),
    ("external_force_torque", Vector6d),
];

/// Registers: `<prefix>N` for N in the range, all of one type. Bit registers 64..=127 are the
/// ones addressed one by one; 0..=63 travel packed in the `…_registers0_to_31` words.
const REGISTERS: &[(&str, u32, u32, RtdeType)] = &[
    ("int_register_", 0, 47, Int32),
    ("double_register_", 0, 47, Double),
    ("bit_register_", 64, 127, Bool),
];

fn register(name: &str, side: &str) -> Option<RtdeType> {
    let rest = name.strip_prefix(side)?;
    REGISTERS.iter().find_map(|&(prefix, lo, hi, ty)| {
        let n = rest.strip_prefix(prefix)?;
        // "01" is not a register name: no leading zeros.
        if n.len() > 1 && n.starts_with('0') {
            return None;
        }
        let i: u32 = n.parse().ok()?;
        (lo..=hi).contains(&i).then_some(ty)
    })
}

/// The type of output field `name`, if a controller streams it. Input registers can be read
/// back as outputs too.
pub fn output_type(name: &str) -> Option<RtdeType> {
    OUTPUTS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|&(_, t)| t)
        .or_else(|| register(name, "output_"))
        .or_else(|| register(name, "input_"))
}

/// The type of input field `name`, if a controller accepts it.
pub fn input_type(name: &str) -> Option<RtdeType> {
    INPUTS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|&(_, t)| t)
        .or_else(|| register(name, "input_"))
}
