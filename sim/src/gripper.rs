//! The Robotiq 2F-85 parallel gripper: 0–85 mm stroke, 20–150 mm/s, 20–235 N.
//!
//! The real gripper takes a position request 0–255 (0 = open), speed and force bytes; it reports
//! the finger position and an object-detection status when the fingers stop before the request.

pub use agile_shared::tool::{FORCE_N, SPEED_MM_S, STROKE_MM};

/// Why a gripper command was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GripperError {
    /// A value outside the gripper's range.
    #[error("gripper {what} = {value} outside {lo}..={hi}")]
    OutOfRange {
        /// What.
        what: &'static str,
        /// Value.
        value: f64,
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
}

/// Converts an opening (mm) to the 2F-85 position request byte (0 = open, 255 = closed).
pub use agile_shared::robotiq::position_byte as width_to_request;
/// Converts a position byte back to an opening (mm).
pub use agile_shared::robotiq::width_mm as request_to_width;

/// The simulated gripper.
#[derive(Debug, Clone, PartialEq)]
pub struct GripperSim {
    width_mm: f64,
    target_mm: f64,
    speed_mm_s: f64,
    force_n: f64,
    object_detected: bool,
}

impl Default for GripperSim {
    fn default() -> Self {
        Self {
            width_mm: STROKE_MM,
            target_mm: STROKE_MM,
            speed_mm_s: 100.0,
            force_n: 60.0,
            object_detected: false,
        }
    }
}

impl GripperSim {
    /// Commands an opening, speed and force.
    pub fn command(
        &mut self,
        width_mm: f64,
        speed_mm_s: f64,
        force_n: f64,
    ) -> Result<(), GripperError> {
        let check = |what, value: f64, lo: f64, hi: f64| {
            if value.is_finite() && value >= lo && value <= hi {
                Ok(())
            } else {
                Err(GripperError::OutOfRange {
                    what,
                    value,
                    lo,
                    hi,
                })
            }
        };
        check("width_mm", width_mm, 0.0, STROKE_MM)?;
        check("speed_mm_s", speed_mm_s, SPEED_MM_S.0, SPEED_MM_S.1)?;
        check("force_n", force_n, FORCE_N.0, FORCE_N.1)?;
        self.target_mm = width_mm;
        self.speed_mm_s = speed_mm_s;
        self.force_n = force_n;
        self.object_detected = false;
        Ok(())
    }

    /// Advances by `dt_s`; `object_mm` is the width of what lies between the fingers, if anything.
    pub fn step(&mut self, dt_s: f64, object_mm: Option<f64>) {
        let dir = (self.target_mm - self.width_mm).signum();
        let mut next = self.width_mm + dir * self.speed_mm_s * dt_s;
        if (dir > 0.0 && next > self.target_mm) || (dir < 0.0 && next < self.target_mm) {
            next = self.target_mm;
        }
        if let Some(w) = object_mm {
            if dir < 0.0 && next <= w && self.width_mm >= w - 1e-9 {
                next = w;
                self.object_detected = true;
            }
        }
        self.width_mm = next;
    }

    /// Whether the fingers are moving toward a smaller opening.
    pub fn closing(&self) -> bool {
        self.target_mm < self.width_mm && !self.object_detected
    }

    /// Finger opening (mm).
    pub fn width_mm(&self) -> f64 {
        self.width_mm
    }

    /// Force applied to a held object (N); zero when nothing is held.
    pub fn grip_force_n(&self) -> f64 {
        if self.object_detected {
            self.force_n
        } else {
            0.0
        }
    }

    /// Whether the fingers stopped on an object.
    pub fn object_detected(&self) -> bool {
        self.object_detected
    }

    /// The opening requested (mm).
    pub fn target_mm(&self) -> f64 {
        self.target_mm
    }

    /// Whether the fingers reached their request or stopped on an object.
    pub fn settled(&self) -> bool {
        self.object_detected || (self.width_mm - self.target_mm).abs() < 1e-9
    }
}
