//! A rectification task: look, choose the primitive Φ names, run it, look again — until the
//! agent sees the part front up on the goal, or gives up.
//!
//! The class is decided by a majority over three fresh observations (taken after the previous
//! primitive ended), so one misread frame does not pick the wrong primitive; the primitive itself
//! is chosen and checked against the arm by a [`Planner`] (`super::plan`) while the arm holds, and
//! so is what is left of it when its approach ends. During an approach (before the grasp commits)
//! the watchdog holds the arm when the newest frame is older than the configured age.

use super::perception_stream::Observation;
use super::plan::{Active, Job, PlanRequest, Planner, RestCheck};
use super::recheck::{Places, Recheck};
use super::task_event::LOOK_PATIENCE_S;
pub use super::task_event::{TaskEvent, TaskFault};
use crate::anchoring::AnchorObservation;
use crate::primitives::pick_place::half_turn_wrapped;
use crate::primitives::{ArmModel, Command, GripperReading, Status, Tick};
use agile_shared::config::{FlipSupport, PrimitivesConfig, TaskConfig};
use agile_shared::Face;
use agile_vision::camera::MountedCamera;
use nalgebra::Isometry3;

/// Observations voted over before choosing a primitive.
pub const VOTES: usize = 3;
/// Waiting longer than this for a plan ends the task (s): the relocation search takes tens of
/// milliseconds at worst.
const PLAN_PATIENCE_S: f64 = 2.0;
/// A footprint at least this elongated (major over minor spread, measured) has a major axis
/// the task places to its goal yaw; rounder parts are placed at any yaw. Under the judge's 1.2
/// (sim/README.md) so that every part judged for yaw is placed to it.
pub const YAW_DEFINED_ELONGATION: f64 = 1.1;
/// The task counts a part placed only with its major axis this close to the goal yaw (deg):
/// the judge's 10° less margin for the yaw measured from depth.
pub const PLACE_YAW_TOLERANCE_DEG: f64 = 5.0;

/// The face a look decides on: the majority of `votes`, unless the last primitive left the part
/// with a known face up (`expected`: Primitive I sets a part down as it picked it up) — then a
/// misread of the placed part must not start a flip, and only a unanimous look overrides it.
pub fn vote(votes: &[AnchorObservation], expected: Option<Face>) -> Face {
    if let Some(e) = expected {
        if votes.iter().any(|o| o.class == e) {
            return e;
        }
    }
    let fronts = votes.iter().filter(|o| o.class == Face::Front).count();
    if 2 * fronts > votes.len() {
        Face::Front
    } else {
        Face::Back
    }
}

#[derive(Debug, Clone)]
enum State {
    Looking {
        after_ns: u64,
        since_s: f64,
        votes: Vec<AnchorObservation>,
    },
    /// Waiting for the planner's reply to request `id`; the arm holds.
    Planning {
        id: u64,
        since_s: f64,
    },
    /// The approach has ended: waiting for the planner's check of the rest of the primitive
    /// (request `id`), which it holds; the arm holds. `phase` is the phase the primitive
    /// entered when it committed, announced once the check passes.
    Checking {
        id: u64,
        since_s: f64,
        phase: Option<(&'static str, &'static str)>,
    },
    Running(Box<Active>),
    Ended,
}

/// One task.
#[derive(Debug, Clone)]
pub struct Task {
    prim: PrimitivesConfig,
    cfg: TaskConfig,
    state: State,
    used: u32,
    holding: bool,
    expected: Option<Face>,
    after_flip: Option<FlipSupport>,
    /// Where the latest pick-and-place of a part seen front up picked it (m).
    front_seen_at: Option<[f64; 2]>,
    recheck: Recheck,
    outcome: Option<Result<(), TaskFault>>,
    view: Option<MountedCamera>,
    goal_yaw_rad: Option<f64>,
}

impl Task {
    /// A task that looks at frames captured from `now_ns` on.
    pub fn new(prim: &PrimitivesConfig, cfg: &TaskConfig, now_ns: u64) -> Self {
        Self {
            prim: prim.clone(),
            cfg: cfg.clone(),
            state: State::Looking {
                after_ns: now_ns,
                since_s: 0.0,
                votes: Vec::with_capacity(VOTES),
            },
            used: 0,
            holding: false,
            expected: None,
            after_flip: None,
            front_seen_at: None,
            recheck: Recheck::Idle,
            outcome: None,
            view: None,
            goal_yaw_rad: None,
        }
    }

    /// The same task setting the part's major axis down at `goal_yaw_rad` (world, rad, modulo
    /// π) when its shape defines one ([`YAW_DEFINED_ELONGATION`]); `None`: any yaw.
    pub fn with_goal_yaw(mut self, goal_yaw_rad: Option<f64>) -> Self {
        self.goal_yaw_rad = goal_yaw_rad;
        self
    }

    /// The goal yaw this observation's part is placed to: none when the task has none or the
    /// part's footprint is too round or square for a major axis.
    fn goal_yaw_for(&self, obs: &AnchorObservation) -> Option<f64> {
        self.goal_yaw_rad
            .filter(|_| obs.elongation >= YAW_DEFINED_ELONGATION)
    }

    /// The same task knowing the camera's calibration: a flip that would land the part where
    /// the camera cannot see all of it is not run there (the next look would lose the part);
    /// the part is moved first. Without it, only the arm's reach is checked.
    pub fn with_view(mut self, camera: MountedCamera) -> Self {
        self.view = Some(camera);
        self
    }

    /// `Some(Ok)` on success, `Some(Err)` on failure, `None` while running.
    pub fn outcome(&self) -> Option<&Result<(), TaskFault>> {
        self.outcome.as_ref()
    }

    /// Primitives started so far.
    pub fn primitives_used(&self) -> u32 {
        self.used
    }

    /// Current primitive and phase, if one runs.
    pub fn phase(&self) -> Option<(&'static str, &'static str)> {
        match &self.state {
            State::Running(a) => Some((a.name(), a.phase())),
            _ => None,
        }
    }

    /// Ends the task with `fault`.
    pub fn fail(&mut self, fault: TaskFault, emit: &mut impl FnMut(TaskEvent)) {
        if self.outcome.is_none() {
            emit(TaskEvent::Failed(fault.clone()));
            self.outcome = Some(Err(fault));
        }
        self.state = State::Ended;
    }

    /// One control tick with the measured and the last commanded TCP: returns the command to
    /// execute (none once ended, while looking, and while `planner` plans the next primitive).
    /// `arm` checks and times paths against the arm.
    #[allow(clippy::too_many_arguments)] // one tick's inputs, each named
    pub fn step(
        &mut self,
        now_ns: u64,
        dt_s: f64,
        tcp: &Isometry3<f64>,
        commanded: &Isometry3<f64>,
        gripper: GripperReading,
        force_n: [f64; 3],
        fresh: Option<&Observation>,
        newest_capture_ns: Option<u64>,
        max_age_ns: u64,
        arm: &dyn ArmModel,
        planner: &mut dyn Planner,
        emit: &mut impl FnMut(TaskEvent),
    ) -> Option<Command> {
        match &mut self.state {
            State::Ended => None,
            State::Planning { .. } => {
                self.await_plan(dt_s, commanded, arm, planner, emit);
                None
            }
            State::Looking {
                after_ns,
                since_s,
                votes,
            } => {
                *since_s += dt_s;
                if let Some(o) = fresh.filter(|o| o.capture_ns >= *after_ns) {
                    if let Some(a) = o.anchor {
                        votes.push(a);
                    }
                }
                if votes.len() >= VOTES {
                    let votes = std::mem::take(votes);
                    self.decide(votes, commanded, arm, planner, emit);
                } else if *since_s > LOOK_PATIENCE_S {
                    self.fail(TaskFault::PartNotFound, emit);
                }
                None
            }
            State::Checking { .. } => {
                self.await_rest(dt_s, now_ns, planner, emit);
                None
            }
            State::Running(active) => {
                // The watchdog guards the phases that use perception.
                let age_ns = newest_capture_ns.map_or(u64::MAX, |c| now_ns.saturating_sub(c));
                let stale = !active.committed() && age_ns > max_age_ns;
                if stale != self.holding {
                    self.holding = stale;
                    emit(if stale {
                        TaskEvent::WatchdogHold {
                            age_ms: age_ns as f64 / 1e6,
                        }
                    } else {
                        TaskEvent::WatchdogResume
                    });
                }
                let before = active.phase();
                let tick = Tick {
                    dt_s,
                    hold: stale,
                    tcp: *tcp,
                    gripper,
                    force_n,
                    observation: fresh.and_then(|o| o.anchor.as_ref()),
                    arm,
                };
                let was_committed = active.committed();
                let (cmd, status) = active.step(&tick);
                let (name, after) = (active.name(), active.phase());
                if let Some(c) = cmd.contact {
                    // The table is where the contact found it for the rest of the task too: the
                    // next primitive plans to it instead of meeting it early again.
                    self.prim.table_z_m += c.table_offset_m;
                    emit(TaskEvent::Contact {
                        primitive: name,
                        contact: c,
                    });
                }
                let entered = (after != before).then_some((name, after));
                if !was_committed && active.committed() && status == Status::Running {
                    // The approach is over and the plan fixed: what it re-targeted to was not
                    // checked when the primitive was chosen. The planner checks it while the
                    // arm holds at the end of the approach.
                    self.check_rest(entered, now_ns, arm, planner, emit);
                    return Some(cmd);
                }
                if let (Some((primitive, phase)), Status::Running) = (entered, &status) {
                    emit(TaskEvent::Phase { primitive, phase });
                }
                match status {
                    Status::Running => {}
                    Status::Done => {
                        self.expected = active.leaves();
                        // A relocation moves the part without turning it over: that the flip
                        // before it let the part fall back still holds for the next flip.
                        self.after_flip = match &**active {
                            Active::Pivot(r) => Some(r.phases().support()),
                            Active::Pick(_, Face::Back) => self.after_flip,
                            Active::Pick(..) => None,
                        };
                        self.look_again(now_ns);
                    }
                    Status::Failed(f) => self.fail(f.into(), emit),
                }
                Some(cmd)
            }
        }
    }

    /// Looks at the part again, with frames captured from `now_ns` on.
    fn look_again(&mut self, now_ns: u64) {
        self.state = State::Looking {
            after_ns: now_ns,
            since_s: 0.0,
            votes: Vec::with_capacity(VOTES),
        };
    }

    /// Hands the running primitive to the planner for the check of its rest.
    fn check_rest(
        &mut self,
        phase: Option<(&'static str, &'static str)>,
        now_ns: u64,
        arm: &dyn ArmModel,
        planner: &mut dyn Planner,
        emit: &mut impl FnMut(TaskEvent),
    ) {
        let State::Running(active) = std::mem::replace(
            &mut self.state,
            State::Checking {
                id: 0,
                since_s: 0.0,
                phase,
            },
        ) else {
            return;
        };
        let id = planner.submit(
            Job::Rest(RestCheck {
                active,
                q: arm.joints(),
            }),
            arm,
        );
        if let State::Checking { id: pending, .. } = &mut self.state {
            *pending = id;
        }
        // A planner in the cycle has answered already: go on in this one.
        self.await_rest(0.0, now_ns, planner, emit);
    }

    /// Takes the planner's check of the rest, if it has come: the primitive goes on, or it is
    /// given up before the grasp and the part looked at again.
    fn await_rest(
        &mut self,
        dt_s: f64,
        now_ns: u64,
        planner: &mut dyn Planner,
        emit: &mut impl FnMut(TaskEvent),
    ) {
        let State::Checking { id, since_s, phase } = &mut self.state else {
            return;
        };
        *since_s += dt_s;
        let (id, waited_s, phase) = (*id, *since_s, *phase);
        while let Some(reply) = planner.poll() {
            if reply.id != id {
                continue; // an earlier task's request, answered after it ended
            }
            match reply.result {
                Ok(plan) => {
                    if let Some((primitive, phase)) = phase {
                        emit(TaskEvent::Phase { primitive, phase });
                    }
                    self.state = State::Running(plan.active);
                }
                Err(TaskFault::Unreachable(rest)) => {
                    emit(TaskEvent::Replanning { rest });
                    self.look_again(now_ns);
                }
                Err(f) => self.fail(f, emit),
            }
            return;
        }
        if waited_s > PLAN_PATIENCE_S {
            self.fail(planner_silent(), emit);
        }
    }

    fn decide(
        &mut self,
        votes: Vec<AnchorObservation>,
        tcp: &Isometry3<f64>,
        arm: &dyn ArmModel,
        planner: &mut dyn Planner,
        emit: &mut impl FnMut(TaskEvent),
    ) {
        let Some(newest) = votes.last().copied() else {
            return;
        };
        let mut class = vote(&votes, self.expected);
        if matches!(self.recheck, Recheck::Moving { .. }) {
            class = vote(&votes, None);
            let front_up = class == Face::Front;
            self.recheck = if front_up {
                Recheck::Confirmed
            } else {
                Recheck::Spent
            };
            emit(TaskEvent::Rechecked { front_up });
        }
        let mut overruled = false;
        if self.expected == Some(Face::Front) && class == Face::Back {
            match self.recheck {
                Recheck::Idle => {
                    let places = self
                        .front_seen_at
                        .filter(|_| self.cfg.recheck && self.used < self.cfg.max_primitives)
                        .map(|at| Places::around(&newest, at, self.view.as_ref()));
                    if let Some((places, to)) = places.and_then(|p| Some((p, p.get(0)?))) {
                        let obs = newest.as_front();
                        self.recheck = Recheck::Moving {
                            obs,
                            places,
                            next: 0,
                        };
                        emit(TaskEvent::Rechecking { to_m: to });
                        self.plan(obs, to, tcp, arm, planner, emit);
                        return;
                    }
                }
                Recheck::Confirmed => {
                    emit(TaskEvent::MisreadOverruled);
                    class = Face::Front;
                    overruled = true;
                }
                Recheck::Moving { .. } | Recheck::Spent => {}
            }
        }
        // The newest observation of the winning class (of an overruled look: the newest,
        // taken as front up).
        let obs = if overruled {
            newest.as_front()
        } else {
            match votes.iter().rev().find(|o| o.class == class) {
                Some(o) => *o,
                None => return,
            }
        };
        let goal = self.cfg.goal_xy_m;
        let yaw_ok = self.goal_yaw_for(&obs).is_none_or(|g| {
            half_turn_wrapped(obs.yaw_rad - g).abs() <= PLACE_YAW_TOLERANCE_DEG.to_radians()
        });
        if class == Face::Front
            && yaw_ok
            && (obs.centroid.x - goal[0]).hypot(obs.centroid.y - goal[1])
                <= self.cfg.place_tolerance_m
        {
            emit(TaskEvent::Succeeded);
            self.outcome = Some(Ok(()));
            self.state = State::Ended;
            return;
        }
        if self.used >= self.cfg.max_primitives {
            self.fail(TaskFault::GaveUp(self.used), emit);
            return;
        }
        if class == Face::Front {
            self.front_seen_at = Some([obs.centroid.x, obs.centroid.y]);
        }
        self.plan(obs, goal, tcp, arm, planner, emit);
    }

    /// Asks `planner` for the primitive `obs` calls for, toward `goal`.
    fn plan(
        &mut self,
        obs: AnchorObservation,
        goal: [f64; 2],
        tcp: &Isometry3<f64>,
        arm: &dyn ArmModel,
        planner: &mut dyn Planner,
        emit: &mut impl FnMut(TaskEvent),
    ) {
        let id = planner.submit(
            Job::Choose(PlanRequest {
                obs,
                goal,
                goal_yaw_rad: self.goal_yaw_for(&obs),
                tcp: *tcp,
                q: arm.joints(),
                prim: self.prim.clone(),
                view: self.view,
                after_flip: self.after_flip,
            }),
            arm,
        );
        self.state = State::Planning { id, since_s: 0.0 };
        // A planner in the cycle has answered already: start the primitive in this one.
        self.await_plan(0.0, tcp, arm, planner, emit);
    }

    /// Takes the planner's reply to the pending request, if it has come: the primitive starts,
    /// or the task ends with why there is none.
    fn await_plan(
        &mut self,
        dt_s: f64,
        tcp: &Isometry3<f64>,
        arm: &dyn ArmModel,
        planner: &mut dyn Planner,
        emit: &mut impl FnMut(TaskEvent),
    ) {
        let State::Planning { id, since_s } = &mut self.state else {
            return;
        };
        *since_s += dt_s;
        let (id, waited_s) = (*id, *since_s);
        while let Some(reply) = planner.poll() {
            if reply.id != id {
                continue; // an earlier task's request, answered after it ended
            }
            match reply.result {
                Ok(plan) => {
                    if let Some(e) = plan.chosen {
                        emit(e);
                    }
                    if let Some(e) = plan.relocating {
                        emit(e);
                    }
                    let active = plan.active;
                    self.used += 1;
                    emit(TaskEvent::Primitive(active.name()));
                    emit(TaskEvent::Phase {
                        primitive: active.name(),
                        phase: active.phase(),
                    });
                    self.state = State::Running(active);
                }
                Err(f @ TaskFault::Unreachable(_)) => {
                    let Recheck::Moving { obs, places, next } = self.recheck else {
                        self.fail(f, emit);
                        return;
                    };
                    if let Some(to) = places.get(next + 1) {
                        // Nothing has moved: the same part, toward the next place.
                        self.recheck = Recheck::Moving {
                            obs,
                            places,
                            next: next + 1,
                        };
                        emit(TaskEvent::Rechecking { to_m: to });
                        self.plan(obs, to, tcp, arm, planner, emit);
                    } else {
                        // No third place can be reached from here: the contradicting look is
                        // believed after all, on a fresh look (nothing has moved since the
                        // last one, so any new frame will do).
                        self.recheck = Recheck::Spent;
                        self.look_again(0);
                    }
                }
                Err(f) => self.fail(f, emit),
            }
            return;
        }
        if waited_s > PLAN_PATIENCE_S {
            self.fail(planner_silent(), emit);
        }
    }
}

/// The fault of a planner that has not answered within [`PLAN_PATIENCE_S`].
fn planner_silent() -> TaskFault {
    TaskFault::Backend(format!(
        "the planner did not answer within {PLAN_PATIENCE_S} s"
    ))
}
