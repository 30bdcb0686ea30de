//! The `--camera-m x,y,z` flag the debugging and adaptation commands share.

use agile_vision::camera::{MountedCamera, PinholeCamera};
use nalgebra::Vector3;

/// The overhead camera at `camera_m` (three finite values, m). clap's `num_args = 3` counted a
/// comma-separated list as one value and refused it, so the count is checked here.
pub fn overhead(camera_m: &[f64]) -> anyhow::Result<MountedCamera> {
    let &[x, y, z] = camera_m else {
        anyhow::bail!("--camera-m {camera_m:?}: three values expected, x,y,z in metres");
    };
    anyhow::ensure!(
        [x, y, z].iter().all(|v| v.is_finite()) && z > 0.0,
        "--camera-m {camera_m:?}: finite values with the camera above the table (z > 0)"
    );
    Ok(MountedCamera::overhead(
        PinholeCamera::default(),
        Vector3::new(x, y, z),
    ))
}
