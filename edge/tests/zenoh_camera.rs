//! The networked camera driver: frames published by another Zenoh session (as a camera node
//! or the simulated cell would) are decoded with their calibration and stamped on the agent's
//! clock; bad calibration and a silent camera are clear errors.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use agile_edge::drivers::zenoh_camera::ZenohCamera;
use agile_edge::drivers::{Camera, Lifecycle};
use agile_edge::servo::timing::{epoch_ns, monotonic_ns};
use agile_shared::wire::camera::{rgbd_key, RgbdFrameMeta};
use agile_shared::wire::{self, Header, Pose};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;
use zenoh::Wait;

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn config(listen: Option<u16>, connect: Option<u16>) -> zenoh::Config {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", r#""peer""#).unwrap();
    let eps = |p: Option<u16>| p.map_or("[]".to_string(), |p| format!(r#"["tcp/127.0.0.1:{p}"]"#));
    c.insert_json5("listen/endpoints", &eps(listen)).unwrap();
    c.insert_json5("connect/endpoints", &eps(connect)).unwrap();
    c.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    c
}

const W: u32 = 8;
const H: u32 = 4;

fn meta(seq: u64, q: [f64; 4]) -> RgbdFrameMeta {
    RgbdFrameMeta {
        header: Header {
            schema: 1,
            // Exposed 30 ms ago.
            stamp_ns: epoch_ns() - 30_000_000,
            seq,
        },
        width: W,
        height: H,
        color_encoding: "rgb8".into(),
        depth_encoding: "mono16le".into(),
        intrinsics: [600.0, 601.0, 4.0, 2.0],
        depth_unit_m: 0.001,
        base_from_camera: Pose {
            position_m: [0.45, 0.0, 1.1],
            orientation_xyzw: q,
        },
    }
}

fn payload() -> Vec<u8> {
    let n = (W * H) as usize;
    let mut p: Vec<u8> = (0..3 * n).map(|i| (i % 251) as u8).collect();
    for i in 0..n {
        p.extend_from_slice(&(1000 + i as u16).to_le_bytes());
    }
    p
}

/// Publishes frames on camera `id` every 50 ms until dropped.
struct Publisher(Arc<AtomicBool>, Option<std::thread::JoinHandle<()>>);

impl Drop for Publisher {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Release);
        if let Some(t) = self.1.take() {
            let _ = t.join();
        }
    }
}

fn publish(port: u16, id: &str, q: [f64; 4]) -> Publisher {
    let stop = Arc::new(AtomicBool::new(false));
    let s2 = Arc::clone(&stop);
    let key = rgbd_key(id).unwrap();
    let t = std::thread::spawn(move || {
        let session = zenoh::open(config(Some(port), None)).wait().unwrap();
        let mut seq = 0;
        while !s2.load(Ordering::Acquire) {
            let att = wire::encode(&meta(seq, q)).unwrap();
            session.put(&key, payload()).attachment(att).wait().unwrap();
            seq += 1;
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = session.close().wait();
    });
    Publisher(stop, Some(t))
}

#[test]
fn frames_arrive_with_their_calibration_and_are_stamped_on_the_agents_clock() {
    let port = free_port();
    let _p = publish(port, "cam-ok", [1.0, 0.0, 0.0, 0.0]);
    let mut cam =
        ZenohCamera::new(config(None, Some(port)), "cam-ok", Duration::from_secs(10)).unwrap();
    cam.connect().unwrap();
    cam.start().unwrap();
    let cal = cam.calibration();
    assert_eq!((cal.intrinsics.width, cal.intrinsics.height), (W, H));
    assert_eq!(cal.intrinsics.fy, 601.0);
    let t = cal.world_from_camera.translation.vector;
    assert!((t.x - 0.45).abs() < 1e-12 && (t.z - 1.1).abs() < 1e-12);
    // Camera z points down: rotated π about x.
    let z = cal.world_from_camera.rotation * nalgebra::Vector3::z();
    assert!((z.z + 1.0).abs() < 1e-12, "{z:?}");
    let now = monotonic_ns();
    let f = cam
        .capture(now)
        .unwrap()
        .expect("the first frame is kept for capture");
    assert_eq!(f.rgb, payload()[..(3 * W * H) as usize]);
    assert_eq!(f.depth[0], 1000);
    assert_eq!(f.depth[(W * H - 1) as usize], 1000 + (W * H - 1) as u16);
    let age_ms = (now - f.stamp_ns) as f64 / 1e6;
    // 30 ms before it was published, plus however long it waited.
    assert!((30.0..2000.0).contains(&age_ms), "frame age {age_ms} ms");
    cam.stop().unwrap();
}

#[test]
fn a_camera_pose_that_is_not_a_rotation_is_refused_by_name() {
    let port = free_port();
    let _p = publish(port, "cam-bad", [1.0, 1.0, 0.0, 0.0]);
    let mut cam =
        ZenohCamera::new(config(None, Some(port)), "cam-bad", Duration::from_secs(5)).unwrap();
    cam.connect().unwrap();
    let err = cam.start().unwrap_err().to_string();
    assert!(err.contains("not a rotation"), "{err}");
    cam.stop().unwrap();
}

#[test]
fn a_silent_camera_is_a_clear_error() {
    let port = free_port();
    let mut cam = ZenohCamera::new(
        config(Some(port), None),
        "cam-none",
        Duration::from_millis(300),
    )
    .unwrap();
    cam.connect().unwrap();
    let err = cam.start().unwrap_err().to_string();
    assert!(
        err.contains("no frame on agile/camera/cam-none/rgbd within 300 ms"),
        "{err}"
    );
    cam.stop().unwrap();
}
