//! Trapezoidal velocity profile.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_edge::primitives::{ProfileError, Trapezoid};

#[test]
fn long_moves_cruise_at_the_speed_limit() {
    let p = Trapezoid::new(0.30, 0.25, 1.0).unwrap();
    // 0.25 s to reach 0.25 m/s over 0.03125 m each way; 0.2375 m of cruise takes 0.95 s.
    assert!((p.duration_s() - 1.45).abs() < 1e-12);
    assert_eq!(p.peak_speed(), 0.25);
    assert!((p.at(p.duration_s()).0 - 0.30).abs() < 1e-12);
    assert_eq!(p.at(0.7).1, 0.25);
}

#[test]
fn short_moves_are_triangular_and_negative_moves_mirror() {
    let p = Trapezoid::new(-0.01, 0.25, 1.0).unwrap();
    assert!((p.peak_speed() - 0.1).abs() < 1e-12);
    assert!((p.duration_s() - 0.2).abs() < 1e-12);
    let (s, v, a) = p.at(0.05);
    assert!(s < 0.0 && v < 0.0 && a < 0.0);
    assert!((p.at(1.0).0 + 0.01).abs() < 1e-12);
}

#[test]
fn position_and_velocity_are_continuous_and_within_limits() {
    let p = Trapezoid::new(0.2, 0.3, 0.8).unwrap();
    let dt = 1e-4;
    let mut prev = p.at(0.0);
    let mut t = dt;
    while t <= p.duration_s() + 0.01 {
        let cur = p.at(t);
        assert!((cur.0 - prev.0).abs() <= 0.3 * dt + 1e-12);
        assert!((cur.1 - prev.1).abs() <= 0.8 * dt + 1e-12);
        assert!(cur.1.abs() <= 0.3 + 1e-12 && cur.2.abs() <= 0.8);
        prev = cur;
        t += dt;
    }
}

#[test]
fn bad_limits_are_errors() {
    assert!(matches!(
        Trapezoid::new(0.1, 0.0, 1.0),
        Err(ProfileError::BadLimits { .. })
    ));
    assert!(matches!(
        Trapezoid::new(f64::NAN, 0.1, 1.0),
        Err(ProfileError::BadLimits { .. })
    ));
}
