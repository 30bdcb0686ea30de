//! `camera.json` beside a shots folder's images: the calibration of the cell that took them
//! (intrinsics, depth units, the camera's pose in the base, the table's plane), as the edge's
//! frame metadata carried it to `agile-station capture`. Adaptation and the labeling page read
//! the shots through it, so a real cell's shots are segmented and checked with that cell's
//! camera, not the simulator's.

use agile_shared::wire::{CameraFrameMeta, Pose};
use agile_vision::camera::{BaseTable, MountedCamera, PinholeCamera};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The file's name.
pub const CAMERA_FILE: &str = "camera.json";

/// What `camera.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShotsCamera {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// `[fx, fy, cx, cy]` (px).
    pub intrinsics: [f64; 4],
    /// Metres per depth unit.
    pub depth_unit_m: f64,
    /// The camera's pose in the arm's base frame.
    pub base_from_camera: Pose,
    /// The table's plane `[z0_m, dz_dx, dz_dy]`; absent: the base's z = 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub table: Option<[f64; 3]>,
}

/// Why a `camera.json` is unusable.
#[derive(Debug, thiserror::Error)]
pub enum ShotsCameraError {
    /// It could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// It is not what the file holds, or holds no real camera.
    #[error("{path}: {detail}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        detail: String,
    },
}

impl ShotsCamera {
    /// From a frame's metadata, when it carries the camera's pose (older edges' frames do not).
    pub fn from_meta(meta: &CameraFrameMeta) -> Option<Self> {
        Some(Self {
            width: meta.width,
            height: meta.height,
            intrinsics: meta.intrinsics,
            depth_unit_m: meta.depth_unit_m.unwrap_or(0.001),
            base_from_camera: meta.base_from_camera?,
            table: meta.table,
        })
    }

    /// The camera, checked: real intrinsics, a pose whose quaternion is a rotation.
    pub fn mounted(&self) -> Result<MountedCamera, String> {
        let [fx, fy, cx, cy] = self.intrinsics;
        let intrinsics = PinholeCamera {
            width: self.width,
            height: self.height,
            fx,
            fy,
            cx,
            cy,
            depth_unit_m: self.depth_unit_m,
        };
        intrinsics.validate().map_err(|e| e.to_string())?;
        if self.base_from_camera.check().is_err() {
            return Err(format!(
                "base_from_camera {:?} / {:?} is not a pose (a unit quaternion [x, y, z, w] and finite metres)",
                self.base_from_camera.position_m, self.base_from_camera.orientation_xyzw
            ));
        }
        let table = match self.table {
            None => BaseTable::default(),
            Some([z0_m, dz_dx, dz_dy]) if [z0_m, dz_dx, dz_dy].iter().all(|v| v.is_finite()) => {
                BaseTable { z0_m, dz_dx, dz_dy }
            }
            Some(t) => return Err(format!("table {t:?} is not a plane")),
        };
        Ok(MountedCamera {
            intrinsics,
            world_from_camera: self.base_from_camera.to_isometry(),
            table,
        })
    }

    /// Writes it into `dir`.
    pub fn write(&self, dir: &Path) -> Result<PathBuf, ShotsCameraError> {
        let path = dir.join(CAMERA_FILE);
        let json = serde_json::to_vec_pretty(self).map_err(|e| ShotsCameraError::Invalid {
            path: path.clone(),
            detail: e.to_string(),
        })?;
        std::fs::write(&path, json).map_err(|source| ShotsCameraError::Io {
            path: path.clone(),
            source,
        })?;
        Ok(path)
    }
}

/// The camera of the shots folder `dir` (its `camera.json`), or `None` when it has none.
pub fn folder_camera(dir: &Path) -> Result<Option<MountedCamera>, ShotsCameraError> {
    let path = dir.join(CAMERA_FILE);
    let bytes = match std::fs::read(&path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(source) => return Err(ShotsCameraError::Io { path, source }),
    };
    let invalid = |detail: String| ShotsCameraError::Invalid {
        path: path.clone(),
        detail,
    };
    let cam: ShotsCamera = serde_json::from_slice(&bytes).map_err(|e| invalid(e.to_string()))?;
    cam.mounted().map(Some).map_err(invalid)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meta() -> CameraFrameMeta {
        CameraFrameMeta {
            header: agile_shared::wire::Header {
                schema: 1,
                stamp_ns: 1,
                seq: 0,
            },
            width: 640,
            height: 480,
            encoding: "rgb8".into(),
            intrinsics: [610.0, 612.0, 321.0, 239.0],
            base_from_camera: Some(Pose {
                position_m: [0.46, 0.01, 0.71],
                orientation_xyzw: [1.0, 0.0, 0.0, 0.0],
            }),
            depth_unit_m: Some(0.00025),
            table: Some([0.003, 0.001, 0.0]),
        }
    }

    #[test]
    fn a_cells_calibration_goes_through_camera_json_to_the_camera_adaptation_uses() {
        let dir = std::env::temp_dir().join(format!("agile-shots-camera-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        assert!(
            folder_camera(&dir).unwrap().is_none(),
            "no file: the caller's default"
        );
        ShotsCamera::from_meta(&meta())
            .unwrap()
            .write(&dir)
            .unwrap();
        let cam = folder_camera(&dir).unwrap().unwrap();
        assert_eq!(cam.intrinsics.fx, 610.0);
        assert_eq!(cam.intrinsics.depth_unit_m, 0.00025);
        assert_eq!(cam.world_from_camera.translation.vector.x, 0.46);
        assert_eq!(cam.table.z0_m, 0.003);
        // A frame from an edge that sends no pose gives no file.
        let old = CameraFrameMeta {
            base_from_camera: None,
            ..meta()
        };
        assert!(ShotsCamera::from_meta(&old).is_none());
        // A bent file is refused by name.
        std::fs::write(
            dir.join(CAMERA_FILE),
            br#"{"width":640,"height":480,"intrinsics":[0,600,320,240],"depth_unit_m":0.001,"base_from_camera":{"position_m":[0,0,1],"orientation_xyzw":[0,0,0,1]}}"#,
        )
        .unwrap();
        let e = folder_camera(&dir).unwrap_err().to_string();
        assert!(e.contains("camera.json") && e.contains("fx"), "{e}");
        std::fs::write(
            dir.join(CAMERA_FILE),
            br#"{"width":640,"height":480,"intrinsics":[600,600,320,240],"depth_unit_m":0.001,"base_from_camera":{"position_m":[0,0,1],"orientation_xyzw":[0,0,2,1]}}"#,
        )
        .unwrap();
        let e = folder_camera(&dir).unwrap_err().to_string();
        assert!(e.contains("not a pose"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
