//! The Rerun dashboard of a robot session, live (`connect_grpc` to a viewer) and/or saved as
//! `.rrd`, with [`blueprint::dashboard`] as its layout. The same [`Visualizer`] draws a live
//! session (`serve`) and a recorded one ([`replay`]), from the wire messages.
//!
//! The scene is what the robot knows: the table and camera from the cell's calibration, the TCP
//! and its trail from joint states, the part as perception sees it (the anchor's world point,
//! the rim tangent, the principal axis), the grasp frame where the gripper closed on something.
//! No simulator ground truth is drawn.
//!
//! High-rate state (50 Hz) is decimated to `[rerun] scalar_rate_hz` for the viewer; the MCAP
//! keeps every message.

pub mod blueprint;
pub mod replay;

use agile_shared::config::{RerunConfig, RerunMode};
use agile_shared::keyexpr::Topic;
use agile_shared::wire::{
    self, AnchorMsg, CameraFrameMeta, EventKind, EventMsg, Face, Level, MetricsMsg, StateMsg,
};
use agile_vision::camera::MountedCamera;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};

/// Entity paths of the dashboard.
pub mod paths {
    /// The 3-D scene's root (robot base frame, z up).
    pub const WORLD: &str = "world";
    /// The table.
    pub const TABLE: &str = "world/table";
    /// Where parts are put down.
    pub const WORKSPACE: &str = "world/workspace";
    /// The camera's pose.
    pub const CAMERA: &str = "world/camera";
    /// The camera's image plane (pinhole, JPEG frames).
    pub const IMAGE: &str = "world/camera/image";
    /// The anchor drawn on the image.
    pub const IMAGE_ANCHOR: &str = "world/camera/image/anchor";
    /// The TCP frame.
    pub const TCP: &str = "world/tcp";
    /// The TCP's recent path.
    pub const TCP_TRAIL: &str = "world/tcp_trail";
    /// The anchor's world point.
    pub const ANCHOR: &str = "world/anchor/point";
    /// The rim tangent at a Back anchor.
    pub const ANCHOR_TANGENT: &str = "world/anchor/tangent";
    /// The part's principal axis (perceived yaw) through the anchor.
    pub const PART_AXIS: &str = "world/anchor/part_axis";
    /// The TCP frame where the gripper last closed on a part.
    pub const GRASP: &str = "world/grasp";
    /// Joint positions.
    pub const PLOT_JOINTS: &str = "plots/joints";
    /// Force and torque.
    pub const PLOT_WRENCH: &str = "plots/wrench";
    /// Loop period error and inference latency.
    pub const PLOT_TIMING: &str = "plots/timing";
    /// The event log.
    pub const EVENTS: &str = "events";
}

/// The timeline every message is placed on: the edge's stamp (Unix-epoch ns).
pub const TIMELINE: &str = "edge_time";

/// TCP trail length (points, after decimation).
const TRAIL_POINTS: usize = 250;

/// Why the dashboard could not be opened or written.
#[derive(Debug, thiserror::Error)]
pub enum VizError {
    /// Rerun refused to open a sink or log.
    #[error("rerun: {0}")]
    Rerun(String),
    /// The gRPC address does not parse.
    #[error("[rerun] grpc_url `{url}`: {detail}")]
    Url {
        /// The address.
        url: String,
        /// Why.
        detail: String,
    },
}

fn rr_err(e: impl std::fmt::Display) -> VizError {
    VizError::Rerun(e.to_string())
}

/// What was drawn, per kind.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct VizCounts {
    /// States received.
    pub states: u64,
    /// States drawn (after decimation).
    pub states_drawn: u64,
    /// Anchor messages.
    pub anchors: u64,
    /// Camera frames.
    pub frames: u64,
    /// Events.
    pub events: u64,
    /// Metrics.
    pub metrics: u64,
}

/// One session's dashboard.
pub struct Visualizer {
    rec: rerun::RecordingStream,
    min_state_gap_ns: u64,
    last_drawn_ns: Option<u64>,
    trail: VecDeque<[f32; 3]>,
    last_tcp: Option<StateMsg>,
    holding: bool,
    counts: VizCounts,
    rrd: Option<PathBuf>,
}

impl Visualizer {
    /// Opens the dashboard of `recording` (a session name) as `cfg` says: a `.rrd` at `rrd`
    /// (for `save`/`both`), a live viewer at `cfg.grpc_url` (for `grpc`/`both`). `None` for
    /// mode `off`.
    pub fn open(
        recording: &str,
        cfg: &RerunConfig,
        rrd: Option<&Path>,
        camera: &MountedCamera,
    ) -> Result<Option<Self>, VizError> {
        let builder = rerun::RecordingStreamBuilder::new("agile-vla")
            .recording_name(recording)
            .with_blueprint(blueprint::dashboard());
        let want_file = matches!(cfg.mode, RerunMode::Save | RerunMode::Both);
        let file = match (want_file, rrd) {
            (true, Some(p)) => Some(p.to_path_buf()),
            (true, None) => Some(cfg.rrd_dir.join(format!("{recording}.rrd"))),
            _ => None,
        };
        if let Some(dir) = file
            .as_ref()
            .and_then(|f| f.parent())
            .filter(|d| !d.as_os_str().is_empty())
        {
            std::fs::create_dir_all(dir)
                .map_err(|e| VizError::Rerun(format!("creating {}: {e}", dir.display())))?;
        }
        let grpc = || -> Result<rerun::sink::GrpcSink, VizError> {
            let uri = cfg
                .grpc_url
                .parse::<rerun::external::re_uri::ProxyUri>()
                .map_err(|e| VizError::Url {
                    url: cfg.grpc_url.clone(),
                    detail: e.to_string(),
                })?;
            Ok(rerun::sink::GrpcSink::new(uri))
        };
        let rec = match (cfg.mode, &file) {
            (RerunMode::Off, _) => return Ok(None),
            (RerunMode::Grpc, _) => builder.set_sinks((grpc()?,)).map_err(rr_err)?,
            (RerunMode::Save, Some(f)) => builder.save(f).map_err(rr_err)?,
            (RerunMode::Both, Some(f)) => {
                let fs = rerun::sink::FileSink::new(f).map_err(rr_err)?;
                builder.set_sinks((fs, grpc()?)).map_err(rr_err)?
            }
            (RerunMode::Save | RerunMode::Both, None) => return Ok(None),
        };
        let min_state_gap_ns = if cfg.scalar_rate_hz > 0.0 {
            (1e9 / cfg.scalar_rate_hz) as u64
        } else {
            0
        };
        let v = Self {
            rec,
            min_state_gap_ns,
            last_drawn_ns: None,
            trail: VecDeque::with_capacity(TRAIL_POINTS),
            last_tcp: None,
            holding: false,
            counts: VizCounts::default(),
            rrd: file,
        };
        v.scene(camera)?;
        Ok(Some(v))
    }

    /// The `.rrd` file being written, if any.
    pub fn rrd_path(&self) -> Option<&Path> {
        self.rrd.as_deref()
    }

    /// What was drawn so far.
    pub fn counts(&self) -> VizCounts {
        self.counts
    }

    /// The static scene: axes, table, workspace, camera.
    fn scene(&self, camera: &MountedCamera) -> Result<(), VizError> {
        use agile_sim::scene::{WORKSPACE_CENTER_M, WORKSPACE_HALF_M};
        let r = &self.rec;
        r.log_static(paths::WORLD, &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())
            .map_err(rr_err)?;
        let [cx, cy] = WORKSPACE_CENTER_M.map(|v| v as f32);
        r.log_static(
            paths::TABLE,
            &rerun::Boxes3D::from_centers_and_half_sizes([(cx, cy, -0.01)], [(0.45, 0.5, 0.01)])
                .with_colors([rerun::Color::from_rgb(150, 150, 150)]),
        )
        .map_err(rr_err)?;
        let [hx, hy] = WORKSPACE_HALF_M.map(|v| v as f32);
        let rect = [
            [cx - hx, cy - hy, 0.001],
            [cx + hx, cy - hy, 0.001],
            [cx + hx, cy + hy, 0.001],
            [cx - hx, cy + hy, 0.001],
            [cx - hx, cy - hy, 0.001],
        ];
        r.log_static(
            paths::WORKSPACE,
            &rerun::LineStrips3D::new([rect]).with_colors([rerun::Color::from_rgb(90, 160, 90)]),
        )
        .map_err(rr_err)?;
        self.camera_pose(&camera.world_from_camera)?;
        self.pinhole(
            [camera.intrinsics.fx, camera.intrinsics.fy],
            [camera.intrinsics.cx, camera.intrinsics.cy],
            [camera.intrinsics.width, camera.intrinsics.height],
        )
    }

    /// The camera's pose in the base frame (static: a later one replaces it).
    fn camera_pose(&self, world_from_camera: &nalgebra::Isometry3<f64>) -> Result<(), VizError> {
        let t = world_from_camera.translation.vector;
        let q = world_from_camera.rotation.quaternion();
        self.rec
            .log_static(
                paths::CAMERA,
                &rerun::Transform3D::from_translation_rotation(
                    [t.x as f32, t.y as f32, t.z as f32],
                    rerun::Quaternion::from_xyzw([q.i as f32, q.j as f32, q.k as f32, q.w as f32]),
                ),
            )
            .map_err(rr_err)
    }

    fn pinhole(&self, f: [f64; 2], c: [f64; 2], size: [u32; 2]) -> Result<(), VizError> {
        self.rec
            .log_static(
                paths::IMAGE,
                &rerun::Pinhole::from_focal_length_and_resolution(
                    [f[0] as f32, f[1] as f32],
                    [size[0] as f32, size[1] as f32],
                )
                .with_principal_point([c[0] as f32, c[1] as f32]),
            )
            .map_err(rr_err)
    }

    fn at(&self, stamp_ns: u64) {
        self.rec
            .set_timestamp_nanos_since_epoch(TIMELINE, stamp_ns as i64);
    }

    fn scalar(&self, path: &str, v: f64) -> Result<(), VizError> {
        self.rec
            .log(path, &rerun::Scalars::single(v))
            .map_err(rr_err)
    }

    /// A joint state: TCP, trail, grasp frame, joint and wrench series (decimated).
    pub fn state(&mut self, m: &StateMsg) -> Result<(), VizError> {
        self.counts.states += 1;
        let t = m.header.stamp_ns;
        let closed_on_part = m.gripper.object_detected && !self.holding;
        self.holding = m.gripper.object_detected;
        let due = self
            .last_drawn_ns
            .is_none_or(|last| t.saturating_sub(last) >= self.min_state_gap_ns);
        if !due && !closed_on_part {
            return Ok(());
        }
        self.last_drawn_ns = Some(t);
        self.counts.states_drawn += 1;
        self.at(t);
        let p = m.tcp.position_m.map(|v| v as f32);
        let [qx, qy, qz, qw] = m.tcp.orientation_xyzw.map(|v| v as f32);
        let tf = rerun::Transform3D::from_translation_rotation(
            p,
            rerun::Quaternion::from_xyzw([qx, qy, qz, qw]),
        );
        self.rec.log(paths::TCP, &tf).map_err(rr_err)?;
        self.rec
            .log(paths::TCP, &rerun::TransformAxes3D::new(0.06))
            .map_err(rr_err)?;
        if closed_on_part {
            self.rec.log(paths::GRASP, &tf).map_err(rr_err)?;
            self.rec
                .log(paths::GRASP, &rerun::TransformAxes3D::new(0.04))
                .map_err(rr_err)?;
        }
        if self.trail.len() == TRAIL_POINTS {
            self.trail.pop_front();
        }
        self.trail.push_back(p);
        self.rec
            .log(
                paths::TCP_TRAIL,
                &rerun::LineStrips3D::new([self.trail.iter().copied().collect::<Vec<_>>()])
                    .with_colors([rerun::Color::from_rgb(230, 160, 40)]),
            )
            .map_err(rr_err)?;
        for (i, q) in m.q_rad.iter().enumerate() {
            self.scalar(&format!("{}/q{i}", paths::PLOT_JOINTS), *q)?;
        }
        let w = &m.wrench;
        for (axis, f) in ["x", "y", "z"].iter().zip(w.force_n) {
            self.scalar(&format!("{}/force_{axis}", paths::PLOT_WRENCH), f)?;
        }
        for (axis, tq) in ["x", "y", "z"].iter().zip(w.torque_nm) {
            self.scalar(&format!("{}/torque_{axis}", paths::PLOT_WRENCH), tq)?;
        }
        let wrist = w.torque_nm.iter().map(|v| v * v).sum::<f64>().sqrt();
        self.scalar(&format!("{}/wrist_torque", paths::PLOT_WRENCH), wrist)?;
        self.last_tcp = Some(m.clone());
        Ok(())
    }

    /// An anchor: its world point and tangent in 3-D, its pixel and class on the image.
    pub fn anchor(&mut self, m: &AnchorMsg) -> Result<(), VizError> {
        self.counts.anchors += 1;
        self.at(m.header.stamp_ns);
        self.scalar(
            &format!("{}/t_inf_ms", paths::PLOT_TIMING),
            m.t_inf_us as f64 / 1000.0,
        )?;
        let Some(d) = &m.detection else {
            for p in [
                paths::IMAGE_ANCHOR,
                paths::ANCHOR,
                paths::ANCHOR_TANGENT,
                paths::PART_AXIS,
            ] {
                self.rec.log(p, &rerun::Clear::flat()).map_err(rr_err)?;
            }
            return Ok(());
        };
        let (color, name) = match d.class {
            Face::Front => (rerun::Color::from_rgb(40, 200, 80), "Front"),
            Face::Back => (rerun::Color::from_rgb(220, 60, 60), "Back"),
        };
        let label = format!("{name} {:.2}", d.confidence);
        let [u, v] = d.anchor_px.map(|x| x as f32);
        self.rec
            .log(
                paths::IMAGE_ANCHOR,
                &rerun::Points2D::new([(u, v)])
                    .with_radii([6.0])
                    .with_colors([color])
                    .with_labels([label.clone()]),
            )
            .map_err(rr_err)?;
        if let Some(p) = d.world_point_m {
            let p = p.map(|x| x as f32);
            self.rec
                .log(
                    paths::ANCHOR,
                    &rerun::Points3D::new([p])
                        .with_radii([0.006])
                        .with_colors([color])
                        .with_labels([label]),
                )
                .map_err(rr_err)?;
            if let Some(yaw) = d.yaw_rad {
                let (c, s) = ((yaw.cos() * 0.04) as f32, (yaw.sin() * 0.04) as f32);
                let axis = [[p[0] - c, p[1] - s, p[2]], [p[0] + c, p[1] + s, p[2]]];
                self.rec
                    .log(
                        paths::PART_AXIS,
                        &rerun::LineStrips3D::new([axis])
                            .with_colors([color])
                            .with_labels(["part yaw"]),
                    )
                    .map_err(rr_err)?;
            }
            match d.tangent {
                Some(tg) => self
                    .rec
                    .log(
                        paths::ANCHOR_TANGENT,
                        &rerun::Arrows3D::from_vectors([tg.map(|x| (x * 0.05) as f32)])
                            .with_origins([p])
                            .with_colors([color]),
                    )
                    .map_err(rr_err)?,
                None => self
                    .rec
                    .log(paths::ANCHOR_TANGENT, &rerun::Clear::flat())
                    .map_err(rr_err)?,
            }
        }
        Ok(())
    }

    /// A colour frame (JPEG) with its metadata.
    pub fn frame(&mut self, meta: &CameraFrameMeta, jpeg: &[u8]) -> Result<(), VizError> {
        self.counts.frames += 1;
        if self.counts.frames == 1 {
            // The cell's own calibration, as the edge reports it, over the dashboard's guess.
            let [fx, fy, cx, cy] = meta.intrinsics;
            self.pinhole([fx, fy], [cx, cy], [meta.width, meta.height])?;
            if let Some(p) = meta.base_from_camera.as_ref().filter(|p| p.check().is_ok()) {
                self.camera_pose(&p.to_isometry())?;
            }
        }
        self.at(meta.header.stamp_ns);
        self.rec
            .log(
                paths::IMAGE,
                &rerun::EncodedImage::from_file_contents(jpeg.to_vec())
                    .with_media_type(rerun::MediaType::JPEG),
            )
            .map_err(rr_err)
    }

    /// An event, as a log line.
    pub fn event(&mut self, m: &EventMsg) -> Result<(), VizError> {
        self.counts.events += 1;
        self.at(m.header.stamp_ns);
        let level = match m.level {
            Level::Info => rerun::TextLogLevel::INFO,
            Level::Warn => rerun::TextLogLevel::WARN,
            Level::Error => rerun::TextLogLevel::ERROR,
        };
        self.rec
            .log(
                paths::EVENTS,
                &rerun::TextLog::new(event_text(&m.event)).with_level(level),
            )
            .map_err(rr_err)
    }

    /// A metrics message: the loop's period error.
    pub fn metrics(&mut self, m: &MetricsMsg) -> Result<(), VizError> {
        self.counts.metrics += 1;
        self.at(m.header.stamp_ns);
        let c = &m.control;
        self.scalar(
            &format!("{}/period_error_p99_us", paths::PLOT_TIMING),
            c.period_error_p99_us,
        )?;
        self.scalar(
            &format!("{}/period_error_max_us", paths::PLOT_TIMING),
            c.period_error_max_us,
        )
    }

    /// One wire sample of `topic` (camera frames: the JPEG as `payload`, the metadata as
    /// `attachment`). Messages that do not decode are skipped (the recorder counts them);
    /// returns whether it was drawn.
    pub fn on_wire(
        &mut self,
        topic: Topic,
        payload: &[u8],
        attachment: Option<&[u8]>,
    ) -> Result<bool, VizError> {
        fn ok<T>(m: Result<T, wire::WireError>) -> Option<T> {
            m.ok()
        }
        match topic {
            Topic::State => match ok(wire::decode::<StateMsg>(payload)) {
                Some(m) => self.state(&m).map(|()| true),
                None => Ok(false),
            },
            Topic::Anchor => match ok(wire::decode::<AnchorMsg>(payload)) {
                Some(m) => self.anchor(&m).map(|()| true),
                None => Ok(false),
            },
            Topic::CameraColor => match attachment.and_then(|a| ok(wire::decode(a))) {
                Some(meta) => self.frame(&meta, payload).map(|()| true),
                None => Ok(false),
            },
            Topic::Event => match ok(wire::decode::<EventMsg>(payload)) {
                Some(m) => self.event(&m).map(|()| true),
                None => Ok(false),
            },
            Topic::Metrics => match ok(wire::decode::<MetricsMsg>(payload)) {
                Some(m) => self.metrics(&m).map(|()| true),
                None => Ok(false),
            },
            Topic::Alive
            | Topic::CameraDepth
            | Topic::Model
            | Topic::Cmd
            | Topic::Frame
            | Topic::EStop
            | Topic::Shadow => Ok(false),
        }
    }

    /// Flushes every sink (blocking up to `timeout`) and closes the recording.
    pub fn finish(self, timeout: std::time::Duration) -> Result<VizCounts, VizError> {
        self.rec.flush_with_timeout(timeout).map_err(rr_err)?;
        Ok(self.counts)
    }
}

/// One line for the event log.
pub fn event_text(e: &EventKind) -> String {
    match e {
        EventKind::TaskStarted { task_id, part } => format!("task {task_id}: started on {part}"),
        EventKind::Phase {
            task_id,
            primitive,
            phase,
        } => format!("task {task_id}: {primitive} → {phase}"),
        EventKind::Outcome {
            task_id,
            outcome,
            duration_s,
        } => format!("task {task_id}: {outcome} after {duration_s:.1} s"),
        EventKind::Fault { code, detail } => format!("fault {code}: {detail}"),
        EventKind::ModelSwapped { version, previous } => {
            format!("model {version} swapped in (was {previous})")
        }
        EventKind::Shutdown { .. } | EventKind::Command { .. } | EventKind::Shadow { .. } => {
            e.to_string()
        }
    }
}
