//! The register protocol of a control program driven over RTDE, as the open-source ur_rtde
//! control script lays it out (and the edge's own program follows): the command in
//! `input_int_register_0`, its arguments in the input double registers, the answer in
//! `output_int_register_0`. Both the driver and the simulated controller use these codes.

/// Idle: the program signals [`READY`].
pub const CMD_IDLE: i32 = 0;
/// servoJ: target in `input_double_register_0..5`; `t`, lookahead and gain in 8, 9, 10.
pub const CMD_SERVOJ: i32 = 11;
/// servoStop: end servoing and decelerate (deceleration in `input_double_register_0`).
pub const CMD_SERVO_STOP: i32 = 16;
/// stopJ: deceleration in `input_double_register_0`.
pub const CMD_STOPJ: i32 = 34;
/// Set the RTDE watchdog: minimum frequency in `input_double_register_0`.
pub const CMD_SET_WATCHDOG: i32 = 35;
/// End the program.
pub const CMD_STOP_SCRIPT: i32 = 255;

/// `output_int_register_0` while the program waits for a command.
pub const READY: i32 = 1;
/// `output_int_register_0` after a non-real-time command finished.
pub const DONE: i32 = 2;

/// `input_double_register_N` of servoJ's `t`.
pub const SERVO_T: usize = 8;
/// `input_double_register_N` of servoJ's `lookahead_time`.
pub const SERVO_LOOKAHEAD: usize = 9;
/// `input_double_register_N` of servoJ's `gain`.
pub const SERVO_GAIN: usize = 10;
