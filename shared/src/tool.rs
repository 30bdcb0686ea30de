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

/// The four corners of the two pads' tip edges (world), for a TCP pose and an opening between
/// the pads (m): each pad a plate across the approach axis (the TCP frame's z) and the finger's
/// width (its x), offset ±opening/2 along the closing axis (its y). What the simulator's
/// contact checks and the edge's table guard both use.
pub fn pad_corners(tcp: &nalgebra::Isometry3<f64>, opening_m: f64) -> [nalgebra::Point3<f64>; 4] {
    let (y, x) = (opening_m / 2.0, PAD_HALF_WIDTH_M);
    [(-x, -y), (x, -y), (-x, y), (x, y)]
        .map(|(sx, sy)| tcp * nalgebra::Point3::new(sx, sy, PAD_HALF_LENGTH_M))
}

/// Height of the lowest pad corner (m, base frame).
pub fn lowest_pad_z(tcp: &nalgebra::Isometry3<f64>, opening_m: f64) -> f64 {
    pad_corners(tcp, opening_m)
        .iter()
        .fold(f64::INFINITY, |z, p| z.min(p.z))
}
