//! The driver seam is all a backend implements: a cell written here against the traits alone —
//! not the simulator — is driven through a whole task by the real agent (both real-time streams,
//! the ONNX model on this backend's own frames, the planner, the primitives, the spline servo).
//!
//! The backend is a small kinematic cell: an arm that is where it was last commanded, fingers
//! that stop on a box lying between them, a held box that moves rigidly with the tool and lands
//! flat where it is let go (face up or down by where its top now points), and an overhead
//! camera that ray-casts the box and the table. The box's front is printed (a label with text
//! rows and two pads on a green board), its back plain, as a real part's would be.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_edge::agent::realtime::Request;
use agile_edge::agent::{TaskEvent, TaskFault};
use agile_edge::bringup;
use agile_edge::drivers::{
    Arm, ArmState, Camera, Capture, Device, DriverError, Gripper, GripperState, Lifecycle, Rig,
    ServoSettings,
};
use agile_shared::config::EdgeConfig;
use agile_shared::kinematics::{Joints, UR5E};
use agile_shared::tool::{PAD_HALF_LENGTH_M, STROKE_MM, TCP_OFFSET_M};
use agile_vision::camera::{MountedCamera, PinholeCamera};
use nalgebra::{Isometry3, Point2, Translation3, UnitQuaternion, Vector3};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// The box: 80 × 50 × 8 mm.
const HALF_M: [f64; 2] = [0.040, 0.025];
const THICK_M: f64 = 0.008;

/// Where the box lies: the pose of its centre on the table, or held in the fingers.
#[derive(Debug, Clone, Copy)]
enum Lying {
    /// On the table: centre `xy`, yaw, which face is up.
    Table {
        xy: [f64; 2],
        yaw: f64,
        front_up: bool,
    },
    /// In the fingers: the box's frame (top face +z when front up) in the tool's frame.
    Held { tool_from_box: Isometry3<f64> },
}

/// The whole test cell, shared by its three drivers.
struct Cell {
    q: Joints,
    qd: Joints,
    width_mm: f64,
    object: bool,
    lying: Lying,
    servo_calls: u64,
    gripper_commands: Vec<f64>,
    /// Every lifecycle call, in order: `arm.connect`, …
    lifecycle: Vec<String>,
    /// The lifecycle call that fails (a device that does not come up), if any.
    fail: Option<&'static str>,
}

type Shared = Arc<Mutex<Cell>>;

fn lock(c: &Shared) -> MutexGuard<'_, Cell> {
    c.lock().unwrap_or_else(|p| p.into_inner())
}

fn tcp(q: &Joints) -> Isometry3<f64> {
    UR5E.fk(q) * Translation3::new(0.0, 0.0, TCP_OFFSET_M)
}

/// The box's frame in the world when it lies on the table: +z out of the face that is up.
fn box_on_table(xy: [f64; 2], yaw: f64, front_up: bool) -> Isometry3<f64> {
    let flip = if front_up {
        UnitQuaternion::identity()
    } else {
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
    };
    Isometry3::from_parts(
        Translation3::new(xy[0], xy[1], THICK_M / 2.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * flip,
    )
}

impl Cell {
    /// Where the box's frame is now (world).
    fn box_pose(&self) -> Isometry3<f64> {
        match self.lying {
            Lying::Table { xy, yaw, front_up } => box_on_table(xy, yaw, front_up),
            Lying::Held { tool_from_box } => tcp(&self.q) * tool_from_box,
        }
    }

    /// Whether the pads, closing at the TCP, meet the box: the TCP over the box's footprint
    /// and the pads reaching below its top.
    fn box_between_pads(&self) -> Option<f64> {
        let Lying::Table { xy, yaw, .. } = self.lying else {
            return None;
        };
        let t = tcp(&self.q);
        let p = t.translation.vector;
        let (s, c) = yaw.sin_cos();
        let (dx, dy) = (p.x - xy[0], p.y - xy[1]);
        let local = [c * dx + s * dy, -s * dx + c * dy];
        let over = local[0].abs() < HALF_M[0] && local[1].abs() < HALF_M[1];
        if !over || p.z - PAD_HALF_LENGTH_M > THICK_M {
            return None;
        }
        // The fingers close along the tool's y axis: the box's extent along it.
        let axis = t.rotation * Vector3::y();
        let a = axis.x * c + axis.y * s;
        let b = -axis.x * s + axis.y * c;
        Some(2000.0 * (HALF_M[0] * a.abs() + HALF_M[1] * b.abs()))
    }

    fn release(&mut self) {
        if let Lying::Held { .. } = self.lying {
            let pose = self.box_pose();
            let up = pose.rotation * Vector3::z();
            let x = pose.rotation * Vector3::x();
            self.lying = Lying::Table {
                xy: [pose.translation.x, pose.translation.y],
                yaw: x.y.atan2(x.x),
                front_up: up.z > 0.0,
            };
        }
    }
}

struct TestArm(Shared);
struct TestGripper(Shared);
struct TestCamera {
    cell: Shared,
    cam: MountedCamera,
}

fn lifecycle(cell: &Shared, device: Device, what: &'static str) -> Result<(), DriverError> {
    let mut c = lock(cell);
    c.lifecycle.push(what.to_string());
    if c.fail == Some(what) {
        return Err(DriverError::Timeout {
            device,
            waited_ms: 500,
        });
    }
    Ok(())
}

/// Each device records its lifecycle calls in the cell, as `device.call`.
macro_rules! recorded_lifecycle {
    ($($t:ident: $name:literal $device:expr),*) => {$(
        impl Lifecycle for $t {
            fn connect(&mut self) -> Result<(), DriverError> {
                lifecycle(self.cell(), $device, concat!($name, ".connect"))
            }
            fn start(&mut self) -> Result<(), DriverError> {
                lifecycle(self.cell(), $device, concat!($name, ".start"))
            }
            fn stop(&mut self) -> Result<(), DriverError> {
                lifecycle(self.cell(), $device, concat!($name, ".stop"))
            }
        }
    )*};
}

impl TestArm {
    fn cell(&self) -> &Shared {
        &self.0
    }
}
impl TestGripper {
    fn cell(&self) -> &Shared {
        &self.0
    }
}
impl TestCamera {
    fn cell(&self) -> &Shared {
        &self.cell
    }
}
recorded_lifecycle!(
    TestArm: "arm" Device::Arm,
    TestGripper: "gripper" Device::Gripper,
    TestCamera: "camera" Device::Camera
);

impl Arm for TestArm {
    fn read(&mut self) -> Result<ArmState, DriverError> {
        let c = lock(&self.0);
        Ok(ArmState {
            q: c.q,
            qd: c.qd,
            wrench: [0.0; 6],
        })
    }

    fn servo_j(&mut self, q: &Joints, s: &ServoSettings) -> Result<(), DriverError> {
        if !q.iter().all(|v| v.is_finite()) || s.t_s <= 0.0 {
            return Err(DriverError::Timeout {
                device: Device::Arm,
                waited_ms: 0,
            });
        }
        let mut c = lock(&self.0);
        for i in 0..6 {
            c.qd[i] = (q[i] - c.q[i]) / s.t_s;
        }
        c.q = *q;
        c.servo_calls += 1;
        Ok(())
    }

    fn stop_j(&mut self) {
        lock(&self.0).qd = [0.0; 6];
    }
}

impl Gripper for TestGripper {
    fn command(&mut self, width_mm: f64, _speed: f64, _force: f64) -> Result<(), DriverError> {
        let mut c = lock(&self.0);
        c.gripper_commands.push(width_mm);
        let width_mm = width_mm.clamp(0.0, STROKE_MM);
        if width_mm >= c.width_mm {
            c.release();
            c.width_mm = width_mm;
            c.object = false;
            return Ok(());
        }
        match c.box_between_pads() {
            Some(w) if w > width_mm && w <= c.width_mm => {
                let tool_from_box = tcp(&c.q).inverse() * c.box_pose();
                c.lying = Lying::Held { tool_from_box };
                c.width_mm = w;
                c.object = true;
            }
            _ => {
                c.width_mm = width_mm;
                c.object = false;
            }
        }
        Ok(())
    }

    fn read(&mut self) -> Result<GripperState, DriverError> {
        let c = lock(&self.0);
        Ok(GripperState {
            width_mm: c.width_mm,
            object: c.object,
        })
    }
}

/// The front's print at box-frame point `l` (m): a light label with dark text rows and two
/// gold pads on a green board.
fn front_rgb(l: [f64; 2]) -> [u8; 3] {
    let label = l[0].abs() < 0.022 && (l[1] - 0.004).abs() < 0.013;
    if label {
        let row = ((l[1] + 1.0) / 0.0024).fract() < 0.45;
        let glyph = ((l[0] + 1.0) / 0.0013).fract() < 0.7;
        let inner = l[0].abs() < 0.019 && (l[1] - 0.004).abs() < 0.010;
        return if inner && row && glyph {
            [50, 50, 50]
        } else {
            [225, 225, 215]
        };
    }
    let pad = (l[0].abs() - 0.031).abs() < 0.005 && (l[1] + 0.014).abs() < 0.005;
    if pad {
        return [210, 180, 110];
    }
    [40, 110, 60]
}

impl Camera for TestCamera {
    fn calibration(&self) -> MountedCamera {
        self.cam
    }

    fn capture(&mut self, now_ns: u64) -> Result<Option<Capture>, DriverError> {
        let lying = lock(&self.cell).lying;
        let Lying::Table { xy, yaw, front_up } = lying else {
            // In the fingers: the camera sees nothing it could rectify.
            return Ok(None);
        };
        let intr = self.cam.intrinsics;
        let (w, h) = (intr.width as usize, intr.height as usize);
        let mut rgb = vec![0u8; w * h * 3];
        let mut depth = vec![0u16; w * h];
        let (s, c) = yaw.sin_cos();
        for v in 0..h {
            for u in 0..w {
                let (o, d) = self
                    .cam
                    .world_ray(&Point2::new(u as f64 + 0.5, v as f64 + 0.5));
                let top = o + d * ((THICK_M - o.z) / d.z);
                let (dx, dy) = (top.x - xy[0], top.y - xy[1]);
                let l = [c * dx + s * dy, -s * dx + c * dy];
                let on_box = l[0].abs() < HALF_M[0] && l[1].abs() < HALF_M[1];
                let (p, colour) = if on_box {
                    let colour = if front_up {
                        front_rgb(l)
                    } else {
                        [95, 95, 100]
                    };
                    (top, colour)
                } else {
                    let table = o + d * (-o.z / d.z);
                    (table, [150, 150, 145])
                };
                let i = v * w + u;
                rgb[i * 3..i * 3 + 3].copy_from_slice(&colour);
                depth[i] = (self.cam.depth_of(&p) / intr.depth_unit_m).round() as u16;
            }
        }
        Ok(Some(Capture {
            stamp_ns: now_ns,
            rgb,
            depth,
        }))
    }
}

fn config(goal_xy_m: [f64; 2]) -> EdgeConfig {
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/anchor-base.onnx");
    let text = format!(
        r#"robot_id = "seam-test"
[perception]
model = "{model}"
[task]
goal_xy_m = [{}, {}]
"#,
        goal_xy_m[0], goal_xy_m[1]
    );
    EdgeConfig::parse(&text, std::path::Path::new("driver_seam.toml")).unwrap()
}

/// A cell with the box lying at `xy`, `yaw`, face up as `front_up`, and its three drivers.
fn test_cell(
    cfg: &EdgeConfig,
    xy: [f64; 2],
    yaw: f64,
    front_up: bool,
) -> (Shared, Rig<TestArm, TestGripper, TestCamera>) {
    let cell: Shared = Arc::new(Mutex::new(Cell {
        q: cfg.task.home_q_rad,
        qd: [0.0; 6],
        width_mm: STROKE_MM,
        object: false,
        lying: Lying::Table { xy, yaw, front_up },
        servo_calls: 0,
        gripper_commands: Vec::new(),
        lifecycle: Vec::new(),
        fail: None,
    }));
    let cam = MountedCamera::overhead(PinholeCamera::default(), Vector3::new(0.45, 0.0, 0.70));
    let rig = Rig {
        arm: TestArm(cell.clone()),
        gripper: TestGripper(cell.clone()),
        camera: TestCamera {
            cell: cell.clone(),
            cam,
        },
    };
    (cell, rig)
}

/// Runs one task on a box lying at `xy`, `yaw`, face up as `front_up`; returns the task's
/// events and the cell after the run.
fn run_task(xy: [f64; 2], yaw: f64, front_up: bool) -> (Vec<TaskEvent>, Shared) {
    let goal = [0.45, 0.08];
    let cfg = config(goal);
    let (cell, rig) = test_cell(&cfg, xy, yaw, front_up);
    let edge = bringup::start(&cfg, rig, None, None).unwrap();
    let handle = edge.agent.handle();
    // A second of frames before the task, as a station's start would come.
    std::thread::sleep(Duration::from_millis(500));
    handle.request(Request::Start {
        goal_xy_m: goal,
        goal_yaw_rad: None,
    });
    let events_q = handle.shared().ch.events.clone();
    let mut events = Vec::new();
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(120) {
        while let Some((_, e)) = events_q.pop() {
            events.push(e);
        }
        if events
            .iter()
            .any(|e| matches!(e, TaskEvent::Succeeded | TaskEvent::Failed(_)))
        {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let stopped = edge.agent.shutdown();
    assert!(stopped.stop_errors.is_empty(), "{:?}", stopped.stop_errors);
    assert!(stopped.control.is_some_and(|c| c.cycles > 0));
    (events, cell)
}

/// The rig brought up in order (every device connected, then started), then `after`.
fn lifecycle_of(after: &[&str]) -> Vec<String> {
    ["arm", "gripper", "camera"]
        .iter()
        .flat_map(|d| [format!("{d}.connect"), format!("{d}.start")])
        .chain(after.iter().map(|s| s.to_string()))
        .collect()
}

fn primitives(events: &[TaskEvent]) -> Vec<&'static str> {
    events
        .iter()
        .filter_map(|e| match e {
            TaskEvent::Primitive(p) => Some(*p),
            _ => None,
        })
        .collect()
}

#[test]
fn a_backend_of_its_own_is_driven_through_a_pick_and_place_by_the_traits_alone() {
    let (events, cell) = run_task([0.40, -0.06], 0.6, true);
    let c = lock(&cell);
    // Up in rig order; each thread stops what it drove (control: arm and gripper; then
    // perception: the camera).
    assert_eq!(
        c.lifecycle,
        lifecycle_of(&["arm.stop", "gripper.stop", "camera.stop"]),
        "lifecycle"
    );
    assert!(
        events.contains(&TaskEvent::Succeeded),
        "the task did not succeed: {events:?}"
    );
    assert_eq!(primitives(&events), ["pick_place"], "{events:?}");
    // The box lies front up where the agent put it: on the goal.
    let Lying::Table { xy, front_up, .. } = c.lying else {
        panic!("the box is still in the fingers");
    };
    assert!(front_up);
    let off = (xy[0] - 0.45).hypot(xy[1] - 0.08);
    assert!(off < 0.01, "the box lies {off:.4} m from the goal");
    assert!(c.servo_calls > 100, "{} servoJ calls", c.servo_calls);
    assert_eq!(
        c.gripper_commands.first().copied(),
        Some(0.0),
        "the first gripper command closes: {:?}",
        c.gripper_commands
    );
    assert!(!events
        .iter()
        .any(|e| matches!(e, TaskEvent::Failed(TaskFault::Backend(_)))));
}

#[test]
fn a_device_that_does_not_come_up_stops_the_ones_that_did_and_is_named() {
    let cfg = config([0.45, 0.08]);
    let (cell, rig) = test_cell(&cfg, [0.40, -0.06], 0.6, true);
    lock(&cell).fail = Some("camera.start");
    let err = match bringup::start(&cfg, rig, None, None) {
        Ok(_) => panic!("the agent started on a camera that did not"),
        Err(e) => e,
    };
    let chain = agile_shared::error_chain::one_line(&err);
    assert!(
        chain.contains("bringing up the cell") && chain.contains("camera: no answer within 500 ms"),
        "{chain}"
    );
    // Each connected and started (the camera's start failing), then stopped in reverse.
    assert_eq!(
        lock(&cell).lifecycle,
        lifecycle_of(&["camera.stop", "gripper.stop", "arm.stop"])
    );
}
