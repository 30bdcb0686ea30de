//! The Robotiq 2F-85 driver over the URCap socket, against the simulated controller's gripper
//! socket, and against a gripper that never activates.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use agile_edge::drivers::robotiq::{
    ModbusLink, ModbusTransport, Robotiq, RobotiqSettings, SocketTransport, Transport,
};
use agile_edge::drivers::{Gripper, Lifecycle};
use agile_sim::controller::core::Identity;
use agile_sim::controller::{catalog_world, ControllerHandle, Fault, Ports};
use std::io::{BufRead, BufReader, Write};
use std::net::{TcpListener, TcpStream};
use std::time::{Duration, Instant};

const HOME: [f64; 6] = [2.802, -1.844, 1.839, -1.566, -1.571, -1.911];

fn controller() -> ControllerHandle {
    let world = catalog_world(HOME, 2).unwrap();
    ControllerHandle::spawn(world, Identity::default(), Ports::ephemeral_loopback()).unwrap()
}

fn gripper(port: u16, activation_timeout_s: f64) -> Robotiq<SocketTransport> {
    on(
        SocketTransport::new("127.0.0.1", port, Duration::from_secs(2)),
        activation_timeout_s,
    )
}

fn on<T: Transport>(t: T, activation_timeout_s: f64) -> Robotiq<T> {
    Robotiq::new(
        t,
        RobotiqSettings {
            activation_timeout_s,
            ..RobotiqSettings::default()
        },
    )
}

fn settle<T: Transport>(g: &mut Robotiq<T>, want_mm: f64) -> f64 {
    let t0 = Instant::now();
    loop {
        let s = g.read().unwrap();
        if (s.width_mm - want_mm).abs() < 0.5 || t0.elapsed() > Duration::from_secs(3) {
            return s.width_mm;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Activation, a go-to, range checks and a named fault, on any transport.
fn exercise<T: Transport>(c: &ControllerHandle, mut g: Robotiq<T>) {
    g.connect().unwrap();
    let t0 = Instant::now();
    g.start().unwrap();
    assert!(
        t0.elapsed() >= Duration::from_millis(900),
        "activation takes the gripper's second"
    );
    assert_eq!(g.read().unwrap().width_mm, 85.0, "activated open");
    g.command(40.0, 150.0, 60.0).unwrap();
    let w = settle(&mut g, 40.0);
    // One position step is 85/255 = 0.33 mm.
    assert!((w - 40.0).abs() < 0.34, "closed to {w} mm");
    assert!(
        !g.read().unwrap().object,
        "nothing between the fingers in the air"
    );
    // Out of range is refused before the bus.
    let err = g.command(90.0, 100.0, 60.0).unwrap_err().to_string();
    assert!(err.contains("width_mm = 90"), "{err}");
    c.inject(Fault::GripperFault { code: 0x0E });
    std::thread::sleep(Duration::from_millis(100));
    let err = g.read().unwrap_err().to_string();
    assert!(err.contains("0x0E: overcurrent"), "{err}");
    g.stop().unwrap();
}

#[test]
fn over_the_urcap_socket_the_gripper_activates_moves_and_reports_faults_by_name() {
    let c = controller();
    exercise(&c, gripper(c.ports().gripper.port(), 5.0));
}

#[test]
fn over_modbus_rtu_on_the_tool_bridge_the_gripper_does_the_same() {
    let c = controller();
    let link = ModbusLink::Tcp {
        host: "127.0.0.1".into(),
        port: c.ports().gripper_modbus.port(),
    };
    exercise(
        &c,
        on(ModbusTransport::new(link, Duration::from_secs(2)), 5.0),
    );
}

#[test]
fn over_modbus_rtu_on_a_serial_line_the_gripper_does_the_same() {
    use std::os::unix::io::FromRawFd;
    let c = controller();
    let (mut master, mut slave) = (0, 0);
    // SAFETY: openpty writes two descriptors into the given ints; the name and termios
    // arguments may be null.
    let rc = unsafe {
        libc::openpty(
            &mut master,
            &mut slave,
            std::ptr::null_mut(),
            std::ptr::null(),
            std::ptr::null(),
        )
    };
    assert_eq!(rc, 0, "openpty: {}", std::io::Error::last_os_error());
    // SAFETY: ttyname returns a static buffer naming an open terminal descriptor.
    let path = unsafe { std::ffi::CStr::from_ptr(libc::ttyname(slave)) }
        .to_string_lossy()
        .into_owned();
    // SAFETY: the descriptors are open and owned here from now on.
    let (master, _slave_held) = unsafe {
        (
            std::fs::File::from_raw_fd(master),
            std::fs::File::from_raw_fd(slave),
        )
    };
    c.serve_gripper_serial(master).unwrap();
    let link = ModbusLink::Serial {
        path: path.into(),
        baud: 115_200,
    };
    exercise(
        &c,
        on(ModbusTransport::new(link, Duration::from_secs(2)), 5.0),
    );
}

#[test]
fn a_go_to_before_activation_is_the_manuals_fault_7() {
    let c = controller();
    let s = TcpStream::connect(c.ports().gripper).unwrap();
    let mut r = BufReader::new(s.try_clone().unwrap());
    let mut w = s;
    let mut ask = |q: &str| {
        writeln!(w, "{q}").unwrap();
        let mut a = String::new();
        r.read_line(&mut a).unwrap();
        a.trim().to_owned()
    };
    assert_eq!(ask("GET STA"), "STA 0");
    assert_eq!(ask("SET POS 100 GTO 1"), "ack");
    assert_eq!(ask("GET FLT"), "FLT 7");
    assert_eq!(ask("SET STA 3"), "?", "status registers are read-only");
    assert_eq!(ask("GET NOPE"), "?");
}

#[test]
fn a_gripper_that_never_activates_is_a_clear_error() {
    // Answers every GET with 0 and every SET with ack: gSTA never reaches 3.
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = l.local_addr().unwrap().port();
    std::thread::spawn(move || {
        let (s, _) = l.accept().unwrap();
        let mut r = BufReader::new(s.try_clone().unwrap());
        let mut w = s;
        let mut line = String::new();
        while r.read_line(&mut line).is_ok_and(|n| n > 0) {
            let a = match line.split_whitespace().collect::<Vec<_>>().as_slice() {
                ["GET", v] => format!("{v} 0"),
                _ => "ack".to_string(),
            };
            line.clear();
            if writeln!(w, "{a}").is_err() {
                return;
            }
        }
    });
    let mut g = gripper(port, 0.3);
    g.connect().unwrap();
    let err = g.start().unwrap_err().to_string();
    assert!(
        err.contains("did not activate within") && err.contains("gSTA = 0"),
        "{err}"
    );
}
