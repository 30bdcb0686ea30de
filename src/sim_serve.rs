//! `agile sim-serve`: the simulated cell as a separate process on the real protocols — the
//! UR5e controller (RTDE, script ports, dashboard), the 2F-85 (URCap socket, Modbus RTU on the
//! tool bridge), and the RGB-D camera publishing frames with its calibration over Zenoh.

use agile_shared::config::EdgeConfig;
use agile_shared::kinematics::UR5E;
use agile_shared::wire::camera::{rgbd_key, RgbdFrameMeta};
use agile_shared::wire::{self, Header, Pose};
use agile_sim::catalog::{did127, Split, DID127_SEED};
use agile_sim::controller::core::Identity;
use agile_sim::controller::{catalog_world, ControllerHandle, Ports};
use agile_sim::render::Look;
use agile_sim::scene::{cell_renderer, draw_episode, random_pose};
use agile_sim::world::World;
use anyhow::{Context, Result};
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::net::IpAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use zenoh::Wait;

/// Arguments of `sim-serve`.
#[derive(clap::Args)]
pub struct Args {
    /// Address the controller's ports bind (UR's port numbers: 30004, 30002, 30003, 29999,
    /// 63352, 54321).
    #[arg(long, default_value = "127.0.0.1")]
    ip: IpAddr,
    /// Edge config whose `task.home_q_rad` is where the arm starts.
    #[arg(long, default_value = "configs/edge.toml")]
    config: PathBuf,
    /// Seed of the part on the table and its pose.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Controller rate (Hz): 500 (e-Series) or 125 (CB3).
    #[arg(long, default_value_t = 500.0)]
    rate_hz: f64,
    /// Software version the controller reports (5.x e-Series, 3.x CB3).
    #[arg(long, default_value = "5.11.1.108318")]
    version: String,
    /// Seconds a protective stop must last before the dashboard may unlock it.
    #[arg(long, default_value_t = 5.0)]
    unlock_delay_s: f64,
    /// Zenoh endpoint the camera publishes on (an edge's `backend.camera.connect`).
    #[arg(long, default_value = "tcp/127.0.0.1:7460")]
    camera_listen: String,
    /// Camera id: frames go to agile/camera/<id>/rgbd.
    #[arg(long, default_value = "cell-camera")]
    camera_id: String,
    /// Camera frame rate (Hz).
    #[arg(long, default_value_t = 10.0)]
    camera_hz: f64,
    /// Set the cell up as episode N of `agile-edge`'s `episodes` example with `--seed` (the
    /// same part, start pose and lighting), instead of a catalog part drawn by `--seed`.
    #[arg(long)]
    episode: Option<usize>,
    /// Put your own part on the table instead (a part TOML file), at a pose drawn by `--seed`.
    #[arg(long, conflicts_with = "episode")]
    part_file: Option<PathBuf>,
    /// The catalog split episodes are drawn from.
    #[arg(long, value_enum, default_value_t = SplitArg::HeldOut)]
    split: SplitArg,
    /// Mount the default calibration board (9 × 6 corners of 20 mm) on the tool, 20 mm beyond
    /// the TCP, for `agile-edge calibrate` through the real drivers; the camera draws it.
    #[arg(long)]
    calibration_board: bool,
    /// Stop after this many seconds (default: until Ctrl-C / SIGTERM).
    #[arg(long)]
    duration_s: Option<f64>,
}

/// A catalog split.
#[derive(Clone, Copy, clap::ValueEnum)]
enum SplitArg {
    /// Parts never trained on.
    HeldOut,
    /// Training parts.
    Train,
}

/// The world, the camera's look and its noise seed: episode `i` of `seed`, or a catalog part.
fn cell(a: &Args, home_q: [f64; 6]) -> Result<(World, Look, u64)> {
    if let Some(f) = &a.part_file {
        let files = agile_sim::part_files::load_beside_catalog(&[f.display().to_string()])
            .context("--part-file")?;
        let part = files
            .workpieces()
            .into_iter()
            .next()
            .with_context(|| format!("--part-file {}: no such file", f.display()))?;
        let mut rng = ChaCha8Rng::seed_from_u64(a.seed);
        let pose = random_pose(&mut rng, None);
        return Ok((
            World::new(UR5E, home_q, part, pose),
            Look::default(),
            a.seed ^ 0xCA3E_4A00,
        ));
    }
    let Some(i) = a.episode else {
        return Ok((
            catalog_world(home_q, a.seed)?,
            Look::default(),
            a.seed ^ 0xCA3E_4A00,
        ));
    };
    let split = match a.split {
        SplitArg::HeldOut => Split::HeldOut,
        SplitArg::Train => Split::Train,
    };
    let parts: Vec<_> = did127(DID127_SEED)?
        .into_iter()
        .filter(|p| p.split == split)
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(a.seed);
    let mut draw = None;
    for _ in 0..=i {
        draw = draw_episode(&mut rng, &parts, None);
    }
    let d = draw.context("the split has no parts")?;
    Ok((World::new(UR5E, home_q, d.part, d.pose), d.look, d.seed))
}

fn version(s: &str) -> Result<[u32; 4]> {
    let parts: Vec<u32> = s
        .split('.')
        .map(str::parse)
        .collect::<Result<_, _>>()
        .with_context(|| format!("--version {s}: expected four numbers, 5.11.1.108318"))?;
    parts
        .try_into()
        .map_err(|_| anyhow::anyhow!("--version {s}: expected four numbers, 5.11.1.108318"))
}

/// Runs `agile sim-serve`.
pub fn run(a: &Args) -> Result<()> {
    anyhow::ensure!(
        a.rate_hz == 500.0 || a.rate_hz == 125.0,
        "--rate-hz {}: a UR controller runs at 500 (e-Series) or 125 (CB3)",
        a.rate_hz
    );
    anyhow::ensure!(
        a.camera_hz > 0.0 && a.camera_hz <= 60.0,
        "--camera-hz {}: 0 < hz <= 60",
        a.camera_hz
    );
    let cfg = EdgeConfig::load(&a.config)?;
    let (mut world, look, noise_seed) = cell(a, cfg.task.home_q_rad)?;
    if a.calibration_board {
        let board = agile_vision::calib::Board::default();
        world.mount_board(Some((
            board,
            agile_edge::calibrate::plan::mounted_by_hand(&board, 0.02),
        )));
        tracing::info!("calibration board mounted on the tool");
    }
    let identity = Identity {
        version: version(&a.version)?,
        rate_hz: a.rate_hz,
        unlock_delay_s: a.unlock_delay_s,
        ..Identity::default()
    };
    let ctl = Arc::new(ControllerHandle::spawn(
        world,
        identity,
        Ports::standard(a.ip),
    )?);
    let p = ctl.ports();
    tracing::info!(
        "simulated UR5e: RTDE {}, script {} / {}, dashboard {}, gripper socket {}, gripper \
         Modbus {}",
        p.rtde,
        p.script,
        p.realtime_script,
        p.dashboard,
        p.gripper,
        p.gripper_modbus
    );
    tracing::info!("on the table: {}", ctl.part_line());
    let key = rgbd_key(&a.camera_id)?;
    let mut z = zenoh::Config::default();
    let set = |z: &mut zenoh::Config, k: &str, v: String| {
        z.insert_json5(k, &v)
            .map_err(|e| anyhow::anyhow!("zenoh config {k}: {e}"))
    };
    set(&mut z, "mode", r#""peer""#.into())?;
    set(
        &mut z,
        "listen/endpoints",
        format!(r#"["{}"]"#, a.camera_listen),
    )?;
    set(&mut z, "scouting/multicast/enabled", "false".into())?;
    let session = zenoh::open(z)
        .wait()
        .map_err(|e| anyhow::anyhow!("opening the camera's zenoh session: {e}"))?;
    tracing::info!("camera: {key} on {} at {} Hz", a.camera_listen, a.camera_hz);
    let stop = Arc::new(AtomicBool::new(false));
    let camera = {
        let (ctl, stop, hz) = (Arc::clone(&ctl), Arc::clone(&stop), a.camera_hz);
        std::thread::spawn(move || {
            publish_frames(&ctl, &session, &key, hz, look, noise_seed, &stop)
        })
    };
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    let why = rt.block_on(agile_shared::cli::until_stopped(a.duration_s));
    tracing::info!("stopping: {why:?}");
    stop.store(true, Ordering::Release);
    let _ = camera.join();
    Ok(())
}

/// Renders the resting part at `hz` and publishes each frame with the calibration.
fn publish_frames(
    ctl: &ControllerHandle,
    session: &zenoh::Session,
    key: &str,
    hz: f64,
    look: Look,
    seed: u64,
    stop: &AtomicBool,
) {
    let renderer = cell_renderer();
    let cam = *renderer.camera();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let period = Duration::from_secs_f64(1.0 / hz);
    let mut next = Instant::now();
    let mut part = ctl.with_core(|c| c.world.part().clone());
    let mut seq = 0;
    let i = cam.intrinsics;
    let mut last_line = ctl.part_line();
    while !stop.load(Ordering::Acquire) {
        next += period;
        let stamp_ns = agile_edge::servo::timing::epoch_ns();
        let pose = ctl.with_core(|c| {
            if c.world.part().name() != part.name() {
                part = c.world.part().clone();
            }
            (c.world.resting_pose(), c.world.board())
        });
        let line = ctl.part_line();
        if line != last_line {
            tracing::info!("{line}");
            last_line = line;
        }
        // While the part is held the renderer has nothing to draw (it draws no arm): no frame,
        // as a camera whose view is blocked gives nothing the agent can use.
        let (pose, board) = pose;
        if let Some(pose) = pose {
            let mut f = renderer.render(&part, &pose, &look, &mut rng);
            if let Some((board, world_from_board)) = board {
                renderer.overlay_board(&mut f, &board, &world_from_board, &look, &mut rng);
            }
            let mut payload = f.color.data;
            payload.reserve(f.depth.data.len() * 2);
            for d in &f.depth.data {
                payload.extend_from_slice(&d.to_le_bytes());
            }
            let meta = RgbdFrameMeta {
                header: Header {
                    schema: 1,
                    stamp_ns,
                    seq,
                },
                width: i.width,
                height: i.height,
                color_encoding: "rgb8".into(),
                depth_encoding: "mono16le".into(),
                intrinsics: [i.fx, i.fy, i.cx, i.cy],
                depth_unit_m: i.depth_unit_m,
                base_from_camera: Pose::from(&cam.world_from_camera),
            };
            match wire::encode(&meta) {
                Ok(att) => {
                    if let Err(e) = session.put(key, payload).attachment(att).wait() {
                        tracing::warn!("camera: publishing: {e}");
                    }
                    seq += 1;
                }
                Err(e) => tracing::error!("camera: {e}"),
            }
        }
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
}
