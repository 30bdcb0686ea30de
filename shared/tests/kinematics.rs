//! UR5e kinematics: documented FK values, FK∘IK round trips, Jacobian vs finite differences,
//! singularities and unreachable poses.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_shared::kinematics::{IkError, Joints, Singularity, SingularityMargins, UR5E};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use std::f64::consts::{FRAC_PI_2, PI};

fn assert_vec_close(a: Vector3<f64>, b: Vector3<f64>, tol: f64) {
    assert!((a - b).norm() < tol, "{a:?} != {b:?}");
}

#[test]
fn fk_at_zero_pose_stretches_along_minus_x() {
    // Derived by hand from the DH table: x = a2 + a3, y = −(d4 + d6), z = d1 − d5; flange z = −y0.
    let t = UR5E.fk(&[0.0; 6]);
    assert_vec_close(
        t.translation.vector,
        Vector3::new(-0.8172, -0.2329, 0.0628),
        1e-12,
    );
    assert_vec_close(t.rotation * Vector3::z(), -Vector3::y(), 1e-12);
}

#[test]
fn fk_upright_pose_points_flange_at_minus_y() {
    // q = [0, −90°, 0, −90°, 0, 0]: arm straight up, z = d1 + |a2| + |a3| + d5.
    let t = UR5E.fk(&[0.0, -FRAC_PI_2, 0.0, -FRAC_PI_2, 0.0, 0.0]);
    assert_vec_close(
        t.translation.vector,
        Vector3::new(0.0, -0.2329, 1.0794),
        1e-12,
    );
    assert_vec_close(t.rotation * Vector3::z(), -Vector3::y(), 1e-12);
    assert_vec_close(t.rotation * Vector3::x(), -Vector3::x(), 1e-12);
}

#[test]
fn fk_tool_down_pose_points_flange_at_table() {
    // q = [0, −90°, 90°, −90°, −90°, 0]: forearm horizontal, tool pointing down.
    let t = UR5E.fk(&[0.0, -FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, -FRAC_PI_2, 0.0]);
    assert_vec_close(
        t.translation.vector,
        Vector3::new(-0.4919, -0.1333, 0.4879),
        1e-12,
    );
    assert_vec_close(t.rotation * Vector3::z(), -Vector3::z(), 1e-12);
    assert_vec_close(t.rotation * Vector3::x(), Vector3::y(), 1e-12);
}

/// The isometry FK returns carries the same axes as the DH matrix product.
fn assert_rotation_matches_the_matrix(q: &Joints) {
    let m = UR5E.fk_matrix(q);
    let r = UR5E.fk(q).rotation.to_rotation_matrix();
    for c in 0..3 {
        let from_matrix = Vector3::new(m[(0, c)], m[(1, c)], m[(2, c)]);
        assert_vec_close(r.matrix().column(c).into_owned(), from_matrix, 1e-12);
    }
}

#[test]
fn fk_rotation_is_exact_for_a_tool_turned_half_a_turn() {
    // A configuration met in a closed-loop episode: tool straight down, wrist 2 at exactly −π/2,
    // the flange rotation half a turn from the identity. The isometry must carry the same axes
    // as the DH matrix product (an iterative matrix-to-rotation projection did not).
    let q = [
        2.771904340979378,
        -1.4907317094220467,
        2.0982660250051124,
        -2.1783306423779623,
        -FRAC_PI_2,
        -4.380808569399337,
    ];
    assert_rotation_matches_the_matrix(&q);
    // Its tool axis points down.
    assert!((UR5E.fk(&q).rotation * Vector3::z()).z < -0.999);
}

#[test]
fn fk_rotation_matches_the_matrix_for_random_joints() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    for _ in 0..2000 {
        assert_rotation_matches_the_matrix(&random_q(&mut rng));
    }
}

fn random_q(rng: &mut impl Rng) -> Joints {
    // ±π covers every distinct configuration; the ±2π joint range only adds 2π-equivalents.
    let mut q = [0.0; 6];
    for v in q.iter_mut() {
        *v = rng.gen_range(-PI..PI);
    }
    q
}

fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    let dp = (a.translation.vector - b.translation.vector).norm();
    let dr = a.rotation.angle_to(&b.rotation);
    (dp, dr)
}

#[test]
fn ik_round_trips_ten_thousand_random_poses_to_1e9() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut checked = 0usize;
    let mut worst = (0.0f64, 0.0f64);
    let mut found_original = 0usize;
    while checked < 10_000 {
        let q = random_q(&mut rng);
        let (s3, s5, sh) = UR5E.singularity_factors(&q);
        // Exactly singular poses have a continuum of solutions; the round trip below still holds,
        // but "the original is among the solutions" does not, so keep them out of this test.
        if s3.abs() < 1e-3 || s5.abs() < 1e-3 || sh.abs() < 1e-3 {
            continue;
        }
        let pose = UR5E.fk(&q);
        let sols = UR5E.ik_all(&pose, 0.0).expect("pose from FK is reachable");
        assert!(!sols.is_empty() && sols.len() <= 8);
        for s in sols.iter() {
            let (dp, dr) = pose_error(&UR5E.fk(s), &pose);
            worst.0 = worst.0.max(dp);
            worst.1 = worst.1.max(dr);
        }
        if sols.iter().any(|s| {
            s.iter()
                .zip(&q)
                .all(|(a, b)| (a - b).sin().abs() < 1e-6 && (a - b).cos() > 0.0)
        }) {
            found_original += 1;
        }
        checked += 1;
    }
    assert!(worst.0 < 1e-9, "worst position error {} m", worst.0);
    assert!(worst.1 < 1e-9, "worst orientation error {} rad", worst.1);
    assert_eq!(
        found_original, checked,
        "IK must contain the configuration FK started from"
    );
}

#[test]
fn ik_finds_eight_solutions_for_a_generic_pose() {
    let q = [0.3, -1.2, 1.4, -1.7, -1.4, 0.5];
    let sols = UR5E.ik_all(&UR5E.fk(&q), 0.0).unwrap();
    assert_eq!(sols.len(), 8);
    let sols = sols.as_slice();
    // All distinct.
    for i in 0..8 {
        for j in (i + 1)..8 {
            let d: f64 = sols[i]
                .iter()
                .zip(&sols[j])
                .map(|(a, b)| (a - b).abs())
                .sum();
            assert!(d > 1e-6, "solutions {i} and {j} coincide");
        }
    }
}

#[test]
fn ik_nearest_returns_the_seed_branch() {
    let q = [0.3, -1.2, 1.4, -1.7, -1.4, 0.5];
    let seed = [0.31, -1.19, 1.38, -1.72, -1.41, 0.49];
    let got = UR5E.ik_nearest(&UR5E.fk(&q), &seed).unwrap();
    for (a, b) in got.iter().zip(&q) {
        assert!((a - b).abs() < 1e-9);
    }
}

#[test]
fn ik_nearest_unwraps_wrist_to_seed_side_of_two_pi() {
    // Wrist 3 at 5.9 rad is inside the ±2π range; IK's raw answer is 5.9 − 2π.
    let q = [0.3, -1.2, 1.4, -1.7, -1.4, 5.9];
    let got = UR5E.ik_nearest(&UR5E.fk(&q), &q).unwrap();
    assert!((got[5] - 5.9).abs() < 1e-9, "got {}", got[5]);
}

#[test]
fn ik_respects_elbow_limit() {
    // Elbow at 2.0 rad is legal, and the solution with elbow −2.0 exists as another branch; a
    // target reachable only with |elbow| > π does not exist for the UR5e, so check the filter by
    // narrowing the limits.
    let mut arm = UR5E;
    arm.limits.max_rad[2] = 0.0;
    arm.limits.min_rad[2] = -0.0;
    let q = [0.3, -1.2, 1.4, -1.7, -1.4, 0.5];
    let err = arm.ik_nearest(&arm.fk(&q), &q).unwrap_err();
    assert!(
        matches!(err, IkError::OutsideJointLimits { count: 8 }),
        "{err}"
    );
}

#[test]
fn ik_of_unreachable_pose_is_an_error_not_nan() {
    let far = Isometry3::from_parts(Translation3::new(2.0, 0.0, 0.3), UnitQuaternion::identity());
    let err = UR5E.ik_all(&far, 0.0).unwrap_err();
    assert!(matches!(err, IkError::Unreachable { .. }), "{err}");
    let inside =
        Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.5), UnitQuaternion::identity());
    assert!(matches!(
        UR5E.ik_all(&inside, 0.0),
        Err(IkError::Unreachable { .. })
    ));
    let nan = Isometry3::from_parts(
        Translation3::new(f64::NAN, 0.0, 0.3),
        UnitQuaternion::identity(),
    );
    assert_eq!(UR5E.ik_all(&nan, 0.0).unwrap_err(), IkError::NonFinite);
}

#[test]
fn jacobian_matches_finite_differences() {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    for _ in 0..200 {
        let q = random_q(&mut rng);
        let j = UR5E.jacobian(&q);
        let h = 1e-6;
        for i in 0..6 {
            let mut qp = q;
            let mut qm = q;
            qp[i] += h;
            qm[i] -= h;
            let (tp, tm) = (UR5E.fk(&qp), UR5E.fk(&qm));
            let v = (tp.translation.vector - tm.translation.vector) / (2.0 * h);
            let dr = tp.rotation * tm.rotation.inverse();
            let w = dr.scaled_axis() / (2.0 * h);
            for r in 0..3 {
                assert!((j[(r, i)] - v[r]).abs() < 1e-7, "linear J[{r},{i}]");
                assert!((j[(r + 3, i)] - w[r]).abs() < 1e-7, "angular J[{r},{i}]");
            }
        }
    }
}

#[test]
fn manipulability_is_product_of_named_singularity_factors() {
    // |det J| = |a2 a3 sin θ3 sin θ5 (a2 c2 + a3 c23 + d5 s234)| for the UR family.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    for _ in 0..500 {
        let q = random_q(&mut rng);
        let (s3, s5, sh) = UR5E.singularity_factors(&q);
        let expect = (UR5E.a[1] * UR5E.a[2] * s3 * s5 * sh).abs();
        let got = UR5E.manipulability(&q);
        assert!((got - expect).abs() < 1e-12, "{got} vs {expect}");
    }
}

#[test]
fn singularities_are_named() {
    let m = SingularityMargins::default();
    let good = [0.3, -1.2, 1.4, -1.7, -1.4, 0.5];
    assert!(UR5E.singularities(&good, &m).is_empty());
    let mut wrist = good;
    wrist[4] = 0.01;
    assert_eq!(UR5E.singularities(&wrist, &m), vec![Singularity::Wrist]);
    let mut elbow = good;
    elbow[2] = 0.02;
    assert_eq!(UR5E.singularities(&elbow, &m), vec![Singularity::Elbow]);
    // Upright arm: wrist directly above the base, shoulder distance = 0 (d5·sin(−π) ≈ 0).
    let up = [0.0, -FRAC_PI_2, 0.0, -FRAC_PI_2, 1.0, 0.0];
    let s = UR5E.singularities(&up, &m);
    assert!(
        s.contains(&Singularity::Shoulder) && s.contains(&Singularity::Elbow),
        "{s:?}"
    );
    assert!(UR5E.manipulability(&up) < 1e-12);
}
