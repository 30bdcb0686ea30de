//! What the primitives share: the per-tick inputs and outputs, and the runner that steps a
//! primitive's phases — move along a timed path and wait until the arm has arrived, or command
//! the gripper and wait until it has closed on the part or opened. A guarded phase's move stops
//! where the wrist force says it met the table ([`super::guard`]).

use super::guard::{table_offset, Contact, Guard, Watch, MAX_TABLE_OFFSET_M};
use super::hold::{speed_at, Override};
use super::motion::{Descent, Line, RetargetableLine, Rotation};
use super::profile::ProfileError;
use super::reach::held_in_tcp;
use crate::anchoring::{AnchorError, AnchorObservation};
use crate::servo::safety::{ToolState, HELD_POINTS};
use agile_shared::kinematics::Joints;
use nalgebra::{Isometry3, Point3};

/// The arm has arrived when the measured TCP is this close to the path's end (m) and the
/// commanded joints are at rest ([`ArmModel::at_rest`]).
const ARRIVED_M: f64 = 0.002;
/// Waiting longer than this past a path's end, or for the gripper, is a fault (s).
const PATIENCE_S: f64 = 3.0;
/// A grip that asks for it ([`Phases::settles_before_close`]) closes only once the measured
/// TCP is this close to the commanded one (m): a move counts as arrived within [`ARRIVED_M`],
/// but pads that must meet a 2.6 mm sheet at its mid-plane have ±1.3 mm (less on thinner
/// stock), and fingers closing while the arm still sinks the last millimetre pass over the part
/// (seen here: did-009, a grasp on nothing). Opening needs no such precision: the part is
/// already set down.
pub const SETTLED_M: f64 = 0.0003;
/// A close waits at most this long for the arm to settle (s), then goes anyway: an arm with a
/// steady offset (a real one's repeatability is ~0.03 mm) must not stall the task.
pub const SETTLE_PATIENCE_S: f64 = 1.0;

/// The gripper as read back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperReading {
    /// Opening (mm).
    pub width_mm: f64,
    /// Whether the fingers stopped on an object.
    pub object: bool,
}

/// What the primitives may ask about the arm. They plan in Cartesian space; only the control
/// stream knows the arm's inverse kinematics, joint limits and singularities.
pub trait ArmModel {
    /// The factor ≥ 1 by which `path`'s clock is slowed when it starts from the TCP the arm was
    /// last commanded to, so its joints stay within their speed and acceleration limits
    /// (`crate::servo::time_scaling`).
    fn slowdown(&self, path: &Path) -> f64;

    /// Follows `path` through IK from joints `seed` (the joints last commanded when `None`),
    /// every sample inside the workspace box, the joint limits and the singularity margins, and
    /// the tool (`tool`: its opening, a held part) above the table plane; the joints at its
    /// end, or the code of the first check it fails.
    fn follow(
        &self,
        path: &Path,
        seed: Option<&Joints>,
        tool: &ToolState,
    ) -> Result<Joints, &'static str>;

    /// The joints last commanded, which paths start from.
    fn joints(&self) -> Joints;

    /// Whether the joints last commanded have come to rest closely enough that a path timed
    /// from rest may start there: a move that ends with the TCP on its goal can still end with
    /// a joint turning (a re-targeted approach near a wrist singularity, where a tenth of a
    /// degree at the TCP is a fast wrist), and the next path's first step would then be an
    /// acceleration its time scaling never planned for.
    fn at_rest(&self) -> bool;
}

/// What a primitive sees each control tick.
#[derive(Clone, Copy)]
pub struct Tick<'a> {
    /// Time since the previous tick (s).
    pub dt_s: f64,
    /// The watchdog holds the arm: the move slows to a stop along its path and waits
    /// ([`super::hold`]); cleared, it speeds up again the same way.
    pub hold: bool,
    /// Measured TCP pose.
    pub tcp: Isometry3<f64>,
    /// The gripper.
    pub gripper: GripperReading,
    /// Wrist force (N, base frame), as the arm reads it.
    pub force_n: [f64; 3],
    /// An observation newer than the previous tick's, if one arrived.
    pub observation: Option<&'a AnchorObservation>,
    /// The arm, for timing a path that starts this tick.
    pub arm: &'a dyn ArmModel,
}

/// A gripper request.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GripperCmd {
    /// Open fully.
    Open,
    /// Close with this force (N).
    Close {
        /// Force (N).
        force_n: f64,
    },
}

/// What a primitive commands this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// TCP target.
    pub tcp: Isometry3<f64>,
    /// A gripper request to send now (once per phase).
    pub gripper: Option<GripperCmd>,
    /// A guarded move met the table this tick: `tcp` is where the arm is measured, and the
    /// arm is to hold there — the joint stream restarts from the measured joints — before the
    /// phase backs off to its clearance.
    pub contact: Option<Contact>,
    /// The held part's underside in the TCP frame, from the close that took it until the grip
    /// opens: what the safety gate's table check carries with `tcp`.
    pub held: Option<[Point3<f64>; HELD_POINTS]>,
}

/// Why a primitive stopped.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum PrimitiveFault {
    /// The fingers closed on nothing.
    #[error("grasp_missed: the fingers closed to {width_mm:.1} mm without an object")]
    GraspMissed {
        /// Where they stopped.
        width_mm: f64,
    },
    /// The arm or gripper did not get there in time.
    #[error("timeout: phase {phase} did not finish within {PATIENCE_S} s of its plan")]
    Timeout {
        /// The phase.
        phase: &'static str,
    },
    /// A path could not be timed.
    #[error("profile: {0}")]
    Profile(#[from] ProfileError),
    /// A re-target could not be anchored.
    #[error("anchoring: {0}")]
    Anchor(#[from] AnchorError),
    /// A guarded move met something too far above the planned table to be the table.
    #[error(
        "obstacle: phase {phase} met {force_n:.0} N with the lowest point {height_mm:.0} mm \
         above the planned table"
    )]
    Obstacle {
        /// The phase.
        phase: &'static str,
        /// The rise of the vertical wrist force (N).
        force_n: f64,
        /// How far above the planned table (mm).
        height_mm: f64,
    },
}

/// Whether a primitive goes on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Status {
    /// Still running.
    Running,
    /// Finished every phase.
    Done,
    /// Stopped with a fault.
    Failed(PrimitiveFault),
}

/// One phase's action.
// Kept inline rather than boxed: the control loop must not allocate when a phase begins.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    /// Follow a path.
    Move(Path),
    /// Send a gripper request and wait for it.
    Grip(GripperCmd),
}

/// The paths a phase can follow.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Path {
    /// A straight line.
    Line(Line),
    /// A straight line whose goal may move.
    Retargetable(RetargetableLine),
    /// A rotation about an axis.
    Rotation(Rotation),
    /// A straight line ending in a slow search for the table.
    Descent(Descent),
}

impl Path {
    /// TCP pose at path time `t` (s).
    pub fn at(&self, t: f64) -> Isometry3<f64> {
        match self {
            Path::Line(l) => l.at(t),
            Path::Retargetable(l) => l.at(t),
            Path::Rotation(r) => r.at(t),
            Path::Descent(d) => d.at(t),
        }
    }

    /// Planned duration (s).
    pub fn duration_s(&self) -> f64 {
        match self {
            Path::Line(l) => l.duration_s(),
            Path::Retargetable(l) => l.duration_s(),
            Path::Rotation(r) => r.duration_s(),
            Path::Descent(d) => d.duration_s(),
        }
    }

    fn finished(&self, t: f64) -> bool {
        t >= self.duration_s()
            && match self {
                Path::Retargetable(l) => l.caught_up(),
                _ => true,
            }
    }
}

/// A primitive as a list of phases, each built when it is entered.
pub trait Phases {
    /// Primitive name for events.
    fn name(&self) -> &'static str;
    /// Phase names in order.
    fn phase_names(&self) -> &'static [&'static str];
    /// The action of phase `i`, entered with the TCP commanded at `from`.
    fn enter(&mut self, i: usize, from: &Isometry3<f64>) -> Result<Action, PrimitiveFault>;
    /// A new observation during phase `i`; returns a new goal for a retargetable path.
    fn observe(
        &mut self,
        i: usize,
        obs: &AnchorObservation,
    ) -> Result<Option<Isometry3<f64>>, PrimitiveFault>;
    /// Whether the grip of phase `i` waits for the arm to settle on the commanded TCP (within
    /// [`SETTLED_M`], at most [`SETTLE_PATIENCE_S`]) before the fingers close.
    fn settles_before_close(&self, _i: usize) -> bool {
        false
    }
    /// How phase `i`'s move is guarded, if it is a descent toward the table.
    fn guard(&self, _i: usize) -> Option<Guard> {
        None
    }
    /// Phase `i` met the table `table_offset_m` higher than planned: the goals of this phase
    /// (entered again from where the arm stopped) and of the later ones are to use it.
    fn touched(&mut self, _i: usize, _table_offset_m: f64) {}
    /// Points of the part's underside (world, on the table where it lies) that stand for it
    /// once the grip closes: the table check keeps them above the table plane wherever the
    /// pads then carry it. From what the plan measured (anchor, centroid, pivot), at the
    /// table's height — the part lies on it when the grip closes.
    fn underside(&self) -> [Point3<f64>; HELD_POINTS];
    /// The pads' opening once closed on the part (m); by default 0: neither primitive's plan
    /// measures the width the pads close on, and the part's own points ([`Self::underside`])
    /// stand for what is between them.
    fn grip_opening_m(&self) -> f64 {
        0.0
    }
}

/// Steps a [`Phases`] implementation tick by tick.
#[derive(Debug, Clone)]
pub struct Runner<P> {
    phases: P,
    index: usize,
    t_s: f64,
    rate: f64,
    action: Option<Action>,
    commanded: Isometry3<f64>,
    sent_grip: bool,
    retargets: u32,
    watch: Option<Watch>,
    held: Override,
    /// The held part's underside in the TCP frame while the grip holds it.
    underside: Option<[Point3<f64>; HELD_POINTS]>,
}

impl<P: Phases> Runner<P> {
    /// Starts `phases` with the TCP commanded at `from`.
    pub fn new(phases: P, from: Isometry3<f64>) -> Self {
        Self {
            phases,
            index: 0,
            t_s: 0.0,
            rate: 1.0,
            action: None,
            commanded: from,
            sent_grip: false,
            retargets: 0,
            watch: None,
            held: Override::default(),
            underside: None,
        }
    }

    /// The primitive.
    pub fn phases(&self) -> &P {
        &self.phases
    }

    /// Current phase name (the last one once done).
    pub fn phase(&self) -> &'static str {
        let names = self.phases.phase_names();
        names[self.index.min(names.len() - 1)]
    }

    /// Whether the grasp has committed: only the first phase re-targets.
    pub fn committed(&self) -> bool {
        self.index > 0
    }

    /// The TCP commanded last (where the next phase starts).
    pub fn commanded(&self) -> Isometry3<f64> {
        self.commanded
    }

    /// How many observations re-targeted the approach.
    pub fn retargets(&self) -> u32 {
        self.retargets
    }

    /// One control tick.
    pub fn step(&mut self, tick: &Tick<'_>) -> (Command, Status) {
        match self.try_step(tick) {
            Ok(r) => r,
            Err(f) => (
                Command {
                    tcp: self.commanded,
                    gripper: None,
                    contact: None,
                    held: self.underside,
                },
                Status::Failed(f),
            ),
        }
    }

    fn try_step(&mut self, tick: &Tick<'_>) -> Result<(Command, Status), PrimitiveFault> {
        let n = self.phases.phase_names().len();
        if self.index >= n {
            return Ok((self.hold(), Status::Done));
        }
        if self.action.is_none() {
            let action = self.phases.enter(self.index, &self.commanded)?;
            self.rate = path_rate(&action, tick.arm);
            self.action = Some(action);
            self.t_s = 0.0;
            self.sent_grip = false;
            self.watch = self
                .phases
                .guard(self.index)
                .map(|_| Watch::new(&tick.force_n));
        }
        if let Some(contact) = self.guard_trips(tick)? {
            return Ok((
                Command {
                    tcp: self.commanded,
                    gripper: None,
                    contact: Some(contact),
                    held: self.underside,
                },
                Status::Running,
            ));
        }
        // Observations re-target a path while it runs. Once its time is up it settles on the
        // goal it has: a goal still moving then keeps the joints from coming to rest (near a
        // wrist singularity, perception's noise in the yaw alone keeps the wrist turning).
        let running = match &self.action {
            Some(Action::Move(path)) => self.t_s < path.duration_s(),
            _ => true,
        };
        if let Some(obs) = tick.observation.filter(|_| running) {
            if let Some(goal) = self.phases.observe(self.index, obs)? {
                if let Some(Action::Move(Path::Retargetable(l))) = &mut self.action {
                    l.retarget(goal);
                    self.retargets += 1;
                }
            }
        }
        let nominal_m_s = match &self.action {
            Some(Action::Move(path)) => speed_at(path, self.t_s) * self.rate,
            _ => 0.0,
        };
        let dt_s = self.held.advance(tick.hold, tick.dt_s, nominal_m_s);
        self.t_s += dt_s * self.rate;
        let mut grip = None;
        let finished = match &mut self.action {
            Some(Action::Move(path)) => {
                if let Path::Retargetable(l) = path {
                    l.follow(dt_s * self.rate);
                }
                self.commanded = path.at(self.t_s);
                // A guarded move that still watches has arrived at its goal, not near it: its
                // last millimetres are where the table may be, and a phase ended there would
                // stop watching while the arm, lagging its command, goes on into the table.
                let watching = self.watch.is_some_and(|w| w.watching())
                    && self.t_s < path.duration_s() + SETTLE_PATIENCE_S * self.rate;
                let tol = if watching { SETTLED_M } else { ARRIVED_M };
                let arrived =
                    (tick.tcp.translation.vector - self.commanded.translation.vector).norm() < tol
                        && tick.arm.at_rest();
                if path.finished(self.t_s)
                    && !arrived
                    && self.t_s > path.duration_s() + PATIENCE_S * self.rate
                {
                    return Err(PrimitiveFault::Timeout {
                        phase: self.phase(),
                    });
                }
                path.finished(self.t_s) && arrived
            }
            Some(Action::Grip(cmd)) => {
                if !self.sent_grip {
                    let off =
                        (tick.tcp.translation.vector - self.commanded.translation.vector).norm();
                    let waits = matches!(cmd, GripperCmd::Close { .. })
                        && self.phases.settles_before_close(self.index);
                    if !waits || off < SETTLED_M || self.t_s > SETTLE_PATIENCE_S {
                        self.sent_grip = true;
                        if matches!(cmd, GripperCmd::Open) {
                            self.underside = None;
                        }
                        // The gripper's own patience starts with its command.
                        self.t_s = 0.0;
                        grip = Some(*cmd);
                    }
                    false
                } else {
                    let g = tick.gripper;
                    let done = match cmd {
                        GripperCmd::Close { .. } => {
                            if !g.object && g.width_mm < 0.5 {
                                return Err(PrimitiveFault::GraspMissed {
                                    width_mm: g.width_mm,
                                });
                            }
                            if g.object {
                                self.underside =
                                    Some(held_in_tcp(&self.phases.underside(), &self.commanded));
                            }
                            g.object
                        }
                        GripperCmd::Open => g.width_mm >= agile_shared::tool::STROKE_MM - 1.0,
                    };
                    if !done && self.t_s > PATIENCE_S {
                        return Err(PrimitiveFault::Timeout {
                            phase: self.phase(),
                        });
                    }
                    done
                }
            }
            None => false,
        };
        if finished {
            self.index += 1;
            self.action = None;
        }
        let status = if self.index >= n {
            Status::Done
        } else {
            Status::Running
        };
        Ok((
            Command {
                tcp: self.commanded,
                gripper: grip,
                contact: None,
                held: self.underside,
            },
            status,
        ))
    }

    /// Checks the wrist force of a guarded move. When it trips, the arm holds where it is
    /// measured and the phase is entered again from there, planned to the table where it was
    /// met (too far above the planned table, it is not the table: a fault).
    fn guard_trips(&mut self, tick: &Tick<'_>) -> Result<Option<Contact>, PrimitiveFault> {
        let (Some(Action::Move(path)), Some(watch)) = (&self.action, &mut self.watch) else {
            return Ok(None);
        };
        let Some(guard) = self.phases.guard(self.index) else {
            return Ok(None);
        };
        let Some(force_n) = watch.trips(&guard, &tick.force_n) else {
            return Ok(None);
        };
        let phase = self.phase();
        let goal = path.at(path.duration_s());
        let offset = table_offset(&tick.tcp, &goal, guard.clearance_m);
        if offset > MAX_TABLE_OFFSET_M {
            return Err(PrimitiveFault::Obstacle {
                phase,
                force_n,
                height_mm: offset * 1000.0,
            });
        }
        self.phases.touched(self.index, offset);
        self.commanded = tick.tcp;
        let action = self.phases.enter(self.index, &tick.tcp)?;
        self.rate = path_rate(&action, tick.arm);
        self.action = Some(action);
        self.t_s = 0.0;
        Ok(Some(Contact {
            phase,
            force_n,
            table_offset_m: offset,
        }))
    }

    fn hold(&self) -> Command {
        Command {
            tcp: self.commanded,
            gripper: None,
            contact: None,
            held: self.underside,
        }
    }
}

/// Path time per second of `action`: a path the joints cannot follow as planned runs slower.
fn path_rate(action: &Action, arm: &dyn ArmModel) -> f64 {
    match action {
        Action::Move(path) => 1.0 / arm.slowdown(path).max(1.0),
        Action::Grip(_) => 1.0,
    }
}
