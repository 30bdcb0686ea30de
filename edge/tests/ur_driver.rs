//! The UR driver (RTDE client, control program, I/O thread) against the simulated controller
//! on loopback, and against scripted controllers that misbehave.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use agile_edge::drivers::ur::rtde_client::RtdeClient;
use agile_edge::drivers::ur::{UrArm, UrSettings};
use agile_edge::drivers::{Arm, Lifecycle, ServoSettings};
use agile_shared::rtde::{split, Reply, Request, RuntimeState, Value};
use agile_sim::controller::core::Identity;
use agile_sim::controller::{catalog_world, ControllerHandle, Fault, Ports};
use std::io::{Read, Write};
use std::net::TcpListener;
use std::time::{Duration, Instant};

const HOME: [f64; 6] = [2.802, -1.844, 1.839, -1.566, -1.571, -1.911];
const PERIOD_S: f64 = 0.02;
const SERVO: ServoSettings = ServoSettings {
    t_s: PERIOD_S,
    lookahead_s: 0.1,
    gain: 300.0,
};

fn controller() -> ControllerHandle {
    let world = catalog_world(HOME, 1).unwrap();
    let identity = Identity {
        unlock_delay_s: 0.0,
        ..Identity::default()
    };
    ControllerHandle::spawn(world, identity, Ports::ephemeral_loopback()).unwrap()
}

fn settings(c: &ControllerHandle) -> UrSettings {
    let p = c.ports();
    UrSettings {
        rtde_port: p.rtde.port(),
        script_port: p.script.port(),
        dashboard_port: p.dashboard.port(),
        // Ten tests start at once on two cores: room for the start-up handshake.
        timeout_s: 5.0,
        ..UrSettings::new("127.0.0.1", PERIOD_S)
    }
}

fn started(c: &ControllerHandle) -> UrArm {
    let mut arm = UrArm::new(settings(c));
    if let Err(e) = arm.connect().and_then(|()| arm.start()) {
        panic!("bring-up: {e}");
    }
    arm
}

/// Runs `cycles` control periods on absolute deadlines, commanding `target(i)`; returns the
/// first error `read` gave, with its cycle.
fn run(
    arm: &mut UrArm,
    cycles: usize,
    target: impl Fn(usize) -> [f64; 6],
) -> Option<(usize, String)> {
    let t0 = Instant::now();
    for i in 0..cycles {
        let due = t0 + Duration::from_secs_f64(PERIOD_S * i as f64);
        std::thread::sleep(due.saturating_duration_since(Instant::now()));
        if let Err(e) = arm.read() {
            return Some((i, e.to_string()));
        }
        if let Err(e) = arm.servo_j(&target(i), &SERVO) {
            return Some((i, e.to_string()));
        }
    }
    None
}

fn wait_for(what: &str, timeout_s: f64, mut ok: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !ok() {
        assert!(
            t0.elapsed().as_secs_f64() < timeout_s,
            "{what} within {timeout_s} s"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

#[test]
fn the_handshake_asks_the_controller_and_a_not_found_field_is_named() {
    let c = controller();
    let p = c.ports();
    let mut rtde = RtdeClient::connect("127.0.0.1", p.rtde.port(), Duration::from_secs(1)).unwrap();
    let v = rtde.handshake(Duration::from_secs(1)).unwrap();
    assert_eq!((v.major, v.minor), (5, 11));
    assert_eq!(v.rate_hz().unwrap(), 500.0);
    let err = rtde
        .setup_outputs(&["timestamp", "actual_qq"], 500.0, Duration::from_secs(1))
        .unwrap_err();
    assert!(err.to_string().contains("`actual_qq`"), "{err}");
}

#[test]
fn the_state_stream_runs_at_500_hz_and_at_a_divisor_of_it() {
    let c = controller();
    let p = c.ports();
    for (hz, step_s) in [(500.0, 0.002), (125.0, 0.008)] {
        let mut rtde =
            RtdeClient::connect("127.0.0.1", p.rtde.port(), Duration::from_secs(1)).unwrap();
        rtde.handshake(Duration::from_secs(1)).unwrap();
        let recipe = rtde
            .setup_outputs(&["timestamp", "actual_q"], hz, Duration::from_secs(1))
            .unwrap();
        rtde.start(Duration::from_secs(1)).unwrap();
        let mut stamps = Vec::new();
        let mut values = Vec::new();
        let t0 = Instant::now();
        while stamps.len() < 100 {
            let r = rtde
                .recv_reply(Instant::now() + Duration::from_secs(1), "state")
                .unwrap();
            if let Reply::Data { payload, .. } = r {
                recipe.unpack_into(&payload, &mut values).unwrap();
                stamps.push(values[0].as_f64().unwrap());
                assert_eq!(values[1], Value::Vector6d(HOME));
            }
        }
        let wall_s = t0.elapsed().as_secs_f64();
        for w in stamps.windows(2) {
            assert!(
                ((w[1] - w[0]) - step_s).abs() < 1e-9,
                "{hz} Hz: controller timestamps step {step_s} s, got {}",
                w[1] - w[0]
            );
        }
        // 99 steps of the controller's clock; the wall clock agrees within a loaded machine's
        // slack (a lower bound cannot flake: packages cannot come faster than the clock).
        assert!(
            wall_s > 98.0 * step_s,
            "{hz} Hz: {wall_s} s for 100 packages"
        );
        rtde.pause(Duration::from_secs(1)).unwrap();
    }
}

#[test]
fn servo_j_streamed_at_50_hz_tracks_a_joint_ramp_and_stop_leaves_the_arm_at_rest() {
    let c = controller();
    let mut arm = started(&c);
    let (name, min_hz) = c
        .with_core(|k| {
            k.program
                .as_ref()
                .map(|p| (p.name.clone(), p.watchdog.map(|w| w.min_hz)))
        })
        .expect("a program runs");
    assert_eq!(name, "agile_servo");
    let min_hz = min_hz.expect("the program sets a watchdog");
    assert!(
        (min_hz - 1.0 / (3.0 * PERIOD_S)).abs() < 1e-3,
        "{min_hz} Hz"
    );
    // 0.1 rad/s on joint 0 for 1.5 s, then hold 0.5 s.
    let target = |i: usize| {
        let mut q = HOME;
        q[0] += 0.1 * (i.min(75) as f64 * PERIOD_S);
        q
    };
    assert_eq!(run(&mut arm, 100, target), None);
    let q = arm.read().unwrap().q;
    assert!(
        (q[0] - target(99)[0]).abs() < 2e-3,
        "joint 0 at {}, target {}",
        q[0],
        target(99)[0]
    );
    let sample = arm.last_sample().unwrap();
    assert!(
        sample.controller_time_s > 1.9,
        "controller clock beside ours"
    );
    arm.stop().unwrap();
    wait_for("the program to end", 2.0, || {
        c.with_core(|k| k.runtime == RuntimeState::Stopped)
    });
    std::thread::sleep(Duration::from_millis(300));
    let qd = c.with_core(|k| k.world.qd());
    assert!(
        qd.iter().all(|v| v.abs() < 1e-6),
        "at rest after stop: {qd:?}"
    );
}

#[test]
fn a_stream_that_stops_trips_the_watchdog_within_three_periods_and_read_names_it() {
    let c = controller();
    let mut arm = started(&c);
    assert_eq!(run(&mut arm, 10, |_| HOME), None);
    // The control loop dies: no more commands.
    std::thread::sleep(Duration::from_millis(200));
    let stop = c.with_core(|k| {
        assert_eq!(
            k.runtime,
            RuntimeState::Stopped,
            "the watchdog stopped the program"
        );
        k.texts_from(0)
            .iter()
            .find(|t| t.message.contains("watchdog"))
            .map(|t| t.message.clone())
    });
    let stop = stop.expect("the controller says why");
    let ms: f64 = stop
        .split("not updated for ")
        .nth(1)
        .and_then(|r| r.split(" ms").next())
        .and_then(|n| n.parse().ok())
        .unwrap();
    assert!(
        ms <= 3.0 * PERIOD_S * 1e3 + 2.0,
        "stopped after {ms} ms: {stop}"
    );
    let err = arm.read().unwrap_err().to_string();
    assert!(err.contains("STOPPED") && err.contains("watchdog"), "{err}");
    // Reported once; servo_j stays refused until the program is restarted.
    assert!(arm.read().is_ok());
    assert!(arm.servo_j(&HOME, &SERVO).is_err());
    // The agent's reset rearms the arm: the program is sent again.
    arm.rearm().unwrap();
    wait_for("the restarted program", 2.0, || {
        arm.read().is_ok() && arm.servo_j(&HOME, &SERVO).is_ok()
    });
    arm.stop().unwrap();
}

#[test]
fn a_protective_stop_and_an_e_stop_are_named_faults_cleared_only_by_the_operator() {
    let c = controller();
    let mut arm = started(&c);
    assert_eq!(run(&mut arm, 5, |_| HOME), None);
    c.inject(Fault::ProtectiveStop);
    let (_, err) = run(&mut arm, 10, |_| HOME).expect("a fault");
    assert!(err.contains("PROTECTIVE_STOP"), "{err}");
    assert!(arm.servo_j(&HOME, &SERVO).is_err(), "refused while stopped");
    // The operator unlocks it on the dashboard; the driver restarts its program on request.
    let p = c.ports();
    let mut dash = agile_edge::drivers::ur::dashboard::Dashboard::connect(
        "127.0.0.1",
        p.dashboard.port(),
        Duration::from_secs(1),
    )
    .unwrap();
    assert_eq!(
        dash.command("unlock protective stop").unwrap(),
        "Protective stop releasing"
    );
    assert_eq!(
        dash.command("safetystatus").unwrap(),
        "Safetystatus: NORMAL"
    );
    arm.restart_program();
    wait_for("the restarted program", 2.0, || {
        arm.read().is_ok() && arm.servo_j(&HOME, &SERVO).is_ok()
    });
    assert_eq!(run(&mut arm, 5, |_| HOME), None);

    c.inject(Fault::EmergencyStop);
    let (_, err) = run(&mut arm, 10, |_| HOME).expect("a fault");
    assert!(err.contains("ROBOT_EMERGENCY_STOP"), "{err}");
    arm.stop().unwrap();
}

#[test]
fn a_dropped_link_is_noticed_within_two_periods_and_the_stream_comes_back() {
    let c = controller();
    let mut arm = started(&c);
    assert_eq!(run(&mut arm, 5, |_| HOME), None);
    c.inject(Fault::DropConnections { refuse_s: 0.3 });
    let t0 = Instant::now();
    let (_, err) = run(&mut arm, 50, |_| HOME).expect("the loss is seen");
    let seen_s = t0.elapsed().as_secs_f64();
    assert!(err.contains("link lost"), "{err}");
    // Two periods plus one cycle of ours; generous for a loaded machine.
    assert!(seen_s < 0.2, "seen after {seen_s} s");
    wait_for("the stream back", 5.0, || {
        arm.link_up() && arm.reconnects() == 1
    });
    // The controller's watchdog stopped the program while the link was down: reported once.
    wait_for("the stopped program reported", 1.0, || {
        arm.read()
            .err()
            .is_some_and(|e| e.to_string().contains("STOPPED"))
    });
    assert!(arm.read().is_ok(), "state flows again");
    arm.stop().unwrap();
}

#[test]
fn a_short_stall_is_reported_without_dropping_the_connection() {
    let c = controller();
    let mut arm = started(&c);
    assert_eq!(run(&mut arm, 5, |_| HOME), None);
    // 100 ms of silence: more than two periods (reported), far less than the 5 s timeout.
    let seen = std::thread::scope(|s| {
        let inject = s.spawn(|| c.inject(Fault::Stall { ms: 100 }));
        let seen = run(&mut arm, 20, |_| HOME);
        inject.join().unwrap();
        seen
    });
    let (_, err) = seen.expect("the stall is reported");
    assert!(err.contains("link lost"), "{err}");
    wait_for("the stream back", 2.0, || arm.link_up());
    assert_eq!(arm.reconnects(), 0, "the connection was kept");
    // The stalled controller's own clock stood still too: its program still runs.
    wait_for("state and commands flowing again", 1.0, || {
        arm.read().is_ok() && arm.servo_j(&HOME, &SERVO).is_ok()
    });
    arm.stop().unwrap();
}

#[test]
fn recovery_steps_go_to_the_dashboard_and_a_refusal_is_named() {
    use agile_edge::drivers::ur::dashboard::UrRecovery;
    use agile_edge::drivers::CellRecovery;
    use agile_shared::wire::RecoverAction;
    // UR's rule: a protective stop may be unlocked 5 s after it happened, not sooner.
    let world = catalog_world(HOME, 1).unwrap();
    let c =
        ControllerHandle::spawn(world, Identity::default(), Ports::ephemeral_loopback()).unwrap();
    let mut r = UrRecovery::new(
        "127.0.0.1",
        c.ports().dashboard.port(),
        Duration::from_secs(2),
    );
    c.inject(Fault::ProtectiveStop);
    let err = r
        .recover(RecoverAction::UnlockProtectiveStop)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("refused `unlock protective stop`") && err.contains("until 5s"),
        "{err}"
    );
    // An e-stop on another cell: released at the button, then powered on and brakes released
    // from the dashboard.
    let c = controller();
    let mut r = UrRecovery::new(
        "127.0.0.1",
        c.ports().dashboard.port(),
        Duration::from_secs(2),
    );
    c.inject(Fault::EmergencyStop);
    c.inject(Fault::EmergencyStopRelease);
    assert_eq!(
        c.with_core(|k| k.robot_mode),
        agile_shared::rtde::RobotMode::PowerOff
    );
    assert_eq!(r.recover(RecoverAction::PowerOn).unwrap(), "Powering on");
    assert_eq!(
        r.recover(RecoverAction::BrakeRelease).unwrap(),
        "Brake releasing"
    );
    assert_eq!(
        c.with_core(|k| k.robot_mode),
        agile_shared::rtde::RobotMode::Running
    );
    let err = r.recover(RecoverAction::Play).unwrap_err().to_string();
    assert!(
        err.contains("Failed to execute: play"),
        "no program loaded: {err}"
    );
    let mut dead = UrRecovery::new("127.0.0.1", free_tcp_port(), Duration::from_millis(300));
    let err = dead
        .recover(RecoverAction::PowerOn)
        .unwrap_err()
        .to_string();
    assert!(err.contains("asking the controller"), "{err}");
}

fn free_tcp_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A controller that answers each request with `answer(request)` bytes. An empty answer, or one
/// that ends mid-package, is followed by closing the connection.
fn scripted(answer: fn(&Request) -> Vec<u8>) -> u16 {
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = l.local_addr().unwrap().port();
    std::thread::spawn(move || {
        let (mut s, _) = l.accept().unwrap();
        let mut buf = Vec::new();
        let mut chunk = [0u8; 4096];
        loop {
            let Ok(n) = s.read(&mut chunk) else { return };
            if n == 0 {
                return;
            }
            buf.extend_from_slice(&chunk[..n]);
            while let Ok(Some((kind, payload, used))) = split(&buf) {
                let req = Request::decode(kind, payload).unwrap();
                buf.drain(..used);
                let out = answer(&req);
                if out.is_empty() || s.write_all(&out).is_err() {
                    return;
                }
                let mut rest = &out[..];
                while let Ok(Some((_, _, used))) = split(rest) {
                    rest = &rest[used..];
                }
                if !rest.is_empty() {
                    return;
                }
            }
        }
    });
    port
}

fn reply(r: Reply) -> Vec<u8> {
    let mut out = Vec::new();
    r.encode(&mut out).unwrap();
    out
}

fn connect_err(port: u16) -> String {
    let mut arm = UrArm::new(UrSettings {
        rtde_port: port,
        timeout_s: 1.0,
        ..UrSettings::new("127.0.0.1", PERIOD_S)
    });
    arm.connect().unwrap_err().to_string()
}

fn version(major: u32, minor: u32) -> Vec<u8> {
    reply(Reply::ControllerVersion {
        major,
        minor,
        bugfix: 0,
        build: 0,
    })
}

#[test]
fn a_controller_that_refuses_our_version_is_a_clear_error() {
    let port = scripted(|_| reply(Reply::ProtocolVersion { accepted: false }));
    let err = connect_err(port);
    assert!(err.contains("refused RTDE protocol version 2"), "{err}");
}

#[test]
fn garbage_and_a_close_mid_package_are_clear_errors() {
    let port = scripted(|_| vec![0x00, 0x01, b'V']);
    let err = connect_err(port);
    assert!(err.contains("below the 3-byte header"), "{err}");
    let port = scripted(|r| match r {
        Request::ProtocolVersion(_) => vec![0x00, 0x10, b'V', 1],
        _ => Vec::new(),
    });
    let err = connect_err(port);
    assert!(err.contains("closed the connection mid-package"), "{err}");
}

#[test]
fn a_recipe_the_controller_refuses_names_the_field() {
    let port = scripted(|r| match r {
        Request::ProtocolVersion(_) => reply(Reply::ProtocolVersion { accepted: true }),
        Request::ControllerVersion => version(5, 3),
        Request::SetupOutputs { names, .. } => reply(Reply::SetupOutputs {
            recipe: 0,
            types: names
                .iter()
                .map(|n| {
                    if n == "actual_TCP_force" {
                        "NOT_FOUND"
                    } else {
                        "DOUBLE"
                    }
                    .to_string()
                })
                .collect(),
        }),
        _ => Vec::new(),
    });
    let err = connect_err(port);
    assert!(err.contains("`actual_TCP_force` (NOT_FOUND)"), "{err}");
    let port = scripted(|r| match r {
        Request::ProtocolVersion(_) => reply(Reply::ProtocolVersion { accepted: true }),
        Request::ControllerVersion => version(5, 3),
        Request::SetupOutputs { names, .. } => reply(Reply::SetupOutputs {
            recipe: 1,
            types: names.iter().map(|_| "DOUBLE".to_string()).collect(),
        }),
        Request::SetupInputs { names } => reply(Reply::SetupInputs {
            recipe: 0,
            types: names.iter().map(|_| "IN_USE".to_string()).collect(),
        }),
        _ => Vec::new(),
    });
    let err = connect_err(port);
    assert!(err.contains("`input_int_register_0` is in use"), "{err}");
}

#[test]
fn the_output_rate_is_asked_of_the_controller_not_assumed() {
    // A CB3 (3.15) streams at 125 Hz: the driver must ask for that, and an unknown
    // generation is refused.
    let port = scripted(|r| match r {
        Request::ProtocolVersion(_) => reply(Reply::ProtocolVersion { accepted: true }),
        Request::ControllerVersion => version(3, 15),
        Request::SetupOutputs { frequency_hz, .. } => {
            assert_eq!(*frequency_hz, 125.0, "a CB3 streams at 125 Hz");
            Vec::new()
        }
        _ => Vec::new(),
    });
    let err = connect_err(port);
    assert!(err.contains("closed the connection"), "{err}");
    let port = scripted(|r| match r {
        Request::ProtocolVersion(_) => reply(Reply::ProtocolVersion { accepted: true }),
        Request::ControllerVersion => version(4, 0),
        _ => Vec::new(),
    });
    let err = connect_err(port);
    assert!(err.contains("neither a CB3"), "{err}");
}
