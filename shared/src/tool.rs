//! The tool both the agent and the simulator assume: a Robotiq 2F-85 on a UR flange, with the
//! TCP at the centre of the fingertip pads. Values from the 2F-85 instruction manual.

/// Flange to pad-centre distance along the flange z axis (m).
pub const TCP_OFFSET_M: f64 = 0.174;
/// Half the pad's length along the approach axis (m): pads are about 37 mm long.
pub const PAD_HALF_LENGTH_M: f64 = 0.018;
/// Half the pad's width across the finger (m): 22 mm pads.
pub const PAD_HALF_WIDTH_M: f64 = 0.011;
/// Full stroke (mm).
pub const STROKE_MM: f64 = 85.0;
/// Commandable speed range (mm/s).
pub const SPEED_MM_S: (f64, f64) = (20.0, 150.0);
/// Commandable force range (N).
pub const FORCE_N: (f64, f64) = (20.0, 235.0);
