//! The UR5e servoJ model and the 2F-85.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_shared::kinematics::UR5E;
use agile_sim::arm::{ArmFault, ArmSim, ServoParams, HW_ACCEL_RAD_S2, TICK_S};
use agile_sim::gripper::{request_to_width, width_to_request, GripperError, GripperSim};

const H: f64 = std::f64::consts::FRAC_PI_2;
const HOME: [f64; 6] = [0.0, -H, H, -H, -H, 0.0];
const P: ServoParams = ServoParams {
    t_s: 0.02,
    lookahead_s: 0.1,
    gain: 300.0,
};

#[test]
fn servo_converges_to_a_held_target() {
    let mut arm = ArmSim::new(UR5E, HOME);
    let mut target = HOME;
    target[0] += 0.05;
    for _ in 0..100 {
        arm.servo_j(target, P).unwrap();
        arm.step(0.02);
    }
    let err = (arm.q()[0] - target[0]).abs();
    assert!(err < 1e-4, "error after 2 s: {err}");
    assert!(arm.qd()[0].abs() < 1e-3);
}

#[test]
fn servo_tracks_a_streamed_trajectory_within_speed_and_acceleration_limits() {
    let mut arm = ArmSim::new(UR5E, HOME);
    let (mut max_v, mut max_a, mut max_lag) = (0.0f64, 0.0f64, 0.0f64);
    let mut prev_v = 0.0;
    for k in 0..250 {
        let t = k as f64 * 0.02;
        let mut target = HOME;
        target[1] += 0.3 * (std::f64::consts::TAU * 0.5 * t).sin();
        arm.servo_j(target, P).unwrap();
        for _ in 0..10 {
            arm.step(TICK_S);
            let v = arm.qd()[1];
            max_v = max_v.max(v.abs());
            max_a = max_a.max(((v - prev_v) / TICK_S).abs());
            prev_v = v;
        }
        if k > 50 {
            max_lag = max_lag.max((arm.q()[1] - target[1]).abs());
        }
    }
    assert!(max_v <= UR5E.limits.max_speed_rad_s[1] + 1e-12);
    assert!(max_a <= HW_ACCEL_RAD_S2 + 1e-9, "{max_a}");
    // Peak target speed 0.94 rad/s; the lookahead filter lags by about its time constant.
    assert!(max_lag < 0.15, "lag {max_lag}");
    assert!(
        max_lag > 0.01,
        "a lookahead filter must lag a little, got {max_lag}"
    );
}

#[test]
fn a_target_too_far_for_the_period_is_a_protective_stop() {
    let mut arm = ArmSim::new(UR5E, HOME);
    let mut target = HOME;
    target[2] += 1.0; // 50 rad/s over 20 ms
    let err = arm.servo_j(target, P).unwrap_err();
    assert!(
        matches!(err, ArmFault::SpeedLimit { joint: 2, .. }),
        "{err}"
    );
    assert!(arm.fault().is_some());
    assert!(matches!(arm.servo_j(HOME, P), Err(ArmFault::Stopped(_))));
    arm.clear_fault();
    arm.servo_j(HOME, P).unwrap();
}

#[test]
fn targets_outside_limits_and_bad_parameters_are_refused() {
    let mut arm = ArmSim::new(UR5E, HOME);
    let mut far = HOME;
    far[2] = 3.5; // elbow limit ±π
    assert!(matches!(
        arm.servo_j(far, P),
        Err(ArmFault::PositionLimit { joint: 2, .. })
    ));
    arm.clear_fault();
    let bad = ServoParams {
        lookahead_s: 0.01,
        ..P
    };
    assert!(matches!(
        arm.servo_j(HOME, bad),
        Err(ArmFault::BadParam {
            param: "lookahead_time",
            ..
        })
    ));
    assert!(
        arm.fault().is_none(),
        "a refused parameter does not stop the arm"
    );
    let bad = ServoParams { gain: 5000.0, ..P };
    assert!(matches!(
        arm.servo_j(HOME, bad),
        Err(ArmFault::BadParam { param: "gain", .. })
    ));
    let mut nan = HOME;
    nan[4] = f64::NAN;
    assert_eq!(arm.servo_j(nan, P), Err(ArmFault::NonFinite));
}

#[test]
fn without_fresh_commands_the_arm_decelerates_to_rest() {
    let mut arm = ArmSim::new(UR5E, HOME);
    let mut target = HOME;
    for k in 0..25 {
        target[0] = HOME[0] + 0.012 * k as f64;
        arm.servo_j(target, P).unwrap();
        arm.step(0.02);
    }
    assert!(arm.qd()[0] > 0.1);
    arm.step(0.2);
    assert_eq!(arm.qd()[0], 0.0, "stopped within 0.2 s at 40 rad/s²");
}

#[test]
fn gripper_closes_on_an_object_and_reports_it() {
    let mut g = GripperSim::default();
    assert_eq!(g.width_mm(), 85.0);
    g.command(0.0, 100.0, 80.0).unwrap();
    for _ in 0..100 {
        g.step(0.01, Some(42.0));
    }
    assert!((g.width_mm() - 42.0).abs() < 1e-9);
    assert!(g.object_detected() && g.settled());
    assert_eq!(g.grip_force_n(), 80.0);
    g.command(85.0, 150.0, 20.0).unwrap();
    g.step(0.1, Some(42.0));
    assert!((g.width_mm() - 57.0).abs() < 1e-9, "opens at 150 mm/s");
    assert!(!g.object_detected());
    assert_eq!(g.grip_force_n(), 0.0);
}

#[test]
fn gripper_without_object_closes_fully_at_its_speed() {
    let mut g = GripperSim::default();
    g.command(0.0, 20.0, 20.0).unwrap();
    g.step(1.0, None);
    assert!((g.width_mm() - 65.0).abs() < 1e-9);
    g.step(10.0, None);
    assert_eq!(g.width_mm(), 0.0);
    assert!(!g.object_detected());
}

#[test]
fn gripper_ranges_are_enforced() {
    let mut g = GripperSim::default();
    for (w, v, f, what) in [
        (90.0, 100.0, 50.0, "width_mm"),
        (10.0, 200.0, 50.0, "speed_mm_s"),
        (10.0, 100.0, 10.0, "force_n"),
        (f64::NAN, 100.0, 50.0, "width_mm"),
    ] {
        let err = g.command(w, v, f).unwrap_err();
        let GripperError::OutOfRange { what: got, .. } = err;
        assert_eq!(got, what);
    }
    assert_eq!(width_to_request(85.0), 0);
    assert_eq!(width_to_request(0.0), 255);
    assert!((request_to_width(width_to_request(42.5)) - 42.5).abs() < 0.2);
}
