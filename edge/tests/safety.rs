//! The safety gate names each violation.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_edge::servo::{Fault, SafetyGate};
use agile_shared::config::SafetyConfig;
use agile_shared::kinematics::UR5E;
use nalgebra::{Isometry3, Translation3, Vector3};
use std::f64::consts::{FRAC_PI_2, PI};

/// Tool pointing down above the table in front of the robot (+x: base turned by π, since the
/// DH arm stretches along −x at q = 0).
const Q0: [f64; 6] = [PI, -1.2, 1.6, -1.97, -FRAC_PI_2, 0.0];

fn gate() -> SafetyGate {
    SafetyGate::new(UR5E, 0.174, SafetyConfig::default())
}

fn shifted(g: &SafetyGate, d: Vector3<f64>) -> Isometry3<f64> {
    Translation3::from(d) * g.tcp(&Q0)
}

#[test]
fn a_small_step_passes_and_returns_nearby_joints() {
    let g = gate();
    let tcp0 = g.tcp(&Q0);
    assert!(
        tcp0.translation.z > 0.0 && tcp0.translation.z < 0.6,
        "{:?}",
        tcp0.translation
    );
    let q = g
        .check(&shifted(&g, Vector3::new(0.002, 0.0, 0.0)), &Q0, 0.02)
        .unwrap();
    let moved: f64 = q.iter().zip(&Q0).map(|(a, b)| (a - b).abs()).sum();
    assert!(moved < 0.05, "{q:?}");
    let back = g.tcp(&q);
    assert!(
        (back.translation.vector
            - shifted(&g, Vector3::new(0.002, 0.0, 0.0))
                .translation
                .vector)
            .norm()
            < 1e-9
    );
}

#[test]
fn each_violation_is_a_named_fault() {
    let g = gate();
    let e = g
        .check(&shifted(&g, Vector3::new(0.0, 0.0, -1.0)), &Q0, 0.02)
        .unwrap_err();
    assert!(matches!(e, Fault::Workspace { axis: "z", .. }), "{e}");
    let e = g
        .check(&shifted(&g, Vector3::new(0.05, 0.0, 0.0)), &Q0, 0.02)
        .unwrap_err();
    assert!(
        matches!(e, Fault::JointSpeed { .. } | Fault::TcpSpeed { .. }),
        "{e}"
    );
    assert_eq!(
        Fault::TcpSpeed {
            speed: 1.0,
            limit: 0.5
        }
        .code(),
        "tcp_speed"
    );
    // Far outside the reach but inside a widened box: IK failure.
    let cfg = SafetyConfig {
        workspace_max_m: [5.0, 5.0, 5.0],
        ..Default::default()
    };
    let wide = SafetyGate::new(UR5E, 0.174, cfg);
    let far = Translation3::new(2.0, 0.0, 0.3) * Isometry3::identity();
    let e = wide
        .check(&(far * wide.tcp(&Q0).rotation), &Q0, 10.0)
        .unwrap_err();
    assert_eq!(e.code(), "ik_failure", "{e}");
}

#[test]
fn a_target_at_the_wrist_singularity_is_refused() {
    let g = gate();
    let mut qs = Q0;
    qs[4] = 0.02; // axes 4 and 6 nearly aligned
    let target = g.tcp(&qs);
    let e = g.check(&target, &qs, 1.0).unwrap_err();
    assert!(
        matches!(
            e,
            Fault::Singularity {
                kind: Some(agile_shared::kinematics::Singularity::Wrist),
                ..
            }
        ),
        "{e}"
    );
}
