//! The simulated controller against a client we did not write: SDU's ur_rtde (PyPI `ur-rtde`),
//! its receive, I/O and control interfaces. ur_rtde hard-codes UR's ports, so the controller
//! listens on them at a loopback address of its own (127.0.0.23) to avoid other tests.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use agile_shared::rtde::TextLevel;
use agile_sim::controller::core::Identity;
use agile_sim::controller::{catalog_world, ControllerHandle, Ports};
use std::net::{IpAddr, Ipv4Addr};
use std::path::Path;
use std::process::Command;

const HOME: [f64; 6] = [2.802, -1.844, 1.839, -1.566, -1.571, -1.911];

#[test]
fn ur_rtde_receives_the_stream_writes_registers_and_servoes_the_simulated_controller() {
    let python = env!("AGILE_VENV_PYTHON");
    assert!(
        Path::new(python).exists(),
        "{python} missing: run scripts/setup-venv.sh (make test does)"
    );
    let ip = IpAddr::V4(Ipv4Addr::new(127, 0, 0, 23));
    let world = catalog_world(HOME, 3).unwrap();
    let ctl = ControllerHandle::spawn(world, Identity::default(), Ports::standard(ip)).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/ur_rtde_client.py");
    let out = Command::new(python)
        .arg(&script)
        .arg(ip.to_string())
        .output()
        .unwrap();
    let said = ctl.with_core(|c| {
        c.texts_from(0)
            .iter()
            .map(|t| t.message.clone())
            .collect::<Vec<_>>()
    });
    assert!(
        out.status.success(),
        "ur_rtde client failed:\n{}\n{}\ncontroller said: {said:?}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let line = stdout.lines().last().unwrap_or_default();
    let v: serde_json::Value = serde_json::from_str(line).unwrap_or_else(|e| {
        panic!(
            "not JSON ({e}): {stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        )
    });

    let rx = &v["receive"];
    let q0: Vec<f64> = serde_json::from_value(rx["q0"].clone()).unwrap();
    for (a, b) in q0.iter().zip(HOME) {
        assert!((a - b).abs() < 1e-9, "actual_q {q0:?} is not home {HOME:?}");
    }
    // 200 reads with 1 ms sleeps between them: the controller's clock moved on.
    assert!(rx["timestamp_advance_s"].as_f64().unwrap() > 0.15, "{rx}");
    assert_eq!(rx["robot_mode"], 7, "RUNNING");
    assert_eq!(rx["safety_mode"], 1, "NORMAL");
    assert_eq!(rx["runtime_state"], 1, "no program yet: STOPPED");

    assert_eq!(v["control_connected"], true);
    let target = v["servo"]["target_0"].as_f64().unwrap();
    let actual = v["servo"]["actual_0"].as_f64().unwrap();
    assert!(
        (target - HOME[0] - 0.1).abs() < 1e-9,
        "the ramp ends 0.1 rad out"
    );
    assert!(
        (actual - target).abs() < 5e-3,
        "servoJ through ur_rtde's script: joint 0 at {actual}, target {target}"
    );
    assert_eq!(
        v["after_stop_runtime_state"], 1,
        "stopScript ends the program"
    );

    ctl.with_core(|c| {
        assert_eq!(c.regs.in_int[18], 4242, "setInputIntRegister(18)");
        assert_eq!(c.regs.in_double[18], 2.5, "setInputDoubleRegister(18)");
        let unknown: Vec<&str> = c
            .texts_from(0)
            .iter()
            .filter(|t| t.level != TextLevel::Info && t.message.contains("not implemented"))
            .map(|t| t.message.as_str())
            .collect();
        assert!(
            unknown.is_empty(),
            "ur_rtde used commands the simulator lacks: {unknown:?}"
        );
    });
    ctl.shutdown();
}
