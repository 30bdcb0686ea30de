//! The UR5e as its controller behaves under servoJ streaming.
//!
//! `servoj(q, a, v, t, lookahead_time, gain)` semantics (UR Script manual): the target is held for
//! `t` seconds; `lookahead_time` (0.03–0.2 s) smooths the trajectory; `gain` (100–2000) is the
//! proportional gain of position following. UR does not publish the control law, so this model is
//! stated here and in sim/README.md:
//!
//! - the controller runs at 500 Hz (2 ms ticks);
//! - the target is low-pass filtered with time constant `lookahead_time`;
//! - the joint velocity command is `ω_p·(q_f − q) + q̇_f` with `ω_p = gain / 10` s⁻¹ (gain 300 →
//!   30 rad/s of position bandwidth), saturated at the joint speed limit, and reached within the
//!   joint acceleration limit;
//! - a target that would need more than the joint speed limit over `t` triggers a protective
//!   stop, as the real controller does for an unreachable servo target; so does a target outside
//!   the joint limits.

use agile_shared::kinematics::{DhParams, Joints};
use nalgebra::Isometry3;

/// Controller tick (s).
pub const TICK_S: f64 = 0.002;
/// Hardware joint acceleration limit assumed for the servo (rad/s²); above our planners' 8 rad/s².
pub const HW_ACCEL_RAD_S2: f64 = 40.0;

/// Parameters of one servoJ command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoParams {
    /// Time the command is valid (s), normally the control period.
    pub t_s: f64,
    /// Lookahead time (s), 0.03..=0.2.
    pub lookahead_s: f64,
    /// Proportional gain, 100..=2000.
    pub gain: f64,
}

/// Why the arm refused a command or stopped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ArmFault {
    /// A servoJ parameter is outside UR's documented range.
    #[error("servoJ {param} = {value} outside {range}")]
    BadParam {
        /// Parameter name.
        param: &'static str,
        /// Value.
        value: f64,
        /// Allowed range.
        range: &'static str,
    },
    /// The target contains NaN or infinity.
    #[error("servoJ target is not finite")]
    NonFinite,
    /// Protective stop: the target is outside the joint limits.
    #[error("protective stop: joint {joint} target {value:.3} rad outside its limits")]
    PositionLimit {
        /// Joint index.
        joint: usize,
        /// Target.
        value: f64,
    },
    /// Protective stop: reaching the target in `t` needs more than the joint speed limit.
    #[error("protective stop: joint {joint} needs {speed:.2} rad/s (limit {limit:.2})")]
    SpeedLimit {
        /// Joint index.
        joint: usize,
        /// Speed needed.
        speed: f64,
        /// Limit.
        limit: f64,
    },
    /// The arm is stopped; clear it before commanding.
    #[error("arm is in a protective stop: {0}")]
    Stopped(String),
    /// Protective stop raised from outside the servo model (a simulated safety event).
    #[error("protective stop: {0}")]
    External(String),
}

/// The simulated arm.
#[derive(Debug, Clone)]
pub struct ArmSim {
    dh: DhParams,
    q: Joints,
    qd: Joints,
    target: Joints,
    filtered: Joints,
    filtered_vel: Joints,
    params: ServoParams,
    /// Time left on the current command (s); when it runs out the arm decelerates to a stop.
    hold_s: f64,
    time_s: f64,
    tick_acc_s: f64,
    fault: Option<ArmFault>,
}

impl ArmSim {
    /// An arm at rest at `q0`.
    pub fn new(dh: DhParams, q0: Joints) -> Self {
        Self {
            dh,
            q: q0,
            qd: [0.0; 6],
            target: q0,
            filtered: q0,
            filtered_vel: [0.0; 6],
            params: ServoParams {
                t_s: 0.02,
                lookahead_s: 0.1,
                gain: 300.0,
            },
            hold_s: 0.0,
            time_s: 0.0,
            tick_acc_s: 0.0,
            fault: None,
        }
    }

    /// Measured joint positions (rad).
    pub fn q(&self) -> Joints {
        self.q
    }

    /// Measured joint velocities (rad/s).
    pub fn qd(&self) -> Joints {
        self.qd
    }

    /// Flange pose.
    pub fn flange(&self) -> Isometry3<f64> {
        self.dh.fk(&self.q)
    }

    /// Simulated time (s).
    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// The protective stop in force, if any.
    pub fn fault(&self) -> Option<&ArmFault> {
        self.fault.as_ref()
    }

    /// The servo target last accepted (rad): what RTDE reports as `target_q`.
    pub fn target(&self) -> Joints {
        self.target
    }

    /// Puts the arm in a protective stop for a reason outside the servo model (fault
    /// injection): it decelerates and refuses commands until cleared.
    pub fn protective_stop(&mut self, reason: &str) {
        self.stop(ArmFault::External(reason.to_owned()));
    }

    /// Clears a protective stop (the operator's "unlock").
    pub fn clear_fault(&mut self) {
        self.fault = None;
        self.target = self.q;
        self.filtered = self.q;
        self.filtered_vel = [0.0; 6];
    }

    /// Streams one servoJ target. Invalid parameters are refused without moving; a target the
    /// controller cannot follow puts the arm in a protective stop.
    pub fn servo_j(&mut self, target: Joints, p: ServoParams) -> Result<(), ArmFault> {
        if let Some(f) = &self.fault {
            return Err(ArmFault::Stopped(f.to_string()));
        }
        let check = |param, value: f64, lo, hi, range| {
            if value.is_finite() && value >= lo && value <= hi {
                Ok(())
            } else {
                Err(ArmFault::BadParam {
                    param,
                    value,
                    range,
                })
            }
        };
        check("t", p.t_s, TICK_S, 1.0, "0.002..=1.0 s")?;
        check("lookahead_time", p.lookahead_s, 0.03, 0.2, "0.03..=0.2 s")?;
        check("gain", p.gain, 100.0, 2000.0, "100..=2000")?;
        if target.iter().any(|v| !v.is_finite()) {
            return Err(ArmFault::NonFinite);
        }
        let lim = &self.dh.limits;
        for j in 0..6 {
            if target[j] < lim.min_rad[j] || target[j] > lim.max_rad[j] {
                return Err(self.stop(ArmFault::PositionLimit {
                    joint: j,
                    value: target[j],
                }));
            }
            let speed = (target[j] - self.target[j]).abs() / p.t_s;
            if speed > lim.max_speed_rad_s[j] * 1.05 {
                return Err(self.stop(ArmFault::SpeedLimit {
                    joint: j,
                    speed,
                    limit: lim.max_speed_rad_s[j],
                }));
            }
        }
        self.target = target;
        self.params = p;
        self.hold_s = p.t_s;
        Ok(())
    }

    /// `stopj`: decelerate to rest at the acceleration limit, keeping no target.
    pub fn stop_j(&mut self) {
        self.hold_s = 0.0;
    }

    fn stop(&mut self, f: ArmFault) -> ArmFault {
        self.fault = Some(f.clone());
        self.hold_s = 0.0;
        f
    }

    /// Advances the controller by `dt_s`, in 2 ms ticks.
    pub fn step(&mut self, dt_s: f64) {
        self.tick_acc_s += dt_s;
        while self.tick_acc_s >= TICK_S - 1e-12 {
            self.tick_acc_s -= TICK_S;
            self.tick();
        }
    }

    fn tick(&mut self) {
        let lim = self.dh.limits;
        let active = self.fault.is_none() && self.hold_s > 0.0;
        let alpha = (TICK_S / self.params.lookahead_s).min(1.0);
        let wp = self.params.gain / 10.0;
        for j in 0..6 {
            let want = if active {
                let prev = self.filtered[j];
                self.filtered[j] += alpha * (self.target[j] - self.filtered[j]);
                self.filtered_vel[j] = (self.filtered[j] - prev) / TICK_S;
                wp * (self.filtered[j] - self.q[j]) + self.filtered_vel[j]
            } else {
                self.filtered[j] = self.q[j];
                self.filtered_vel[j] = 0.0;
                0.0
            };
            let want = want.clamp(-lim.max_speed_rad_s[j], lim.max_speed_rad_s[j]);
            let dv = (want - self.qd[j]).clamp(-HW_ACCEL_RAD_S2 * TICK_S, HW_ACCEL_RAD_S2 * TICK_S);
            self.qd[j] += dv;
            self.q[j] += self.qd[j] * TICK_S;
        }
        if self.hold_s > 0.0 {
            self.hold_s -= TICK_S;
        }
        self.time_s += TICK_S;
    }
}
