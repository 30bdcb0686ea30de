//! The C² spline kernel: continuity across knots and limits, numerically.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_edge::spline::{SplineSample, SplineStream};
use rand::{Rng, SeedableRng};

const T: f64 = 0.1; // 10 Hz waypoints
const V: [f64; 6] = [1.0; 6];
const A: [f64; 6] = [4.0; 6];

/// A stream fed random admissible waypoints at every knot, sampled every `dt`.
fn run(dt: f64, seconds: f64, seed: u64) -> Vec<SplineSample> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut s = SplineStream::new([0.0; 6], T);
    let mut out = Vec::new();
    let mut t = 0.0;
    let mut next_knot = 0.0;
    let mut prev = [0.0; 6];
    while t < seconds {
        if t >= next_knot - 1e-12 {
            // A random walk in velocity: keep the last step plus a bounded change, decelerating
            // where the speed limit would be crossed.
            let last = s.last_waypoint();
            let dd = 0.9 * A[0] * T * T;
            let p: [f64; 6] = std::array::from_fn(|j| {
                let d = last[j] - prev[j];
                let step = d + rng.gen_range(-dd..dd);
                if step.abs() <= V[j] * T {
                    last[j] + step
                } else {
                    last[j] + d - d.signum() * dd
                }
            });
            assert!(s.admissible(&p, &V, &A));
            s.set_next(p);
            prev = last;
            next_knot += T;
        }
        out.push(s.advance(dt));
        t += dt;
    }
    out
}

#[test]
fn position_velocity_and_acceleration_are_continuous_across_knots() {
    let dt = 1e-4;
    let samples = run(dt, 3.0, 1);
    let (mut max_dq, mut max_dqd, mut max_dqdd) = (0.0f64, 0.0f64, 0.0f64);
    for w in samples.windows(2) {
        for j in 0..6 {
            max_dq = max_dq.max((w[1].q_rad[j] - w[0].q_rad[j]).abs());
            max_dqd = max_dqd.max((w[1].qd_rad_s[j] - w[0].qd_rad_s[j]).abs());
            max_dqdd = max_dqdd.max((w[1].qdd_rad_s2[j] - w[0].qdd_rad_s2[j]).abs());
        }
    }
    // Steps over dt are bounded by the next derivative's limit times dt: no jumps at knots.
    assert!(max_dq <= V[0] * dt * 1.0001, "position jump {max_dq}");
    assert!(max_dqd <= A[0] * dt * 1.0001, "velocity jump {max_dqd}");
    // Jerk is piecewise constant, |jerk| = |Δ³p|/T³ ≤ 2·A/T (two admissible second differences),
    // so acceleration changes by O(dt) and never jumps.
    assert!(
        max_dqdd <= 2.0 * A[0] / T * dt * 1.0001,
        "acceleration jump {max_dqdd}"
    );
}

#[test]
fn velocity_and_derivatives_agree_numerically() {
    let dt = 1e-4;
    let s = run(dt, 1.0, 2);
    for w in s.windows(3).step_by(97) {
        for j in 0..6 {
            let v_fd = (w[2].q_rad[j] - w[0].q_rad[j]) / (2.0 * dt);
            let a_fd = (w[2].qd_rad_s[j] - w[0].qd_rad_s[j]) / (2.0 * dt);
            assert!(
                (v_fd - w[1].qd_rad_s[j]).abs() < 1e-6,
                "velocity {v_fd} vs {}",
                w[1].qd_rad_s[j]
            );
            assert!(
                (a_fd - w[1].qdd_rad_s2[j]).abs() < 1e-3,
                "accel {a_fd} vs {}",
                w[1].qdd_rad_s2[j]
            );
        }
    }
}

#[test]
fn admissible_waypoints_keep_speed_and_acceleration_within_limits() {
    for seed in 0..5 {
        for smp in run(1e-3, 5.0, seed) {
            for j in 0..6 {
                assert!(
                    smp.qd_rad_s[j].abs() <= V[j] + 1e-9,
                    "speed {}",
                    smp.qd_rad_s[j]
                );
                assert!(
                    smp.qdd_rad_s2[j].abs() <= A[j] + 1e-9,
                    "accel {}",
                    smp.qdd_rad_s2[j]
                );
            }
        }
    }
}

#[test]
fn without_new_waypoints_the_curve_comes_to_rest_on_the_last_one() {
    let mut s = SplineStream::new([0.0; 6], T);
    s.set_next([0.05; 6]);
    let mut last = s.advance(0.01);
    for _ in 0..60 {
        last = s.advance(0.01);
    }
    for j in 0..6 {
        assert!((last.q_rad[j] - 0.05).abs() < 1e-12);
        assert!(last.qd_rad_s[j].abs() < 1e-12 && last.qdd_rad_s2[j].abs() < 1e-12);
    }
    assert!(
        !s.admissible(&[1.0; 6], &V, &A),
        "a 0.95 rad step in one 0.1 s segment is refused"
    );
}
