//! A networked RGB-D camera (`agile/camera/<id>/rgbd`): the frame's bytes as the payload —
//! colour (`rgb8`) then depth (`mono16le`), row-major, depth registered to colour — and
//! [`RgbdFrameMeta`] in the attachment, carrying the calibration with every frame so a
//! subscriber needs nothing else.

use super::codec::wire_message;
use super::{Header, Pose, PoseProblem};
use crate::keyexpr::{KeyError, RobotId};
use serde::{Deserialize, Serialize};

/// Prefix of camera keys.
pub const CAMERA_PREFIX: &str = "agile/camera";

/// The key of camera `id`'s RGB-D stream. Camera ids follow robot id rules.
pub fn rgbd_key(id: &str) -> Result<String, KeyError> {
    let id = RobotId::new(id)?;
    Ok(format!("{CAMERA_PREFIX}/{id}/rgbd"))
}

/// The largest frame side accepted (px).
pub const MAX_SIDE: u32 = 4096;

/// One RGB-D frame's metadata.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RgbdFrameMeta {
    /// Header; `stamp_ns` is the exposure time, ns since the Unix epoch.
    #[serde(flatten)]
    pub header: Header,
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// Colour encoding: `rgb8`.
    pub color_encoding: String,
    /// Depth encoding: `mono16le`.
    pub depth_encoding: String,
    /// Intrinsics `[fx, fy, cx, cy]` (px).
    pub intrinsics: [f64; 4],
    /// Metres per depth unit.
    pub depth_unit_m: f64,
    /// The camera's pose in the arm's base frame.
    pub base_from_camera: Pose,
}
wire_message!(RgbdFrameMeta, "camera/rgbd", 1);

/// Why a frame's metadata or payload cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RgbdError {
    /// An encoding other than `rgb8` / `mono16le`.
    #[error("encodings {color}/{depth}: only rgb8/mono16le are read")]
    Encoding {
        /// Colour encoding.
        color: String,
        /// Depth encoding.
        depth: String,
    },
    /// A frame size of zero or over [`MAX_SIDE`].
    #[error("frame {width}×{height} is empty or over {MAX_SIDE} px a side")]
    Size {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
    },
    /// Intrinsics or depth unit not finite and positive.
    #[error("intrinsics {intrinsics:?} / depth unit {depth_unit_m} are not a camera")]
    Intrinsics {
        /// `[fx, fy, cx, cy]`.
        intrinsics: [f64; 4],
        /// Depth unit.
        depth_unit_m: f64,
    },
    /// The pose's quaternion is not a rotation (not unit length) or not finite.
    #[error("base_from_camera orientation {q:?} has norm {norm:.4}: not a rotation")]
    NotARotation {
        /// The quaternion.
        q: [f64; 4],
        /// Its norm.
        norm: f64,
    },
    /// Payload length does not match the size.
    #[error("payload of {got} bytes; {width}×{height} rgb8 + mono16le is {want}")]
    Payload {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
        /// Bytes expected.
        want: usize,
        /// Bytes there.
        got: usize,
    },
}

impl RgbdFrameMeta {
    /// Bytes of the colour image.
    pub fn color_len(&self) -> usize {
        self.width as usize * self.height as usize * 3
    }

    /// Bytes of the payload (colour then depth).
    pub fn payload_len(&self) -> usize {
        self.width as usize * self.height as usize * 5
    }

    /// Checks the metadata and that `payload_len` bytes fit it.
    pub fn validate(&self, payload_len: usize) -> Result<(), RgbdError> {
        if self.color_encoding != "rgb8" || self.depth_encoding != "mono16le" {
            return Err(RgbdError::Encoding {
                color: self.color_encoding.clone(),
                depth: self.depth_encoding.clone(),
            });
        }
        if self.width == 0 || self.height == 0 || self.width > MAX_SIDE || self.height > MAX_SIDE {
            return Err(RgbdError::Size {
                width: self.width,
                height: self.height,
            });
        }
        let [fx, fy, cx, cy] = self.intrinsics;
        let ok = |v: f64| v.is_finite() && v > 0.0;
        if !(ok(fx) && ok(fy) && cx.is_finite() && cy.is_finite() && ok(self.depth_unit_m)) {
            return Err(RgbdError::Intrinsics {
                intrinsics: self.intrinsics,
                depth_unit_m: self.depth_unit_m,
            });
        }
        if let Err(p) = self.base_from_camera.check() {
            return Err(RgbdError::NotARotation {
                q: self.base_from_camera.orientation_xyzw,
                norm: match p {
                    PoseProblem::Rotation { norm } => norm,
                    PoseProblem::Position => f64::NAN,
                },
            });
        }
        if payload_len != self.payload_len() {
            return Err(RgbdError::Payload {
                width: self.width,
                height: self.height,
                want: self.payload_len(),
                got: payload_len,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn meta() -> RgbdFrameMeta {
        RgbdFrameMeta {
            header: Header {
                schema: 1,
                stamp_ns: 1,
                seq: 0,
            },
            width: 4,
            height: 2,
            color_encoding: "rgb8".into(),
            depth_encoding: "mono16le".into(),
            intrinsics: [600.0, 600.0, 2.0, 1.0],
            depth_unit_m: 0.001,
            base_from_camera: Pose {
                position_m: [0.4, 0.0, 1.0],
                orientation_xyzw: [1.0, 0.0, 0.0, 0.0],
            },
        }
    }

    #[test]
    fn a_frame_is_checked_against_its_size_encodings_and_pose() {
        let m = meta();
        assert_eq!(m.payload_len(), 40);
        m.validate(40).unwrap();
        assert!(matches!(m.validate(39), Err(RgbdError::Payload { .. })));
        let mut bad = meta();
        bad.base_from_camera.orientation_xyzw = [1.0, 1.0, 0.0, 0.0];
        let err = bad.validate(40).unwrap_err();
        assert!(err.to_string().contains("not a rotation"), "{err}");
        let mut bad = meta();
        bad.depth_encoding = "z16".into();
        assert!(matches!(bad.validate(40), Err(RgbdError::Encoding { .. })));
        let mut bad = meta();
        bad.intrinsics[0] = f64::NAN;
        assert!(matches!(
            bad.validate(40),
            Err(RgbdError::Intrinsics { .. })
        ));
        assert_eq!(rgbd_key("cell-1").unwrap(), "agile/camera/cell-1/rgbd");
        assert!(rgbd_key("a/b").is_err());
    }
}
