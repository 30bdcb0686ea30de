//! Soft synchronisation: each image is paired with the robot state nearest in time, and the pair
//! is used only if `|T(image) − T(state)| < ε_sync`; rejected pairs are counted.

use agile_shared::kinematics::Joints;
use agile_shared::wire::RobotMode;
use std::collections::VecDeque;

/// A robot state as the control stream hands it out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateSample {
    /// When it was read (ns, agent clock).
    pub stamp_ns: u64,
    /// Joint positions (rad).
    pub q: Joints,
    /// Joint velocities (rad/s).
    pub qd: Joints,
    /// TCP position (m).
    pub tcp_m: [f64; 3],
    /// TCP orientation as a unit quaternion `[w, x, y, z]`.
    pub tcp_quat: [f64; 4],
    /// Wrist wrench (N, N·m).
    pub wrench: [f64; 6],
    /// Joint targets sent this cycle (rad); the measured joints when nothing was sent.
    pub q_cmd: Joints,
    /// Gripper opening (mm).
    pub gripper_mm: f64,
    /// The fingers stopped on an object.
    pub gripper_object: bool,
    /// What the controller was doing.
    pub mode: RobotMode,
}

impl StateSample {
    /// The sample of arm reading `a` taken at `stamp_ns`, for soft sync only (the synchronous
    /// mode reads the arm with each frame): no command, gripper or mode is known there.
    pub fn of_reading(stamp_ns: u64, a: &crate::drivers::ArmState) -> Self {
        let tool = nalgebra::Translation3::new(0.0, 0.0, agile_shared::tool::TCP_OFFSET_M);
        let tcp = agile_shared::kinematics::UR5E.fk(&a.q) * tool;
        let q = tcp.rotation.quaternion();
        Self {
            stamp_ns,
            q: a.q,
            qd: a.qd,
            tcp_m: tcp.translation.vector.into(),
            tcp_quat: [q.w, q.i, q.j, q.k],
            wrench: a.wrench,
            q_cmd: a.q,
            gripper_mm: 0.0,
            gripper_object: false,
            mode: RobotMode::Running,
        }
    }
}

/// The recent states, oldest first, bounded.
#[derive(Debug, Clone)]
pub struct StateHistory {
    states: VecDeque<StateSample>,
    capacity: usize,
    eps_ns: u64,
    accepted: u64,
    rejected: u64,
}

impl StateHistory {
    /// Keeps `capacity` states and pairs within `eps_ms`.
    pub fn new(capacity: usize, eps_ms: f64) -> Self {
        Self {
            states: VecDeque::with_capacity(capacity.max(1)),
            capacity: capacity.max(1),
            eps_ns: (eps_ms * 1e6) as u64,
            accepted: 0,
            rejected: 0,
        }
    }

    /// Adds a state (states arrive in time order).
    pub fn push(&mut self, s: StateSample) {
        if self.states.len() == self.capacity {
            self.states.pop_front();
        }
        self.states.push_back(s);
    }

    /// The state nearest `stamp_ns` if within ε_sync; counts the pair accepted or rejected.
    pub fn pair(&mut self, stamp_ns: u64) -> Option<StateSample> {
        let best = self
            .states
            .iter()
            .min_by_key(|s| s.stamp_ns.abs_diff(stamp_ns))
            .copied();
        match best {
            Some(s) if s.stamp_ns.abs_diff(stamp_ns) < self.eps_ns => {
                self.accepted += 1;
                Some(s)
            }
            _ => {
                self.rejected += 1;
                None
            }
        }
    }

    /// Pairs accepted so far.
    pub fn accepted(&self) -> u64 {
        self.accepted
    }

    /// Pairs rejected so far.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }
}
