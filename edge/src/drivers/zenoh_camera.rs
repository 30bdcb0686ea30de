//! A camera on the network: RGB-D frames published on `agile/camera/<id>/rgbd` (by the
//! simulated cell, or by a camera node on another host), each carrying its calibration.
//!
//! The Zenoh session lives on its own thread; frames arrive in its callback, are checked and
//! decoded there, and wait in a one-deep drop-oldest queue for `capture`. The calibration is
//! the first frame's; a frame with another calibration is dropped and reported (a camera moved
//! under a running agent must be recalibrated, not silently followed).

use super::{Camera, Capture, Device, DriverError, Lifecycle};
use crate::servo::timing::epoch_ns;
use agile_shared::wire::camera::{rgbd_key, RgbdFrameMeta};
use agile_shared::wire::{self};
use agile_vision::camera::{MountedCamera, PinholeCamera};
use crossbeam_queue::ArrayQueue;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::thread::JoinHandle;
use std::time::Duration;
use zenoh::Wait;

/// Why the networked camera failed.
#[derive(Debug, thiserror::Error)]
pub enum ZenohCameraError {
    /// The camera id cannot be a key.
    #[error("camera id: {0}")]
    Key(#[from] agile_shared::keyexpr::KeyError),
    /// The session or subscriber could not be made.
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// No frame in time.
    #[error(
        "no frame on {key} within {waited_ms} ms: is the camera node running and \
             reachable on the configured endpoints?"
    )]
    NoFrames {
        /// The key.
        key: String,
        /// How long (ms).
        waited_ms: u64,
    },
    /// A frame that cannot be used.
    #[error("frame on {key}: {detail}")]
    BadFrame {
        /// The key.
        key: String,
        /// Why.
        detail: String,
    },
}

struct Frame {
    meta: RgbdFrameMeta,
    rgb: Vec<u8>,
    depth: Vec<u16>,
}

struct Shared {
    frames: ArrayQueue<Frame>,
    errors: ArrayQueue<String>,
    stop: AtomicBool,
}

/// The networked camera.
pub struct ZenohCamera {
    config: zenoh::Config,
    key: String,
    first_frame_timeout: Duration,
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
    calibration: Option<(MountedCamera, RgbdFrameMeta)>,
}

fn mounted(m: &RgbdFrameMeta) -> MountedCamera {
    let [fx, fy, cx, cy] = m.intrinsics;
    MountedCamera {
        intrinsics: PinholeCamera {
            width: m.width,
            height: m.height,
            fx,
            fy,
            cx,
            cy,
            depth_unit_m: m.depth_unit_m,
        },
        world_from_camera: m.base_from_camera.to_isometry(),
        // The node knows its optics and pose, not the cell's table: the edge config's.
        table: agile_vision::BaseTable::default(),
    }
}

fn same_calibration(a: &RgbdFrameMeta, b: &RgbdFrameMeta) -> bool {
    a.width == b.width
        && a.height == b.height
        && a.intrinsics == b.intrinsics
        && a.depth_unit_m == b.depth_unit_m
        && a.base_from_camera == b.base_from_camera
}

impl ZenohCamera {
    /// Subscribes to camera `id` through a session made from `config`.
    pub fn new(
        config: zenoh::Config,
        id: &str,
        first_frame_timeout: Duration,
    ) -> Result<Self, ZenohCameraError> {
        Ok(Self {
            config,
            key: rgbd_key(id)?,
            first_frame_timeout,
            shared: Arc::new(Shared {
                frames: ArrayQueue::new(1),
                errors: ArrayQueue::new(4),
                stop: AtomicBool::new(false),
            }),
            thread: None,
            calibration: None,
        })
    }

    fn err(e: ZenohCameraError) -> DriverError {
        DriverError::fault(Device::Camera, e)
    }
}

fn decode(key: &str, sample: &zenoh::sample::Sample) -> Result<Frame, ZenohCameraError> {
    let bad = |detail: String| ZenohCameraError::BadFrame {
        key: key.to_owned(),
        detail,
    };
    let att = sample
        .attachment()
        .ok_or_else(|| bad("no metadata attachment".into()))?
        .to_bytes();
    let meta: RgbdFrameMeta = wire::decode(&att).map_err(|e| bad(e.to_string()))?;
    let payload = sample.payload().to_bytes();
    meta.validate(payload.len())
        .map_err(|e| bad(e.to_string()))?;
    let (rgb, depth) = payload.split_at(meta.color_len());
    Ok(Frame {
        rgb: rgb.to_vec(),
        depth: depth
            .chunks_exact(2)
            .map(|c| u16::from_le_bytes([c[0], c[1]]))
            .collect(),
        meta,
    })
}

impl Lifecycle for ZenohCamera {
    fn connect(&mut self) -> Result<(), DriverError> {
        let (tx, rx) = mpsc::channel::<Result<(), String>>();
        let config = self.config.clone();
        let key = self.key.clone();
        let shared = Arc::clone(&self.shared);
        self.thread = Some(std::thread::spawn(move || {
            let session = match zenoh::open(config).wait() {
                Ok(s) => s,
                Err(e) => {
                    let _ = tx.send(Err(e.to_string()));
                    return;
                }
            };
            let cb_shared = Arc::clone(&shared);
            let cb_key = key.clone();
            let sub = session
                .declare_subscriber(&key)
                .callback(move |sample| match decode(&cb_key, &sample) {
                    Ok(f) => {
                        cb_shared.frames.force_push(f);
                    }
                    Err(e) => {
                        cb_shared.errors.force_push(e.to_string());
                    }
                })
                .wait();
            match sub {
                Ok(sub) => {
                    let _ = tx.send(Ok(()));
                    while !shared.stop.load(Ordering::Acquire) {
                        std::thread::sleep(Duration::from_millis(20));
                    }
                    let _ = sub.undeclare().wait();
                }
                Err(e) => {
                    let _ = tx.send(Err(e.to_string()));
                }
            }
            let _ = session.close().wait();
        }));
        match rx.recv_timeout(Duration::from_secs(10)) {
            Ok(Ok(())) => Ok(()),
            Ok(Err(e)) => Err(Self::err(ZenohCameraError::Zenoh(e))),
            Err(_) => Err(Self::err(ZenohCameraError::Zenoh(
                "the session did not open within 10 s".into(),
            ))),
        }
    }

    fn start(&mut self) -> Result<(), DriverError> {
        let t0 = std::time::Instant::now();
        while t0.elapsed() < self.first_frame_timeout {
            if let Some(f) = self.shared.frames.pop() {
                self.calibration = Some((mounted(&f.meta), f.meta.clone()));
                // Keep it for the first capture.
                self.shared.frames.force_push(f);
                return Ok(());
            }
            // A frame that cannot be used, before any that can: the camera node is
            // misconfigured (its calibration, its encodings); say so now.
            if !self.shared.errors.is_empty() {
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let detail = self.shared.errors.pop();
        Err(Self::err(match detail {
            Some(d) => ZenohCameraError::BadFrame {
                key: self.key.clone(),
                detail: d,
            },
            None => ZenohCameraError::NoFrames {
                key: self.key.clone(),
                waited_ms: self.first_frame_timeout.as_millis() as u64,
            },
        }))
    }

    fn stop(&mut self) -> Result<(), DriverError> {
        self.shared.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        Ok(())
    }
}

impl Camera for ZenohCamera {
    fn calibration(&self) -> MountedCamera {
        // Before start there is no calibration: the default camera at the origin stands in;
        // the agent asks only after bring-up.
        self.calibration.as_ref().map_or(
            MountedCamera {
                intrinsics: PinholeCamera::default(),
                world_from_camera: nalgebra::Isometry3::identity(),
                table: agile_vision::BaseTable::default(),
            },
            |c| c.0,
        )
    }

    fn capture(&mut self, now_ns: u64) -> Result<Option<Capture>, DriverError> {
        while let Some(e) = self.shared.errors.pop() {
            tracing::warn!("camera: {e}");
        }
        let Some(f) = self.shared.frames.pop() else {
            return Ok(None);
        };
        let Some((_, first)) = &self.calibration else {
            return Err(DriverError::NotStarted {
                device: Device::Camera,
            });
        };
        if !same_calibration(first, &f.meta) {
            return Err(Self::err(ZenohCameraError::BadFrame {
                key: self.key.clone(),
                detail: "calibration changed since start: recalibrate and restart".into(),
            }));
        }
        // The frame's age on the epoch clock, carried over to the agent's clock.
        let age_ns = epoch_ns().saturating_sub(f.meta.header.stamp_ns);
        Ok(Some(Capture {
            stamp_ns: now_ns.saturating_sub(age_ns),
            rgb: f.rgb,
            depth: f.depth,
        }))
    }
}

impl Drop for ZenohCamera {
    fn drop(&mut self) {
        let _ = Lifecycle::stop(self);
    }
}
