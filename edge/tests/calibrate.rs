//! Hand-eye calibration end to end on the simulated cell in real time: the camera is mounted
//! 7 mm and 1.3° off where its driver says, the board sits on the tool 3 mm and 1.5° off where
//! the plan assumes; the arm streams on its own thread through the planned views, the renderer
//! draws the board where the arm holds it, corners are found in the noisy frames, and the
//! solution must land within 2 mm and 0.2° of the camera's true pose (the bound).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_edge::calibrate::plan::nominal_mount;
use agile_edge::calibrate::{calibrate, CalibrateError, Settings};
use agile_edge::drivers::sim::{catalog_parts, SimCell};
use agile_edge::drivers::{Camera, Capture, DriverError, Lifecycle, ServoSettings};
use agile_edge::servo::SafetyGate;
use agile_shared::config::{SafetyConfig, TaskConfig};
use agile_shared::kinematics::UR5E;
use agile_shared::tool::TCP_OFFSET_M;
use agile_shared::Face;
use agile_sim::pose::PartPose;
use agile_sim::render::{Look, Renderer};
use agile_sim::scene::cell_camera;
use agile_sim::world::World;
use agile_vision::calib::Board;
use agile_vision::camera::MountedCamera;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use std::sync::Arc;

/// A camera whose driver reports extrinsics other than its true ones, as a camera node set up
/// with the drawing's nominal pose would.
struct Reporting<C> {
    inner: C,
    reported: MountedCamera,
}

impl<C: Lifecycle> Lifecycle for Reporting<C> {
    fn connect(&mut self) -> Result<(), DriverError> {
        self.inner.connect()
    }
    fn start(&mut self) -> Result<(), DriverError> {
        self.inner.start()
    }
    fn stop(&mut self) -> Result<(), DriverError> {
        self.inner.stop()
    }
}

impl<C: Camera> Camera for Reporting<C> {
    fn calibration(&self) -> MountedCamera {
        self.reported
    }
    fn capture(&mut self, now_ns: u64) -> Result<Option<Capture>, DriverError> {
        self.inner.capture(now_ns)
    }
}

fn off_by(mm: [f64; 3], deg: f64, axis: Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(mm[0] * 1e-3, mm[1] * 1e-3, mm[2] * 1e-3),
        UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), deg.to_radians()),
    )
}

/// A cell whose camera truly sits at `truth`, with `board` mounted at `mount`.
fn cell(
    truth: MountedCamera,
    mount: Option<(Board, Isometry3<f64>)>,
) -> (SimCell, Reporting<agile_edge::drivers::sim::SimCamera>) {
    let part = catalog_parts().unwrap()[5].clone();
    let pose = PartPose {
        x_m: 0.38,
        y_m: 0.15,
        yaw_rad: 0.3,
        face: Face::Front,
    };
    let home = TaskConfig::default().home_q_rad;
    let cell = SimCell::new(World::new(UR5E, home, part, pose));
    cell.lock().mount_board(mount);
    let look = Look::randomized(&mut rand_chacha::ChaCha8Rng::seed_from_u64(21));
    let camera = cell.camera(Arc::new(Renderer::new(truth)), look, 5);
    (
        cell,
        Reporting {
            inner: camera,
            reported: cell_camera(),
        },
    )
}

fn servo() -> ServoSettings {
    ServoSettings {
        t_s: 0.008,
        lookahead_s: 0.1,
        gain: 300.0,
    }
}

fn gate() -> SafetyGate {
    SafetyGate::new(UR5E, TCP_OFFSET_M, SafetyConfig::default())
}

#[test]
fn calibration_on_the_simulated_cell_recovers_a_camera_mounted_off_its_drawing_within_2_mm_and_0_2_deg(
) {
    let nominal = cell_camera();
    let truth = MountedCamera {
        world_from_camera: nominal.world_from_camera
            * off_by([6.0, -4.0, 3.0], 1.3, Vector3::new(1.0, 2.0, 0.5)),
        ..nominal
    };
    let settings = Settings::default();
    let true_mount = nominal_mount(&settings.board, settings.mount_offset_m)
        * off_by([3.0, -2.0, 1.0], 1.5, Vector3::new(0.3, -1.0, 0.2));
    let (cell, mut camera) = cell(truth, Some((settings.board, true_mount)));
    let start = cell.lock().q();
    let out = calibrate(cell.realtime_arm(), &mut camera, gate(), servo(), &settings).unwrap();

    let got = out.solution.base_from_camera;
    let mm = (got.translation.vector - truth.world_from_camera.translation.vector).norm() * 1e3;
    let deg = got
        .rotation
        .angle_to(&truth.world_from_camera.rotation)
        .to_degrees();
    eprintln!(
        "{} of {} views; camera off the truth by {mm:.3} mm, {deg:.4}°; moved {:?} from the driver's; \
         RMS {:.3} px; residuals {:?}",
        out.used,
        out.planned,
        out.change(),
        out.solution.rms_px,
        out.solution.residuals
    );
    assert!(mm < 2.0 && deg < 0.2, "{mm} mm, {deg}°");
    let (moved_mm, moved_deg) = out.change();
    assert!(
        moved_mm > 5.0 && moved_deg > 1.0,
        "the driver's pose was 7 mm / 1.3° off"
    );
    let board_mm =
        (out.solution.flange_from_board.translation.vector - true_mount.translation.vector).norm()
            * 1e3;
    assert!(board_mm < 3.0, "board on the flange off by {board_mm} mm");
    assert_eq!(out.planned, settings.views);
    assert!(out.used >= 10, "{:?}", out.dropped);
    assert!(out.solution.rms_px < 0.5, "{}", out.solution.rms_px);
    assert!(out
        .solution
        .residuals
        .iter()
        .all(|(mm, deg)| *mm < 3.0 && *deg < 0.5));
    // The table (the simulator's is the base's z = 0) from the last view's depth, past the board.
    let table = out.table.as_ref().unwrap();
    eprintln!("table: {table:?}");
    assert!(table.table.z_at(0.45, 0.0).abs() < 5e-4, "{table:?}");
    assert!(
        table.table.tilt_deg() < 0.05 && table.inlier_fraction > 0.5,
        "{table:?}"
    );
    // Back where it started, at rest.
    let w = cell.lock();
    assert!(
        (0..6).all(|j| (w.q()[j] - start[j]).abs() < 5e-3 && w.qd()[j].abs() < 1e-2),
        "{:?}",
        w.q()
    );
}

#[test]
fn a_board_mounted_face_down_is_never_seen_and_calibration_says_so_with_the_arm_back_at_rest() {
    let settings = Settings {
        views: 6,
        ..Settings::default()
    };
    let face_down = nominal_mount(&settings.board, settings.mount_offset_m)
        * off_by([0.0; 3], 180.0, Vector3::x());
    let (cell, mut camera) = cell(cell_camera(), Some((settings.board, face_down)));
    let start = cell.lock().q();
    let e = calibrate(cell.realtime_arm(), &mut camera, gate(), servo(), &settings).unwrap_err();
    assert!(
        matches!(
            e,
            CalibrateError::TooFewViews {
                used: 0,
                planned: 6,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("no 9 × 6 corner grid"), "{e}");
    let w = cell.lock();
    assert!(
        (0..6).all(|j| (w.q()[j] - start[j]).abs() < 5e-3),
        "{:?}",
        w.q()
    );
}

#[test]
fn a_board_that_could_be_mistaken_turned_half_way_is_refused_before_the_arm_moves() {
    let settings = Settings {
        board: Board {
            cols: 8,
            ..Board::default()
        },
        ..Settings::default()
    };
    let (cell, mut camera) = cell(cell_camera(), None);
    let start = cell.lock().q();
    let e = calibrate(cell.realtime_arm(), &mut camera, gate(), servo(), &settings).unwrap_err();
    assert!(e.to_string().contains("must be odd"), "{e}");
    assert_eq!(cell.lock().q(), start);
}

#[test]
fn the_command_writes_its_report_and_the_pose_into_the_config_keeping_the_rest_of_the_file() {
    let dir = std::env::temp_dir().join(format!("agile-calibrate-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("edge.toml");
    let before =
        "# the cell's own notes stay\nrobot_id = \"cal-1\"\n\n[control]\nrate_hz = 125.0 # kept\n";
    std::fs::write(&cfg, before).unwrap();
    let report = dir.join("cal.toml");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_agile-edge"))
        .args(["calibrate", "--views", "6", "--write", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&report)
        .env("NO_COLOR", "1")
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{text}");
    assert!(text.contains("calibrated from 6 of 6 views"), "{text}");
    let after = std::fs::read_to_string(&cfg).unwrap();
    assert!(after.starts_with(before), "{after}");
    let loaded = agile_shared::config::EdgeConfig::load(&cfg).unwrap();
    let pose = loaded.camera.base_from_camera().unwrap().unwrap();
    let truth = cell_camera().world_from_camera;
    let mm = (pose.translation.vector - truth.translation.vector).norm() * 1e3;
    assert!(
        mm < 2.0 && pose.rotation.angle_to(&truth.rotation).to_degrees() < 0.2,
        "{mm} mm"
    );
    assert_eq!(loaded.control.rate_hz, 125.0);
    let table = loaded.camera.table.unwrap();
    assert!(
        table.z0_m.abs() < 1e-3 && table.dz_dx.abs() < 1e-3,
        "{table:?}"
    );
    assert!(
        loaded.primitives.table_z_m.abs() < 5e-4,
        "{}",
        loaded.primitives.table_z_m
    );
    let r: toml::Value = toml::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(r["calibration"]["views_used"].as_integer(), Some(6));
    assert_eq!(r["calibration"]["residual_mm"].as_array().unwrap().len(), 6);
    // A camera pose that is not a rotation is refused by the config, naming the key.
    std::fs::write(
        &cfg,
        "[camera]\nbase_from_camera = { position_m = [0.45, 0.0, 0.7], orientation_xyzw = [1.0, 1.0, 0.0, 0.0] }\n",
    )
    .unwrap();
    let e = agile_shared::config::EdgeConfig::load(&cfg)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("camera.base_from_camera.orientation_xyzw") && e.contains("not a rotation"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_agent_runs_with_the_configs_calibrated_camera_pose_over_the_drivers() {
    let calibrated = cell_camera().world_from_camera * off_by([4.0, 0.0, -2.0], 0.5, Vector3::y());
    let mut cfg = agile_shared::config::EdgeConfig::default();
    cfg.perception.model =
        concat!(env!("CARGO_MANIFEST_DIR"), "/../models/anchor-base.onnx").into();
    cfg.control.lock_memory = false;
    cfg.camera.base_from_camera = Some((&calibrated).into());
    let edge = agile_edge::harness::sim_edge::start(&cfg).unwrap();
    let used = edge.agent.camera().world_from_camera;
    let stopped = edge.agent.shutdown();
    assert!((used.translation.vector - calibrated.translation.vector).norm() < 1e-9);
    assert!(used.rotation.angle_to(&calibrated.rotation) < 1e-9);
    assert_ne!(
        used,
        cell_camera().world_from_camera,
        "the driver's pose is the sim's own"
    );
    drop(stopped);
}
