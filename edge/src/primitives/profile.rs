//! The trapezoidal velocity profile of Primitive I (stable pick-and-place): accelerate at
//! `a_max`, cruise at `v_max`, decelerate at `a_max`; triangular when the distance is too short
//! to reach `v_max`.

/// A rest-to-rest motion over `distance` with bounded speed and acceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trapezoid {
    distance: f64,
    v_peak: f64,
    a: f64,
    t_acc: f64,
    t_cruise: f64,
}

/// Why a profile cannot be built.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ProfileError {
    /// A limit is not positive and finite, or the distance is not finite.
    #[error("trapezoid needs finite distance and positive finite limits (d = {distance}, v = {v_max}, a = {a_max})")]
    BadLimits {
        /// Distance.
        distance: f64,
        /// Speed limit.
        v_max: f64,
        /// Acceleration limit.
        a_max: f64,
    },
}

impl Trapezoid {
    /// Plans a motion of `distance` (any unit; negative moves backwards).
    pub fn new(distance: f64, v_max: f64, a_max: f64) -> Result<Self, ProfileError> {
        if !(distance.is_finite()
            && v_max.is_finite()
            && a_max.is_finite()
            && v_max > 0.0
            && a_max > 0.0)
        {
            return Err(ProfileError::BadLimits {
                distance,
                v_max,
                a_max,
            });
        }
        let d = distance.abs();
        // Reaching v_max takes v²/a of distance (accelerate and decelerate).
        let (v_peak, t_acc, t_cruise) = if v_max * v_max / a_max <= d {
            (v_max, v_max / a_max, (d - v_max * v_max / a_max) / v_max)
        } else {
            let v = (d * a_max).sqrt();
            (v, v / a_max, 0.0)
        };
        Ok(Self {
            distance,
            v_peak,
            a: a_max,
            t_acc,
            t_cruise,
        })
    }

    /// Total duration (s).
    pub fn duration_s(&self) -> f64 {
        2.0 * self.t_acc + self.t_cruise
    }

    /// Peak speed reached.
    pub fn peak_speed(&self) -> f64 {
        self.v_peak
    }

    /// `(position, velocity, acceleration)` at time `t` (clamped to the motion).
    pub fn at(&self, t: f64) -> (f64, f64, f64) {
        let sign = self.distance.signum();
        let t = t.clamp(0.0, self.duration_s());
        let (ta, tc, a, v) = (self.t_acc, self.t_cruise, self.a, self.v_peak);
        let (s, ds, dds) = if t < ta {
            (0.5 * a * t * t, a * t, a)
        } else if t < ta + tc {
            (0.5 * a * ta * ta + v * (t - ta), v, 0.0)
        } else if t < 2.0 * ta + tc {
            let r = 2.0 * ta + tc - t;
            (self.distance.abs() - 0.5 * a * r * r, a * r, -a)
        } else {
            (self.distance.abs(), 0.0, 0.0)
        };
        (sign * s, sign * ds, sign * dds)
    }
}
