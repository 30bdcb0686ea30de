//! Timed TCP paths the primitives are made of: straight lines (with the orientation slerped
//! along) and rotations about a fixed axis (the pivot), each timed by a [`Trapezoid`], a line
//! whose goal may move while it runs (re-targeting during an approach), and a descent whose last
//! stretch searches for the table at a lower speed (a guarded move).

use super::profile::{ProfileError, Trapezoid};
use nalgebra::{Isometry3, Point3, Translation3, Unit, UnitQuaternion, Vector3};

/// Orientation change is converted to path length at this radius (m), so that a turn on the
/// spot is timed like the tool tip moving that far.
const TURN_RADIUS_M: f64 = 0.3;

/// `r` or `r` turned half a revolution about its own z axis (the approach axis), whichever is
/// nearer `reference`: a parallel gripper grasps the same either way round, and the nearer one
/// spares the wrist a half turn.
pub fn nearest_flip(
    r: &UnitQuaternion<f64>,
    reference: &UnitQuaternion<f64>,
) -> UnitQuaternion<f64> {
    let flipped = r * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI);
    if flipped.angle_to(reference) < r.angle_to(reference) {
        flipped
    } else {
        *r
    }
}

/// Speed and acceleration limits of one path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Peak speed (m/s, or rad/s for rotations).
    pub speed: f64,
    /// Acceleration (m/s², or rad/s²).
    pub accel: f64,
}

/// A straight line from one pose to another.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line {
    from: Isometry3<f64>,
    to: Isometry3<f64>,
    profile: Trapezoid,
    length: f64,
}

/// Distance between two poses as path length: translation, or rotation at 0.3 m, whichever is
/// larger (m).
pub fn path_length(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    let d = (b.translation.vector - a.translation.vector).norm();
    let r = a.rotation.angle_to(&b.rotation) * TURN_RADIUS_M;
    d.max(r)
}

fn blend(a: &Isometry3<f64>, b: &Isometry3<f64>, s: f64) -> Isometry3<f64> {
    let p = a.translation.vector.lerp(&b.translation.vector, s);
    let r = a
        .rotation
        .try_slerp(&b.rotation, s, 1e-12)
        .unwrap_or(b.rotation);
    Isometry3::from_parts(Translation3::from(p), r)
}

impl Line {
    /// A rest-to-rest line.
    pub fn new(
        from: Isometry3<f64>,
        to: Isometry3<f64>,
        lim: Limits,
    ) -> Result<Self, ProfileError> {
        let length = path_length(&from, &to);
        Ok(Self {
            from,
            to,
            profile: Trapezoid::new(length, lim.speed, lim.accel)?,
            length,
        })
    }

    /// Duration (s).
    pub fn duration_s(&self) -> f64 {
        self.profile.duration_s()
    }

    /// Where the line ends.
    pub fn end(&self) -> Isometry3<f64> {
        self.to
    }

    /// Pose at time `t` (s) after the start.
    pub fn at(&self, t: f64) -> Isometry3<f64> {
        let s = if self.length > 0.0 {
            self.profile.at(t).0 / self.length
        } else {
            1.0
        };
        blend(&self.from, &self.to, s)
    }
}

/// A rotation of the TCP about a fixed world axis through `about`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rotation {
    start: Isometry3<f64>,
    about: Point3<f64>,
    axis: Unit<Vector3<f64>>,
    profile: Trapezoid,
}

impl Rotation {
    /// Rotates `start` by `angle_rad` about the axis `axis` through `about`.
    pub fn new(
        start: Isometry3<f64>,
        about: Point3<f64>,
        axis: Unit<Vector3<f64>>,
        angle_rad: f64,
        lim: Limits,
    ) -> Result<Self, ProfileError> {
        Ok(Self {
            start,
            about,
            axis,
            profile: Trapezoid::new(angle_rad, lim.speed, lim.accel)?,
        })
    }

    /// Duration (s).
    pub fn duration_s(&self) -> f64 {
        self.profile.duration_s()
    }

    /// Rotation angle at time `t` (rad).
    pub fn angle_at(&self, t: f64) -> f64 {
        self.profile.at(t).0
    }

    /// Pose at time `t` (s) after the start.
    pub fn at(&self, t: f64) -> Isometry3<f64> {
        let r = UnitQuaternion::from_axis_angle(&self.axis, self.angle_at(t));
        let c = Translation3::from(self.about.coords);
        c * Isometry3::from_parts(Translation3::identity(), r) * c.inverse() * self.start
    }
}

/// A line whose goal can be moved while it runs: the goal the line heads for follows the
/// requested one through a critically damped second-order filter (two first-order stages of
/// time constant τ), so a re-target bends the path with continuous velocity and an
/// acceleration step of at most `Δgoal/τ²`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RetargetableLine {
    line: Line,
    mid: Isometry3<f64>,
    wanted: Isometry3<f64>,
    tau_s: f64,
}

impl RetargetableLine {
    /// A line toward `to`; later goals are followed with time constant `tau_s`.
    pub fn new(
        from: Isometry3<f64>,
        to: Isometry3<f64>,
        lim: Limits,
        tau_s: f64,
    ) -> Result<Self, ProfileError> {
        Ok(Self {
            line: Line::new(from, to, lim)?,
            mid: to,
            wanted: to,
            tau_s: tau_s.max(1e-3),
        })
    }

    /// Requests a new goal.
    pub fn retarget(&mut self, to: Isometry3<f64>) {
        self.wanted = to;
    }

    /// Advances the goal filter by `dt_s`.
    pub fn follow(&mut self, dt_s: f64) {
        let k = (dt_s / self.tau_s).clamp(0.0, 1.0);
        self.mid = blend(&self.mid, &self.wanted, k);
        self.line.to = blend(&self.line.to, &self.mid, k);
    }

    /// Whether the line's goal is within 0.5 mm (path length) of the requested one.
    pub fn caught_up(&self) -> bool {
        path_length(&self.line.to, &self.wanted) < 5e-4
    }

    /// Duration of the underlying line (s).
    pub fn duration_s(&self) -> f64 {
        self.line.duration_s()
    }

    /// Pose at time `t`.
    pub fn at(&self, t: f64) -> Isometry3<f64> {
        self.line.at(t)
    }

    /// The goal the line now heads for.
    pub fn end(&self) -> Isometry3<f64> {
        self.line.to
    }
}

/// A line whose last `band_m` runs at a search speed: a guarded descent goes fast where nothing
/// can be met and slowly where the table may be (within the calibration's error of where it is
/// planned), so a contact is felt before the pads have pressed far into it. Two rest-to-rest
/// legs, one after the other.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Descent {
    fast: Line,
    search: Line,
}

impl Descent {
    /// From `from` to `to`, at `lim` until `band_m` before `to` and at `search` from there (all
    /// of it at `search` when the line is shorter than the band).
    pub fn new(
        from: Isometry3<f64>,
        to: Isometry3<f64>,
        lim: Limits,
        search: Limits,
        band_m: f64,
    ) -> Result<Self, ProfileError> {
        let length = path_length(&from, &to);
        let s = if length > band_m {
            1.0 - band_m / length
        } else {
            0.0
        };
        let mid = blend(&from, &to, s);
        Ok(Self {
            fast: Line::new(from, mid, lim)?,
            search: Line::new(mid, to, search)?,
        })
    }

    /// Duration (s).
    pub fn duration_s(&self) -> f64 {
        self.fast.duration_s() + self.search.duration_s()
    }

    /// Pose at time `t` (s) after the start.
    pub fn at(&self, t: f64) -> Isometry3<f64> {
        let t_fast = self.fast.duration_s();
        if t < t_fast {
            self.fast.at(t)
        } else {
            self.search.at(t - t_fast)
        }
    }
}
