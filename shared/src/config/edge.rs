//! `configs/edge.toml`: the edge agent.

use super::{
    in_range, load_toml, parse_toml, BackendConfig, ConfigError, Invalid, PrimitivesConfig,
    TaskConfig, ZenohConfig,
};
use crate::keyexpr::RobotId;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The whole edge configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EdgeConfig {
    /// Robot id used in every key expression.
    pub robot_id: String,
    /// `[control]`.
    pub control: ControlConfig,
    /// `[perception]`.
    pub perception: PerceptionConfig,
    /// `[watchdog]`.
    pub watchdog: WatchdogConfig,
    /// `[safety]`.
    pub safety: SafetyConfig,
    /// `[primitives]`.
    pub primitives: PrimitivesConfig,
    /// `[task]`.
    pub task: TaskConfig,
    /// `[telemetry]`.
    pub telemetry: TelemetryConfig,
    /// `[zenoh]`.
    pub zenoh: ZenohConfig,
    /// `[backend]`.
    pub backend: BackendConfig,
    /// `[deploy]`.
    pub deploy: DeployConfig,
    /// `[camera]`.
    pub camera: CellCameraConfig,
}

impl Default for EdgeConfig {
    fn default() -> Self {
        Self {
            robot_id: "cell-1".into(),
            control: ControlConfig::default(),
            perception: PerceptionConfig::default(),
            watchdog: WatchdogConfig::default(),
            safety: SafetyConfig::default(),
            primitives: PrimitivesConfig::default(),
            task: TaskConfig::default(),
            telemetry: TelemetryConfig::default(),
            zenoh: ZenohConfig::default(),
            backend: BackendConfig::default(),
            deploy: DeployConfig::default(),
            camera: CellCameraConfig::default(),
        }
    }
}

/// `[control]`: the servo loop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControlConfig {
    /// Loop rate (Hz), 1..=500 (500 is the UR e-Series RTDE rate).
    pub rate_hz: f64,
    /// servoJ lookahead time (s), UR's range 0.03..=0.2.
    pub servo_lookahead_s: f64,
    /// servoJ proportional gain, UR's range 100..=2000.
    pub servo_gain: f64,
    /// SCHED_FIFO priority for the loop thread (1..=99), when permitted.
    pub realtime_priority: Option<u8>,
    /// CPU to pin the loop thread to.
    pub cpu_affinity: Option<usize>,
    /// Spin on the clock this long before each deadline instead of sleeping through it (µs),
    /// 0..=5000: trades that much CPU per cycle for wake-ups on time.
    pub spin_us: f64,
    /// Lock the process's memory (`mlockall`) so the loop never waits on a page fault.
    pub lock_memory: bool,
    /// Run perception and control in one loop (the ablation), instead of two streams.
    pub synchronous: bool,
    /// How far a control cycle moves the task along its trajectory: one control period
    /// (`nominal`, the default), or the time since the previous cycle (`elapsed`), as a naive
    /// synchronous controller commands where the trajectory should be now after a stall.
    pub task_clock: TaskClock,
}

/// How a control cycle advances the task's trajectory time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskClock {
    /// One control period per executed cycle: a stalled loop moves slower, never jumps.
    #[default]
    Nominal,
    /// The time since the previous cycle: after a stall the next target is where the
    /// trajectory should be by the clock, a jump the servo has to take in one period.
    Elapsed,
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            rate_hz: 50.0,
            servo_lookahead_s: 0.1,
            servo_gain: 300.0,
            realtime_priority: None,
            cpu_affinity: None,
            spin_us: 200.0,
            lock_memory: true,
            synchronous: false,
            task_clock: TaskClock::Nominal,
        }
    }
}

/// Where inference runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ExecutionProvider {
    /// ONNX Runtime CPU provider.
    #[default]
    Cpu,
    /// CUDA (Jetson); falls back to the CPU, saying why.
    Cuda,
    /// TensorRT (Jetson); falls back to CUDA, then the CPU, saying why.
    Tensorrt,
}

/// Where a Back (rim) anchor is taken from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RimAnchor {
    /// The model's pixel as decoded.
    Model,
    /// The outline's corner farthest from the centroid (ties nearest the robot, as the
    /// protocol labels it), measured on the depth mask the model's anchor seeds (edge/src/perception/geometry.rs).
    #[default]
    Outline,
    /// Of the outline's tied farthest corners, the one nearest the model's pixel.
    Snap,
    /// The segmented centroid, as for a Front part: the "× Center" ablation of the paper's
    /// Table V (a Back part flipped about its middle instead of its rim).
    Centroid,
}

/// Where a Front (centroid) anchor is taken from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrontAnchor {
    /// The model's pixel as decoded, deprojected on the depth around it.
    Model,
    /// The centroid of the part's top as segmented from depth, the mask the model's anchor
    /// seeds (edge/src/perception/geometry.rs): the protocol's Front anchor, measured.
    #[default]
    Centroid,
}

/// Views of each frame the face head decides Front/Back on unless configured: the frame and its
/// three mirrors (docs/perception.md: the fewest misreads on unseen parts, for three runs of the
/// pruned face head, T_inf p99 7.5 ms on a 2-core CPU).
pub const DEFAULT_FACE_VIEWS: usize = 4;

/// The most views the face head can be asked on: the frame and its three mirrors.
pub const MAX_FACE_VIEWS: usize = 4;

/// `[perception]`: the anchor model stream.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PerceptionConfig {
    /// Stream rate (Hz).
    pub rate_hz: f64,
    /// Soft-sync tolerance ε_sync (ms).
    pub sync_eps_ms: f64,
    /// Detections below this confidence are "no anchor".
    pub min_confidence: f64,
    /// The ONNX model.
    pub model: PathBuf,
    /// ONNX Runtime intra-op threads.
    pub threads: usize,
    /// Execution provider asked for; `tensorrt` falls back to `cuda`, then `cpu`, each step
    /// logged with its reason, and what runs is reported in `metrics`.
    pub execution_provider: ExecutionProvider,
    /// TensorRT's engine and timing cache folder (an engine takes seconds to minutes to build;
    /// cached, the next start takes it from here). Absent: no cache.
    pub tensorrt_cache_dir: Option<PathBuf>,
    /// In virtual time, deliver each inference this long after its capture (ms) instead of
    /// after the measured T_inf: how a slower accelerator is emulated in the benchmark.
    pub virtual_latency_ms: Option<f64>,
    /// With `virtual_latency_ms`, each inference's latency varies by a normal draw of this
    /// standard deviation (ms), cut at ±3σ and at zero: a latency profile such as 125 ± 12 ms.
    pub virtual_latency_jitter_ms: Option<f64>,
    /// Where a Back anchor is taken from: the model's pixel, or the depth outline's farthest
    /// corner that the model's anchor points at (docs/perception.md measures both).
    pub rim_anchor: RimAnchor,
    /// Where a Front anchor is taken from: the model's pixel, or the segmented centroid of the
    /// part the model's anchor points at (docs/perception.md measures both).
    pub front_anchor: FrontAnchor,
    /// Draw the outline a Back anchor is measured on from the colour image where the part's
    /// top and the table differ in colour, near the depth mask's edge (the colour frame must be
    /// registered to depth, as a RealSense's aligned streams are); `false` keeps the depth
    /// mask's outline (docs/perception.md measures both).
    pub outline_colour: bool,
    /// Views of each frame the face head decides Front/Back on, averaging its logits: 1 (the
    /// frame alone), 2 (and its half turn) up to 4 (and both single mirrors). Each view is one
    /// more inference (docs/perception.md measures the trade).
    pub face_views: usize,
    /// Decide Front/Back by the shots' face memory when the model carries one (few-shot
    /// adaptation writes it when, on the shots, it reads the faces better than the model);
    /// `false` leaves the decision to the model (docs/fewshot.md measures both).
    pub face_memory: bool,
}

impl Default for PerceptionConfig {
    fn default() -> Self {
        Self {
            rate_hz: 10.0,
            sync_eps_ms: 10.0,
            min_confidence: 0.15,
            model: PathBuf::from("models/anchor-base.onnx"),
            threads: 1,
            execution_provider: ExecutionProvider::Cpu,
            tensorrt_cache_dir: None,
            virtual_latency_ms: None,
            virtual_latency_jitter_ms: None,
            rim_anchor: RimAnchor::Outline,
            front_anchor: FrontAnchor::Centroid,
            outline_colour: true,
            face_views: DEFAULT_FACE_VIEWS,
            face_memory: true,
        }
    }
}

/// `[watchdog]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WatchdogConfig {
    /// Perception older than this holds the arm (ms).
    pub max_perception_age_ms: f64,
}

impl Default for WatchdogConfig {
    fn default() -> Self {
        Self {
            max_perception_age_ms: 300.0,
        }
    }
}

/// `[safety]`: checks every commanded pose passes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SafetyConfig {
    /// Workspace box lower corner `[x, y, z]` (m, base frame) the TCP must stay in.
    pub workspace_min_m: [f64; 3],
    /// Workspace box upper corner (m).
    pub workspace_max_m: [f64; 3],
    /// Maximum TCP speed (m/s).
    pub max_tcp_speed_m_s: f64,
    /// Minimum Yoshikawa manipulability.
    pub min_manipulability: f64,
    /// How far below the table plane (`primitives.table_z_m`) a pad corner or a held part's
    /// lowest point may be commanded (m): a plan that goes deeper is refused with the fault
    /// `table_plane` before it moves, and so is any servo command, whatever perception said.
    /// Half the judge's 2 mm penetration tolerance; a pivot's contact line sits at 0.
    pub table_margin_m: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self {
            workspace_min_m: [0.15, -0.45, -0.005],
            workspace_max_m: [0.80, 0.45, 0.60],
            max_tcp_speed_m_s: 0.5,
            min_manipulability: 0.005,
            table_margin_m: 0.001,
        }
    }
}

/// `[telemetry]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TelemetryConfig {
    /// JPEG colour frames published per second (0 = none).
    pub camera_jpeg_hz: f64,
    /// JPEG quality 1..=100.
    pub jpeg_quality: u8,
    /// With each JPEG colour frame, publish its depth frame too (16-bit PNG on
    /// `camera/depth`), so that a recording can be replayed through another model
    /// (`agile-station replay F.mcap --model V`). Off by default: ~0.1–0.3 MB per frame.
    pub camera_depth: bool,
    /// Every how many control cycles a state is published (1 = every cycle). At 500 Hz a
    /// station that only watches may want 10 (50 Hz); MCAP then records what was published.
    pub state_decimation: u32,
}

impl Default for TelemetryConfig {
    fn default() -> Self {
        Self {
            camera_jpeg_hz: 2.0,
            jpeg_quality: 80,
            camera_depth: false,
            state_decimation: 1,
        }
    }
}

/// `[camera]`: the cell's own calibration of its camera, where it overrides what the camera
/// driver reports (a networked camera node's frame metadata, a RealSense's factory
/// intrinsics with no extrinsics). `agile-edge calibrate --write` fills it in.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CellCameraConfig {
    /// The camera's pose in the arm's base frame (hand-eye calibration): position (m) and unit
    /// quaternion `[x, y, z, w]`. Absent: the driver's.
    pub base_from_camera: Option<PoseConfig>,
    /// The table's top in the base frame, `z = dz_dx · x + dz_dy · y + z0_m` (from `agile-edge
    /// calibrate`'s fit to the depth): part heights are measured from it. Absent: the base's
    /// z = 0 plane.
    pub table: Option<TableConfig>,
}

/// `[camera] table`: a plane in the base frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableConfig {
    /// Height where the plane crosses the base's z axis (m).
    pub z0_m: f64,
    /// Rise per metre along the base's x.
    pub dz_dx: f64,
    /// Rise per metre along the base's y.
    pub dz_dy: f64,
}

/// A rigid pose in a config file: position (m) and unit quaternion `[x, y, z, w]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseConfig {
    /// Position (m).
    pub position_m: [f64; 3],
    /// Orientation quaternion, `[x, y, z, w]`.
    pub orientation_xyzw: [f64; 4],
}

impl From<&nalgebra::Isometry3<f64>> for PoseConfig {
    fn from(iso: &nalgebra::Isometry3<f64>) -> Self {
        let p = crate::wire::Pose::from(iso);
        Self {
            position_m: p.position_m,
            orientation_xyzw: p.orientation_xyzw,
        }
    }
}

impl CellCameraConfig {
    /// The camera pose to use, checked: finite, the quaternion a rotation (unit norm within
    /// 1e-3; normalised).
    pub fn base_from_camera(&self) -> Result<Option<nalgebra::Isometry3<f64>>, Invalid> {
        let Some(p) = &self.base_from_camera else {
            return Ok(None);
        };
        let pose = crate::wire::Pose {
            position_m: p.position_m,
            orientation_xyzw: p.orientation_xyzw,
        };
        match pose.check() {
            Ok(()) => Ok(Some(pose.to_isometry())),
            Err(crate::wire::PoseProblem::Position) => Err(Invalid::new(
                "camera.base_from_camera.position_m",
                format!("must be finite metres (got {:?})", p.position_m),
            )),
            Err(crate::wire::PoseProblem::Rotation { norm }) => Err(Invalid::new(
                "camera.base_from_camera.orientation_xyzw",
                format!(
                    "{:?} is not a rotation: a unit quaternion [x, y, z, w] has norm 1 (got {norm:.4})",
                    p.orientation_xyzw
                ),
            )),
        }
    }
}

/// `[deploy]`: which models this robot accepts over its `model` queryable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DeployConfig {
    /// ed25519 public keys (64 hex digits) of the stations whose signed models this robot runs
    /// (`agile-station key` prints a station's). Empty: every deployment is refused.
    pub trusted_station_keys: Vec<String>,
    /// Largest model file accepted (MiB).
    pub max_model_mib: f64,
    /// How long a deployment waits for the perception stream to take the new model (ms).
    pub swap_timeout_ms: u64,
    /// `[deploy.shadow]`: the rule a model pushed in shadow is promoted or rolled back by.
    pub shadow: super::ShadowConfig,
}

impl Default for DeployConfig {
    fn default() -> Self {
        Self {
            trusted_station_keys: Vec::new(),
            max_model_mib: 64.0,
            swap_timeout_ms: 3000,
            shadow: super::ShadowConfig::default(),
        }
    }
}

impl DeployConfig {
    /// The trusted keys, parsed.
    pub fn trusted_keys(&self) -> Result<Vec<crate::signing::PublicKey>, Invalid> {
        self.trusted_station_keys
            .iter()
            .enumerate()
            .map(|(i, k)| {
                crate::signing::PublicKey::from_hex(k).map_err(|e| {
                    Invalid::new(&format!("deploy.trusted_station_keys[{i}]"), e.to_string())
                })
            })
            .collect()
    }
}

impl EdgeConfig {
    /// Loads and validates `path`.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        load_toml(path, Self::validate)
    }

    /// Loads `path` with `--set` overrides applied before parsing and validation.
    pub fn load_with(path: &Path, overrides: &[super::Override]) -> Result<Self, ConfigError> {
        super::load_toml_with(path, overrides, Self::validate)
    }

    /// The defaults with `--set` overrides applied, validated (`origin` names them in errors).
    pub fn defaults_with(
        origin: &Path,
        overrides: &[super::Override],
    ) -> Result<Self, ConfigError> {
        super::parse_toml_with("", origin, overrides, Self::validate)
    }

    /// Parses and validates TOML text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &Path) -> Result<Self, ConfigError> {
        parse_toml(text, origin, Self::validate)
    }

    /// The validated robot id.
    pub fn robot(&self) -> Result<RobotId, Invalid> {
        RobotId::new(self.robot_id.clone()).map_err(|e| Invalid::new("robot_id", e.to_string()))
    }

    /// Checks every value's range; the error names the key path and the value.
    pub fn validate(&self) -> Result<(), Invalid> {
        self.robot()?;
        let c = &self.control;
        in_range("control.rate_hz", c.rate_hz, 1.0, 500.0)?;
        in_range("control.servo_lookahead_s", c.servo_lookahead_s, 0.03, 0.2)?;
        in_range("control.servo_gain", c.servo_gain, 100.0, 2000.0)?;
        in_range("control.spin_us", c.spin_us, 0.0, 5000.0)?;
        if c.spin_us * 1e-6 * c.rate_hz > 0.5 {
            return Err(Invalid::new(
                "control.spin_us",
                format!(
                    "spinning {} µs per cycle at {} Hz would take over half a core",
                    c.spin_us, c.rate_hz
                ),
            ));
        }
        if let Some(p) = c.realtime_priority {
            in_range("control.realtime_priority", f64::from(p), 1.0, 99.0)?;
        }
        let p = &self.perception;
        in_range("perception.rate_hz", p.rate_hz, 0.1, 60.0)?;
        if p.rate_hz > c.rate_hz {
            return Err(Invalid::new(
                "perception.rate_hz",
                format!(
                    "must not exceed control.rate_hz ({} > {})",
                    p.rate_hz, c.rate_hz
                ),
            ));
        }
        in_range("perception.sync_eps_ms", p.sync_eps_ms, 0.1, 100.0)?;
        in_range("perception.min_confidence", p.min_confidence, 0.0, 1.0)?;
        in_range(
            "perception.face_views",
            p.face_views as f64,
            1.0,
            MAX_FACE_VIEWS as f64,
        )?;
        in_range("perception.threads", p.threads as f64, 1.0, 64.0)?;
        if let Some(l) = p.virtual_latency_ms {
            in_range("perception.virtual_latency_ms", l, 0.0, 5000.0)?;
        }
        if let Some(j) = p.virtual_latency_jitter_ms {
            in_range("perception.virtual_latency_jitter_ms", j, 0.0, 1000.0)?;
            if p.virtual_latency_ms.is_none() {
                return Err(Invalid::new(
                    "perception.virtual_latency_jitter_ms",
                    "varies perception.virtual_latency_ms, which is not set",
                ));
            }
        }
        if p.model.as_os_str().is_empty() {
            return Err(Invalid::new("perception.model", "must name an .onnx file"));
        }
        in_range(
            "watchdog.max_perception_age_ms",
            self.watchdog.max_perception_age_ms,
            1.0,
            10_000.0,
        )?;
        let s = &self.safety;
        for i in 0..3 {
            if !(s.workspace_min_m[i].is_finite()
                && s.workspace_max_m[i].is_finite()
                && s.workspace_min_m[i] < s.workspace_max_m[i])
            {
                return Err(Invalid::new(
                    &format!("safety.workspace_min_m[{i}]"),
                    format!(
                        "must be finite and below safety.workspace_max_m[{i}] (got {} vs {})",
                        s.workspace_min_m[i], s.workspace_max_m[i]
                    ),
                ));
            }
        }
        in_range("safety.max_tcp_speed_m_s", s.max_tcp_speed_m_s, 0.001, 1.0)?;
        in_range("safety.min_manipulability", s.min_manipulability, 0.0, 0.1)?;
        in_range("safety.table_margin_m", s.table_margin_m, 0.0, 0.01)?;
        self.primitives.validate()?;
        self.task.validate()?;
        in_range(
            "telemetry.camera_jpeg_hz",
            self.telemetry.camera_jpeg_hz,
            0.0,
            30.0,
        )?;
        in_range(
            "telemetry.jpeg_quality",
            f64::from(self.telemetry.jpeg_quality),
            1.0,
            100.0,
        )?;
        in_range(
            "telemetry.state_decimation",
            f64::from(self.telemetry.state_decimation),
            1.0,
            500.0,
        )?;
        self.deploy.trusted_keys()?;
        self.camera.base_from_camera()?;
        if let Some(t) = &self.camera.table {
            in_range("camera.table.z0_m", t.z0_m, -0.5, 0.5)?;
            // tan 5°: a table tilted more than that is a calibration gone wrong.
            in_range("camera.table.dz_dx", t.dz_dx, -0.0875, 0.0875)?;
            in_range("camera.table.dz_dy", t.dz_dy, -0.0875, 0.0875)?;
        }
        in_range(
            "deploy.max_model_mib",
            self.deploy.max_model_mib,
            0.01,
            4096.0,
        )?;
        in_range(
            "deploy.swap_timeout_ms",
            self.deploy.swap_timeout_ms as f64,
            10.0,
            60_000.0,
        )?;
        self.deploy.shadow.validate()?;
        self.backend.validate()?;
        self.zenoh.validate("zenoh")
    }
}
