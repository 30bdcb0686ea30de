//! The C² spline kernel of the servo layer: a uniform cubic B-spline over a sliding window of the
//! last four waypoints, `q(t) = S(p_k, p_{k−1}, p_{k−2}, p_{k−3}; t)` (the paper's Eq. 4).
//!
//! Waypoints enter at knots: [`SplineStream::set_next`] names the waypoint for the next knot
//! (the latest call wins), and when time crosses the knot the window slides by one. Without a
//! new waypoint the last one is repeated, so the curve comes smoothly to rest there. A uniform
//! cubic B-spline is C² across segments by construction (position, velocity and acceleration are continuous), and its derivatives are
//! bounded by the waypoint differences: `|q̇| ≤ max|Δp|/T` and `|q̈| ≤ max|Δ²p|/T²` for segment
//! duration `T` (the convex-hull property of the derivative curves), so limits are enforced by
//! bounding the waypoints, see [`SplineStream::admissible`].

use agile_shared::kinematics::Joints;

/// A waypoint the spline cannot follow within the joint limits.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("joint {joint} {what} {value:.2} above the limit {limit:.2} (rad/s or rad/s²)")]
pub struct LimitExceeded {
    /// Joint index 0..6 (base first).
    pub joint: usize,
    /// `speed` or `acceleration`.
    pub what: &'static str,
    /// What the waypoint needs.
    pub value: f64,
    /// The limit.
    pub limit: f64,
}

/// Position, velocity and acceleration of the spline at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SplineSample {
    /// Joint positions (rad).
    pub q_rad: Joints,
    /// Joint velocities (rad/s).
    pub qd_rad_s: Joints,
    /// Joint accelerations (rad/s²).
    pub qdd_rad_s2: Joints,
}

/// A stream of waypoints turned into a C² joint trajectory.
#[derive(Debug, Clone)]
pub struct SplineStream {
    window: [Joints; 4],
    next: Option<Joints>,
    segment_s: f64,
    /// Time into the current segment (s).
    tau_s: f64,
}

impl SplineStream {
    /// A stream at rest at `q`, with segments of `segment_s` seconds (≥ 1 ms).
    pub fn new(q: Joints, segment_s: f64) -> Self {
        Self {
            window: [q; 4],
            next: None,
            segment_s: segment_s.max(1e-3),
            tau_s: 0.0,
        }
    }

    /// Segment duration (s).
    pub fn segment_s(&self) -> f64 {
        self.segment_s
    }

    /// Sets the waypoint that enters the window at the next knot (replacing any set before).
    pub fn set_next(&mut self, p: Joints) {
        self.next = Some(p);
    }

    /// The newest waypoint in the window (where the curve heads).
    pub fn last_waypoint(&self) -> Joints {
        self.window[3]
    }

    /// The waypoint before the newest: with [`Self::last_waypoint`], the commanded joint speed.
    pub fn previous_waypoint(&self) -> Joints {
        self.window[2]
    }

    /// Whether waypoint `p` keeps every joint within speed `v_max` and acceleration `a_max`.
    pub fn admissible(&self, p: &Joints, v_max: &Joints, a_max: &Joints) -> bool {
        self.check(p, v_max, a_max).is_ok()
    }

    /// Like [`Self::admissible`], naming the first joint and limit a waypoint would exceed.
    pub fn check(&self, p: &Joints, v_max: &Joints, a_max: &Joints) -> Result<(), LimitExceeded> {
        let t = self.segment_s;
        let [_, _, p2, p3] = self.window;
        for j in 0..6 {
            let v = (p[j] - p3[j]).abs() / t;
            if v > v_max[j] {
                return Err(LimitExceeded {
                    joint: j,
                    what: "speed",
                    value: v,
                    limit: v_max[j],
                });
            }
            let a = (p[j] - 2.0 * p3[j] + p2[j]).abs() / (t * t);
            if a > a_max[j] {
                return Err(LimitExceeded {
                    joint: j,
                    what: "acceleration",
                    value: a,
                    limit: a_max[j],
                });
            }
        }
        Ok(())
    }

    /// Advances time by `dt_s`, sliding the window at every knot crossed, and returns the sample.
    pub fn advance(&mut self, dt_s: f64) -> SplineSample {
        self.tau_s += dt_s.max(0.0);
        while self.tau_s >= self.segment_s {
            self.tau_s -= self.segment_s;
            let p = self.next.take().unwrap_or(self.window[3]);
            self.window = [self.window[1], self.window[2], self.window[3], p];
        }
        self.sample()
    }

    /// The sample at the current time.
    pub fn sample(&self) -> SplineSample {
        let u = (self.tau_s / self.segment_s).clamp(0.0, 1.0);
        let t = self.segment_s;
        // Uniform cubic B-spline basis and its derivatives in u.
        let b = [
            (1.0 - u).powi(3) / 6.0,
            (3.0 * u.powi(3) - 6.0 * u * u + 4.0) / 6.0,
            (-3.0 * u.powi(3) + 3.0 * u * u + 3.0 * u + 1.0) / 6.0,
            u.powi(3) / 6.0,
        ];
        let db = [
            -(1.0 - u).powi(2) / 2.0,
            (3.0 * u * u - 4.0 * u) / 2.0,
            (-3.0 * u * u + 2.0 * u + 1.0) / 2.0,
            u * u / 2.0,
        ];
        let ddb = [1.0 - u, 3.0 * u - 2.0, -3.0 * u + 1.0, u];
        let mut s = SplineSample {
            q_rad: [0.0; 6],
            qd_rad_s: [0.0; 6],
            qdd_rad_s2: [0.0; 6],
        };
        for j in 0..6 {
            for i in 0..4 {
                let p = self.window[i][j];
                s.q_rad[j] += b[i] * p;
                s.qd_rad_s[j] += db[i] * p / t;
                s.qdd_rad_s2[j] += ddb[i] * p / (t * t);
            }
        }
        s
    }
}
