//! A task's look at a back-up part, shared by the reach tests and the reach-cost benchmark.

use agile_edge::agent::perception_stream::Observation;
use agile_edge::agent::plan::InlinePlanner;
use agile_edge::agent::{Task, TaskEvent};
use agile_edge::anchoring::AnchorObservation;
use agile_edge::primitives::{ArmModel, GripperReading};
use agile_shared::Face;
use nalgebra::{Isometry3, Point3, Vector3};

/// A 100 mm long, 10 mm thick part seen back up with its centroid at (`x`, 0), the rim on the
/// side toward the base and the pivot on the far side.
pub fn back_up_at(x: f64) -> AnchorObservation {
    back_up_at_xy(x, 0.0)
}

/// [`back_up_at`] with the centroid at (`x`, `y`).
pub fn back_up_at_xy(x: f64, y: f64) -> AnchorObservation {
    AnchorObservation {
        class: Face::Back,
        anchor: Point3::new(x - 0.05, y, 0.01),
        centroid: Point3::new(x, y, 0.01),
        yaw_rad: 0.0,
        elongation: 2.0,
        tangent: Some(Vector3::y()),
        normal: Vector3::z(),
        pivot: Some(Point3::new(x + 0.05, y, 0.0)),
        grip_mid: None,
    }
}

/// The same part seen front up, its centroid (the anchor) at (`x`, `y`).
pub fn front_up_at(x: f64, y: f64) -> AnchorObservation {
    AnchorObservation {
        class: Face::Front,
        anchor: Point3::new(x, y, 0.01),
        tangent: None,
        pivot: None,
        ..back_up_at_xy(x, y)
    }
}

/// The task's `i`-th control tick of a look from the TCP `tcp` with open fingers: a fresh frame
/// (captured at `i` × 100 ms, seen 5 ms later) showing `obs`. The third such tick decides.
pub fn look_tick(
    task: &mut Task,
    i: u64,
    obs: AnchorObservation,
    tcp: &Isometry3<f64>,
    period_s: f64,
    arm: &dyn ArmModel,
    emit: &mut impl FnMut(TaskEvent),
) {
    let o = Observation {
        seq: i,
        capture_ns: i * 100_000_000,
        anchor: Some(obs),
    };
    let open = GripperReading {
        width_mm: 85.0,
        object: false,
    };
    task.step(
        o.capture_ns + 5_000_000,
        period_s,
        tcp,
        tcp,
        open,
        [0.0; 3],
        Some(&o),
        Some(o.capture_ns),
        300_000_000,
        arm,
        // Plans in this tick: the third look starts the primitive at once.
        &mut InlinePlanner::default(),
        emit,
    );
}
