//! A cell without a world for driving a [`Task`] look by look: the arm goes where it is
//! commanded (joints by the gate's IK), the fingers close on a part and open fully when asked,
//! and perception is always fresh. Shared by the task tests that follow a task across primitives.

use agile_edge::agent::gated_arm::GatedArm;
use agile_edge::agent::perception_stream::Observation;
use agile_edge::agent::plan::{InlinePlanner, Job, PlanReply, Planner};
use agile_edge::agent::{Task, TaskEvent, TaskFault};
use agile_edge::anchoring::AnchorObservation;
use agile_edge::primitives::{ArmModel, GripperCmd, GripperReading, Unreachable};
use agile_edge::servo::SafetyGate;
use agile_shared::config::{EdgeConfig, SafetyConfig};
use agile_shared::kinematics::{Joints, UR5E};
use agile_shared::tool::TCP_OFFSET_M;
use nalgebra::Isometry3;

pub const PERIOD_S: f64 = 0.02;
pub const PERIOD_NS: u64 = 20_000_000;

/// Which goals a [`Noting`] planner answers as out of reach.
pub type Refusal = Box<dyn Fn([f64; 2]) -> bool>;

/// The in-cycle planner, noting what each choice was told about the flip before it and where
/// it was to take the part; choices toward a goal `refuse` names are answered as out of reach.
#[derive(Default)]
pub struct Noting {
    inner: InlinePlanner,
    /// `after_flip` of every choice, in order.
    pub after_flip: Vec<bool>,
    /// The goal of every choice, in order (m).
    pub goals: Vec<[f64; 2]>,
    /// Goals out of reach, whatever the arm says.
    pub refuse: Option<Refusal>,
    refused: Vec<u64>,
}

impl Planner for Noting {
    fn submit(&mut self, job: Job, arm: &dyn ArmModel) -> u64 {
        let refused = match &job {
            Job::Choose(r) => {
                self.after_flip.push(r.after_flip.is_some());
                self.goals.push(r.goal);
                self.refuse.as_ref().is_some_and(|f| f(r.goal))
            }
            _ => false,
        };
        let id = self.inner.submit(job, arm);
        if refused {
            self.refused.push(id);
        }
        id
    }
    fn poll(&mut self) -> Option<PlanReply> {
        let mut reply = self.inner.poll()?;
        if self.refused.contains(&reply.id) {
            reply.result = Err(TaskFault::Unreachable(Unreachable {
                primitive: "pick_place",
                phase: "transfer",
                why: "workspace",
            }));
        }
        Some(reply)
    }
}

/// The cell, its task, and every event the task emitted.
pub struct Cell {
    gate: SafetyGate,
    /// The task under test.
    pub task: Task,
    /// Its planner.
    pub planner: Noting,
    now_ns: u64,
    tcp: Isometry3<f64>,
    q: Joints,
    q_before: Joints,
    gripper: GripperReading,
    /// Every event so far.
    pub events: Vec<TaskEvent>,
}

impl Default for Cell {
    fn default() -> Self {
        Self::new()
    }
}

impl Cell {
    /// The default configuration's task, the arm at home.
    pub fn new() -> Self {
        Self::with(EdgeConfig::default())
    }

    /// `cfg`'s task, the arm at home.
    pub fn with(cfg: EdgeConfig) -> Self {
        let gate = SafetyGate::new(UR5E, TCP_OFFSET_M, SafetyConfig::default());
        let q = cfg.task.home_q_rad;
        Self {
            tcp: gate.tcp(&q),
            gate,
            task: Task::new(&cfg.primitives, &cfg.task, 0),
            planner: Noting::default(),
            now_ns: 0,
            q,
            q_before: q,
            gripper: GripperReading {
                width_mm: 85.0,
                object: false,
            },
            events: Vec::new(),
        }
    }

    /// One control tick showing `obs` in a frame captured now; whether the task commanded.
    pub fn tick(&mut self, obs: Option<AnchorObservation>) -> bool {
        self.now_ns += PERIOD_NS;
        let frame = obs.map(|a| Observation {
            seq: self.now_ns,
            capture_ns: self.now_ns,
            anchor: Some(a),
        });
        let arm = GatedArm::new(&self.gate, self.q, PERIOD_S).after(self.q_before);
        let events = &mut self.events;
        let cmd = self.task.step(
            self.now_ns,
            PERIOD_S,
            &self.tcp,
            &self.tcp,
            self.gripper,
            [0.0; 3],
            frame.as_ref(),
            Some(self.now_ns),
            300_000_000,
            &arm,
            &mut self.planner,
            &mut |e| events.push(e),
        );
        let Some(cmd) = cmd else {
            return false;
        };
        self.tcp = cmd.tcp;
        self.q_before = self.q;
        self.q = self.gate.ik_nearest(&cmd.tcp, &self.q).unwrap();
        match cmd.gripper {
            Some(GripperCmd::Close { .. }) => {
                self.gripper = GripperReading {
                    width_mm: 20.0,
                    object: true,
                }
            }
            Some(GripperCmd::Open) => {
                self.gripper = GripperReading {
                    width_mm: 85.0,
                    object: false,
                }
            }
            None => {}
        }
        true
    }

    /// A look at `obs` (three frames), then the primitive it starts, run until the task looks
    /// again.
    pub fn look_then_run(&mut self, obs: AnchorObservation) {
        for _ in 0..3 {
            self.tick(Some(obs));
        }
        let mut ticks = 0;
        while self.tick(None) {
            ticks += 1;
            assert!(
                ticks < 50_000,
                "the primitive never ended: {:?}",
                self.events
            );
        }
        assert!(
            !self
                .events
                .iter()
                .any(|e| matches!(e, TaskEvent::Failed(_))),
            "{:?}",
            self.events
        );
    }
}
