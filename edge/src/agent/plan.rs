//! Choosing the primitive a look calls for, checked against the arm before anything moves: Φ's
//! primitive where the part lies, or Primitive I moving the part first; and, once an approach
//! has re-targeted a primitive and ended, the check of what is left of it. This is the slow part of
//! a decision (a flip's reach check, the relocation search: milliseconds, tens of them at worst,
//! docs/closed-loop.md), longer than a control period at high rates, so the real-time agent runs
//! it on a planning thread ([`ThreadPlanner`]) while the control loop holds the arm; virtual time
//! and tests plan in the cycle that asks ([`InlinePlanner`]), which keeps them deterministic.

use super::gated_arm::GatedArm;
use super::task_event::{TaskEvent, TaskFault};
use crate::anchoring::{anchor, AnchorObservation, PivotPlan, Primitive};
use crate::primitives::feasibility::friction_demand;
use crate::primitives::sequence::Phases;
use crate::primitives::{
    check_reach, check_reach_from, ArmModel, Command, PickPlace, PivotFlip, Runner, Status, Tick,
    Unreachable,
};
use crate::servo::SafetyGate;
use agile_shared::config::{FlipSupport, PrimitivesConfig};
use agile_shared::kinematics::Joints;
use agile_shared::Face;
use agile_vision::camera::MountedCamera;
use nalgebra::{Isometry3, Vector3};
use std::sync::mpsc;

/// A pivot flip the arm cannot reach where the part lies (the leverage rotation swings the
/// wrist out past the pivot, toward the elbow's stretched singularity on far parts; the tilted
/// wrist folds in too close on near ones) is tried with the part moved, nearest shifts first, in
/// steps of this much (m)...
const RELOCATE_STEP_M: f64 = 0.03;
/// ...up to this far (m).
const RELOCATE_MAX_M: f64 = 0.15;
/// A flip must leave the part this far inside the image (px): the next look segments the whole
/// part, and a footprint cut by the border gives a wrong centroid and rim.
pub const VIEW_MARGIN_PX: f64 = 12.0;

/// The primitive a task runs.
#[derive(Debug, Clone)]
pub(crate) enum Active {
    /// Primitive I, carrying a part seen with this face up (Back: a relocation before a flip).
    Pick(Runner<PickPlace>, Face),
    /// Primitive II.
    Pivot(Runner<PivotFlip>),
}

impl Active {
    pub(crate) fn step(&mut self, t: &Tick<'_>) -> (Command, Status) {
        match self {
            Active::Pick(r, _) => r.step(t),
            Active::Pivot(r) => r.step(t),
        }
    }
    pub(crate) fn phase(&self) -> &'static str {
        match self {
            Active::Pick(r, _) => r.phase(),
            Active::Pivot(r) => r.phase(),
        }
    }
    pub(crate) fn name(&self) -> &'static str {
        match self {
            Active::Pick(..) => "pick_place",
            Active::Pivot(r) => r.phases().name(),
        }
    }
    /// The face the part should show once this primitive is done: Primitive I sets a part down
    /// as it picked it up; whether a flip turned it over only a look can say.
    pub(crate) fn leaves(&self) -> Option<Face> {
        match self {
            Active::Pick(_, face) => Some(*face),
            Active::Pivot(_) => None,
        }
    }
    pub(crate) fn committed(&self) -> bool {
        match self {
            Active::Pick(r, _) => r.committed(),
            Active::Pivot(r) => r.committed(),
        }
    }
    /// Whether what is left of the primitive, as its approach re-targeted it, can be run.
    pub(crate) fn check_rest(&self, arm: &dyn ArmModel) -> Result<(), Unreachable> {
        match self {
            Active::Pick(r, _) => check_reach_from(r.phases(), 1, &r.commanded(), arm).map(|_| ()),
            Active::Pivot(r) => check_reach_from(r.phases(), 1, &r.commanded(), arm).map(|_| ()),
        }
    }
}

/// Everything a decision needs, by value: a planning thread shares nothing with the task.
#[derive(Debug, Clone)]
pub struct PlanRequest {
    /// The observation the look decided on (its class is the primitive's).
    pub obs: AnchorObservation,
    /// Where the part goes (m, base frame).
    pub goal: [f64; 2],
    /// The yaw its major axis goes to (rad, modulo π), or `None` for any yaw.
    pub goal_yaw_rad: Option<f64>,
    /// The TCP the arm holds (last commanded).
    pub tcp: Isometry3<f64>,
    /// The joints of that TCP (the spline's newest waypoint).
    pub q: Joints,
    /// Motion parameters.
    pub prim: PrimitivesConfig,
    /// The camera, when known: a flip must land the part in its view.
    pub view: Option<MountedCamera>,
    /// The previous primitive was a flip made with this support, or a relocation after one:
    /// a part still back up then fell back from that flip, and the next lets go past vertical
    /// ([`PivotFlip::past_vertical`]) — in the air, under `flip_support = "choose"`, after a
    /// pivot.
    pub after_flip: Option<FlipSupport>,
}

/// A running primitive whose approach has ended and fixed the plan: what is left of it, as the
/// approach re-targeted it, was not checked when it was chosen. Checking it is a reach check
/// (about a millisecond), so it too leaves the control cycle.
#[derive(Debug, Clone)]
pub struct RestCheck {
    /// Boxed as the task holds it: handed over and back without allocating.
    pub(crate) active: Box<Active>,
    /// The joints the arm holds (the spline's newest waypoint).
    pub q: Joints,
}

/// What a planner is asked.
// By value, not boxed: the channel's slots are sized once for the larger variant, and a box
// would be an allocation on the control thread for every request.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
pub enum Job {
    /// Choose the primitive a look calls for ([`choose`]).
    Choose(PlanRequest),
    /// Check the rest of a running primitive: the reply gives it back to run on, or
    /// [`TaskFault::Unreachable`] when it cannot be run.
    Rest(RestCheck),
}

impl From<PlanRequest> for Job {
    fn from(req: PlanRequest) -> Self {
        Job::Choose(req)
    }
}

impl Job {
    /// The joints the arm holds while the job is planned.
    fn q(&self) -> Joints {
        match self {
            Job::Choose(r) => r.q,
            Job::Rest(r) => r.q,
        }
    }

    /// Plans the job against `arm`.
    fn run(self, arm: &dyn ArmModel) -> Result<Plan, TaskFault> {
        match self {
            Job::Choose(req) => choose(&req, arm),
            Job::Rest(RestCheck { active, .. }) => match active.check_rest(arm) {
                Ok(()) => Ok(Plan::boxed(active)),
                Err(rest) => Err(TaskFault::Unreachable(rest)),
            },
        }
    }
}

/// A chosen primitive.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Boxed where it is planned, so that the control thread moves it without allocating.
    pub(crate) active: Box<Active>,
    /// The relocation, when the primitive moves the part before a flip.
    pub relocating: Option<TaskEvent>,
    /// The flip's support and why, when it was chosen ([`TaskEvent::FlipChosen`]).
    pub chosen: Option<TaskEvent>,
}

impl Plan {
    fn new(active: Active) -> Self {
        Self::boxed(Box::new(active))
    }
    fn boxed(active: Box<Active>) -> Self {
        Self {
            active,
            relocating: None,
            chosen: None,
        }
    }
}

/// A planner's answer to the request it numbered `id`.
#[derive(Debug, Clone)]
pub struct PlanReply {
    /// The number [`Planner::submit`] gave the request.
    pub id: u64,
    /// The primitive, or why there is none.
    pub result: Result<Plan, TaskFault>,
}

/// Where a task's decisions are planned.
pub trait Planner {
    /// Hands a job over and numbers it; `arm` is the control cycle's view of the arm, which a
    /// planner in the cycle plans with.
    fn submit(&mut self, job: Job, arm: &dyn ArmModel) -> u64;
    /// A reply, when one has arrived (replies to older requests too: match the number).
    fn poll(&mut self) -> Option<PlanReply>;
}

/// Plans in the cycle that submits: the reply is there at once.
#[derive(Debug, Default)]
pub struct InlinePlanner {
    next: u64,
    reply: Option<PlanReply>,
}

impl Planner for InlinePlanner {
    fn submit(&mut self, job: Job, arm: &dyn ArmModel) -> u64 {
        self.next += 1;
        self.reply = Some(PlanReply {
            id: self.next,
            result: job.run(arm),
        });
        self.next
    }

    fn poll(&mut self) -> Option<PlanReply> {
        self.reply.take()
    }
}

/// Plans on a thread of its own, with its own copy of the safety gate. Requests and replies go
/// through bounded channels whose slots are allocated once: submitting and polling never block
/// or allocate on the control thread.
pub struct ThreadPlanner {
    requests: mpsc::SyncSender<(u64, Job)>,
    replies: mpsc::Receiver<PlanReply>,
    next: u64,
    refused: Option<PlanReply>,
}

impl ThreadPlanner {
    /// Starts the planning thread for the arm behind `gate`, streamed at `period_s`.
    pub fn spawn(gate: SafetyGate, period_s: f64) -> std::io::Result<Self> {
        let (requests, inbox) = mpsc::sync_channel::<(u64, Job)>(1);
        let (outbox, replies) = mpsc::sync_channel(2);
        std::thread::Builder::new()
            .name("planner".into())
            .spawn(move || {
                // Ends when the controller, which holds the sender, is dropped.
                for (id, job) in inbox {
                    let arm = GatedArm::new(&gate, job.q(), period_s);
                    let reply = PlanReply {
                        id,
                        result: job.run(&arm),
                    };
                    if outbox.send(reply).is_err() {
                        break;
                    }
                }
            })?;
        Ok(Self {
            requests,
            replies,
            next: 0,
            refused: None,
        })
    }
}

impl Planner for ThreadPlanner {
    fn submit(&mut self, job: Job, _arm: &dyn ArmModel) -> u64 {
        self.next += 1;
        let id = self.next;
        if let Err(e) = self.requests.try_send((id, job)) {
            let why = match e {
                mpsc::TrySendError::Full(_) => "the planner is busy with an earlier request",
                mpsc::TrySendError::Disconnected(_) => "the planning thread has stopped",
            };
            self.refused = Some(PlanReply {
                id,
                result: Err(TaskFault::Backend(why.into())),
            });
        }
        id
    }

    fn poll(&mut self) -> Option<PlanReply> {
        if let Some(r) = self.refused.take() {
            return Some(r);
        }
        match self.replies.try_recv() {
            Ok(r) => Some(r),
            Err(mpsc::TryRecvError::Empty) => None,
            Err(mpsc::TryRecvError::Disconnected) => Some(PlanReply {
                id: self.next,
                result: Err(TaskFault::Backend("the planning thread has stopped".into())),
            }),
        }
    }
}

/// Whether the camera (when known) sees the part of `plan` whole, before and after the flip.
fn in_view(view: Option<&MountedCamera>, plan: &PivotPlan) -> bool {
    view.is_none_or(|cam| {
        let [landed_centroid, landed_rim] = plan.landing();
        [plan.centroid, plan.rim, landed_centroid, landed_rim]
            .iter()
            .all(|p| cam.sees(p, VIEW_MARGIN_PX))
    })
}

/// Φ, checked against the arm before anything moves: the primitive the anchor names, or — for a
/// flip the arm cannot reach where the part lies, or that would land it out of view — Primitive
/// I moving the part first.
pub fn choose(req: &PlanRequest, arm: &dyn ArmModel) -> Result<Plan, TaskFault> {
    let (obs, goal, tcp) = (&req.obs, req.goal, &req.tcp);
    let pre_tilt = req.prim.pre_tilt_deg.to_radians();
    let plan = anchor(obs, pre_tilt).map_err(|e| TaskFault::Primitive(e.into()))?;
    let plan = match plan {
        Primitive::PickPlace(p) => {
            let pick = PickPlace::new(p, &req.prim, goal, tcp.rotation).to_yaw(req.goal_yaw_rad);
            check_reach(&pick, tcp, arm).map_err(TaskFault::Unreachable)?;
            return Ok(Plan::new(Active::Pick(
                Runner::new(pick, *tcp),
                Face::Front,
            )));
        }
        Primitive::PivotFlip(p) => p,
    };
    let (prim, chosen) = support_for(req, &plan);
    // A part still back up after a flip was let go short of vertical and fell back: the next
    // flip lets go past vertical.
    let flip_of = |plan, reference| {
        let f = PivotFlip::new(plan, &prim, reference);
        if req.after_flip.is_some() {
            f.past_vertical()
        } else {
            f
        }
    };
    let flip = flip_of(plan, tcp.rotation);
    let refused = if in_view(req.view.as_ref(), &plan) {
        check_reach(&flip, tcp, arm).map(|_| ())
    } else {
        Err(Unreachable {
            primitive: flip.name(),
            phase: "release",
            why: "out_of_view",
        })
    };
    let Err(refused) = refused else {
        return Ok(Plan {
            chosen,
            ..Plan::new(Active::Pivot(Runner::new(flip, *tcp)))
        });
    };
    // Along the line to the base: toward it when the wrist's swing past the pivot leaves
    // the reach, away from it when the tilted wrist folds in too close; toward the goal,
    // which the camera sees, when the flip would land the part out of view.
    let c = Vector3::new(obs.centroid.x, obs.centroid.y, 0.0);
    let toward_base = -c
        .try_normalize(1e-6)
        .ok_or(TaskFault::Unreachable(refused))?;
    let mut directions = vec![toward_base, -toward_base];
    if let Some(g) = (Vector3::new(goal[0], goal[1], 0.0) - c).try_normalize(1e-6) {
        if g.dot(&toward_base).abs() < 0.99 {
            directions.push(g);
        }
    }
    let Ok(Primitive::PickPlace(pick_plan)) = anchor(&obs.as_front(), pre_tilt) else {
        return Err(TaskFault::Unreachable(refused));
    };
    let relocation = |d: Vector3<f64>| -> Option<Runner<PickPlace>> {
        let moved_plan = plan.shifted(d);
        if !in_view(req.view.as_ref(), &moved_plan) {
            return None;
        }
        // Most shifts fail at the flip: try it from here first, which needs no move.
        check_reach(&flip_of(moved_plan, tcp.rotation), tcp, arm).ok()?;
        let to = [obs.centroid.x + d.x, obs.centroid.y + d.y];
        let pick = PickPlace::new(pick_plan, &req.prim, to, tcp.rotation);
        let end = check_reach(&pick, tcp, arm).ok()?;
        let moved = flip_of(moved_plan, end.rotation);
        check_reach(&moved, &end, arm).ok()?;
        Some(Runner::new(pick, *tcp))
    };
    // The smallest shift at which both the move and the flip after it can be run, one
    // step further when that works too: the part is looked at again after the move, and a
    // rim or pivot measured a pixel off must not leave the flip just out of reach.
    let steps = (RELOCATE_MAX_M / RELOCATE_STEP_M).round() as i32;
    for k in 1..=steps {
        for dir in &directions {
            let shift = |k: i32| dir * (f64::from(k) * RELOCATE_STEP_M);
            let Some(first) = relocation(shift(k)) else {
                continue;
            };
            let (runner, d) = match relocation(shift(k + 1)) {
                Some(r) if k < steps => (r, shift(k + 1)),
                _ => (first, shift(k)),
            };
            return Ok(Plan {
                active: Box::new(Active::Pick(runner, Face::Back)),
                relocating: Some(TaskEvent::Relocating {
                    flip: refused,
                    shift_m: [d.x, d.y],
                }),
                chosen,
            });
        }
    }
    Err(TaskFault::Unreachable(refused))
}

/// The motion parameters a flip of `plan` is made with: the configured ones, or, under
/// `flip_support = "choose"`, the support chosen for it and the event that says why. The pivot
/// is chosen where its friction demand ([`friction_demand`], over the turn it would make) is
/// within `table_friction`; the air where it is not, and after a pivot that let the part fall
/// back, so that the next attempt changes what carries the part rather than repeating it.
fn support_for(req: &PlanRequest, plan: &PivotPlan) -> (PrimitivesConfig, Option<TaskEvent>) {
    let mut prim = req.prim.clone();
    if prim.flip_support != FlipSupport::Choose {
        return (prim, None);
    }
    let mut pivot = PivotFlip::new(*plan, &prim, req.tcp.rotation);
    if req.after_flip.is_some() {
        pivot = pivot.past_vertical();
    }
    let demand = friction_demand(plan, prim.pivot_inset_m, pivot.rotation_rad()).mu;
    let after_pivot = req.after_flip == Some(FlipSupport::Table);
    prim.flip_support = if after_pivot || demand > prim.table_friction {
        FlipSupport::Air
    } else {
        FlipSupport::Table
    };
    let flip = PivotFlip::new(*plan, &prim, req.tcp.rotation).name();
    let event = TaskEvent::FlipChosen {
        flip,
        demand,
        assumed: prim.table_friction,
        after_pivot,
    };
    (prim, Some(event))
}
