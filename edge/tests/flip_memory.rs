//! A task remembers that a flip let the part fall back across the relocation that follows it,
//! so the next flip lets go past vertical (did-080 in the closed loop: its second flip, planned
//! after a relocation, let go short of vertical again and fell back again).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_edge::agent::gated_arm::GatedArm;
use agile_edge::agent::perception_stream::Observation;
use agile_edge::agent::plan::{InlinePlanner, Job, PlanReply, Planner};
use agile_edge::agent::{Task, TaskEvent};
use agile_edge::anchoring::AnchorObservation;
use agile_edge::primitives::{ArmModel, GripperCmd, GripperReading};
use agile_edge::servo::SafetyGate;
use agile_shared::config::{EdgeConfig, SafetyConfig};
use agile_shared::kinematics::{Joints, UR5E};
use agile_shared::tool::TCP_OFFSET_M;
use nalgebra::Isometry3;

#[allow(dead_code)] // this file uses the look fixture, not the look ticks
mod common {
    pub mod look;
}
use common::look::back_up_at;

const PERIOD_S: f64 = 0.02;
const PERIOD_NS: u64 = 20_000_000;

/// The in-cycle planner, noting what each choice was told about the flip before it.
#[derive(Default)]
struct Noting {
    inner: InlinePlanner,
    after_flip: Vec<bool>,
}

impl Planner for Noting {
    fn submit(&mut self, job: Job, arm: &dyn ArmModel) -> u64 {
        if let Job::Choose(r) = &job {
            self.after_flip.push(r.after_flip);
        }
        self.inner.submit(job, arm)
    }
    fn poll(&mut self) -> Option<PlanReply> {
        self.inner.poll()
    }
}

/// A cell without a world: the arm goes where it is commanded (joints by the gate's IK), the
/// fingers close on a part and open fully when asked, and perception is always fresh.
struct Cell {
    gate: SafetyGate,
    task: Task,
    planner: Noting,
    now_ns: u64,
    tcp: Isometry3<f64>,
    q: Joints,
    q_before: Joints,
    gripper: GripperReading,
    events: Vec<TaskEvent>,
}

impl Cell {
    fn new() -> Self {
        let cfg = EdgeConfig::default();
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
    fn tick(&mut self, obs: Option<AnchorObservation>) -> bool {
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
    fn look_then_run(&mut self, obs: AnchorObservation) {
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

#[test]
fn a_flip_that_let_the_part_fall_back_is_remembered_across_the_relocation_after_it() {
    let mut cell = Cell::new();
    // Back up in reach: flipped where it lies.
    cell.look_then_run(back_up_at(0.42));
    assert!(cell.events.contains(&TaskEvent::Phase {
        primitive: "pivot_flip",
        phase: "clear",
    }));
    // Still back up, now too far out to flip: moved toward the base first.
    cell.look_then_run(back_up_at(0.62));
    assert!(
        cell.events
            .iter()
            .any(|e| matches!(e, TaskEvent::Relocating { .. })),
        "{:?}",
        cell.events
    );
    assert!(cell.events.contains(&TaskEvent::Phase {
        primitive: "pick_place",
        phase: "retreat",
    }));
    // Still back up after the move: the flip that follows lets go past vertical.
    for _ in 0..3 {
        cell.tick(Some(back_up_at(0.50)));
    }
    assert_eq!(cell.planner.after_flip, [false, true, true]);
}
