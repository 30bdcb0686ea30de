//! The simulated 2F-85's Modbus RTU slave against pymodbus, a Modbus master we did not write.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use agile_sim::controller::core::Identity;
use agile_sim::controller::{catalog_world, ControllerHandle, Ports};
use std::path::Path;
use std::process::Command;

const HOME: [f64; 6] = [2.802, -1.844, 1.839, -1.566, -1.571, -1.911];

#[test]
fn pymodbus_resets_activates_and_closes_the_gripper_over_rtu() {
    let python = env!("AGILE_VENV_PYTHON");
    assert!(
        Path::new(python).exists(),
        "{python} missing: run scripts/setup-venv.sh (make test does)"
    );
    let world = catalog_world(HOME, 4).unwrap();
    let ctl =
        ControllerHandle::spawn(world, Identity::default(), Ports::ephemeral_loopback()).unwrap();
    let port = ctl.ports().gripper_modbus.port();
    let script =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/robotiq_modbus_client.py");
    let out = Command::new(python)
        .arg(&script)
        .args(["127.0.0.1", &port.to_string()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "pymodbus client failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let v: serde_json::Value =
        serde_json::from_str(stdout.lines().last().unwrap_or_default()).unwrap();
    assert_eq!(v["after_reset"]["sta"], 0);
    assert_eq!(v["activated"]["sta"], 3, "{v}");
    assert_eq!(v["activated"]["act"], 1);
    let s = v["activation_s"].as_f64().unwrap();
    assert!((0.9..4.0).contains(&s), "activation took {s} s");
    // At the request, no object (gOBJ 3), position echoed and reached.
    assert_eq!(v["moved"]["obj"], 3, "{v}");
    assert_eq!(v["moved"]["gpr"], 128);
    assert_eq!(v["moved"]["po"], 128);
    assert_eq!(v["moved"]["flt"], 0);
    assert_eq!(v["bad_address_exception"], 2, "illegal data address");
    let width = ctl.with_core(|c| c.world.gripper().width_mm());
    assert!((width - agile_shared::robotiq::width_mm(128)).abs() < 1e-9);
    ctl.shutdown();
}
