//! `agile-station capture`: full-resolution colour + depth frames from a robot's camera, saved
//! as a shots folder to label (`X.png` + `X.depth.png`, and `unlabeled.json`: the COCO images
//! list with the categories, no annotations yet — what CVAT or the labeling page starts from),
//! and `camera.json`: the cell's calibration the frames came with, which `label` and `adapt`
//! read them through.

use agile_learn::fewshot::shots::{depth_name, Coco, CocoImage};
use agile_learn::fewshot::shots_camera::ShotsCamera;
use agile_shared::config::StationConfig;
use agile_shared::keyexpr::{RobotId, Topic};
use agile_shared::wire::{self, CameraFrameMeta, Command};
use agile_shared::Face;
use agile_sim::render::{DepthImage, RgbImage};
use agile_station::deploy;
use agile_station::serve::zenoh_config;
use anyhow::{bail, Context, Result};
use std::path::PathBuf;
use std::time::Duration;

/// Arguments of `capture`.
#[derive(clap::Args)]
pub struct Args {
    /// The robot id.
    #[arg(long)]
    pub(crate) robot: String,
    /// Frames to take.
    #[arg(long, default_value_t = 5)]
    pub(crate) count: usize,
    /// Output folder (created).
    #[arg(long)]
    pub(crate) out: PathBuf,
    /// Seconds between frames (move the part between them).
    #[arg(long, default_value_t = 1.0)]
    pub(crate) interval_s: f64,
    /// Simulated cells: have the cell's operator put this part (a catalog part or one of the
    /// cell's `backend.parts` files) down afresh before each frame, as a person moves a real
    /// part between frames. A real cell refuses.
    #[arg(long)]
    pub(crate) part: Option<String>,
    /// With `--part`: the face to put up — `front`, `back`, or `alternate` (front first).
    #[arg(long, value_enum, default_value_t = Faces::Alternate, requires = "part")]
    pub(crate) faces: Faces,
    /// The station TOML file (`[zenoh]`).
    #[arg(long, default_value = "configs/station.toml")]
    pub(crate) config: PathBuf,
}

/// Which face `--part` puts up.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum Faces {
    /// Front up in every frame.
    Front,
    /// Back up in every frame.
    Back,
    /// Front, Back, Front, …: both faces among the shots.
    Alternate,
}

impl Faces {
    fn nth(self, i: usize) -> Face {
        match self {
            Faces::Front => Face::Front,
            Faces::Back => Face::Back,
            Faces::Alternate if i.is_multiple_of(2) => Face::Front,
            Faces::Alternate => Face::Back,
        }
    }
}

pub fn run(a: &Args) -> Result<()> {
    if a.count == 0 {
        bail!("--count must be at least 1");
    }
    let cfg = StationConfig::load(&a.config)?;
    let robot = RobotId::new(a.robot.clone()).map_err(|e| anyhow::anyhow!("--robot: {e}"))?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .context("starting the tokio runtime")?;
    let images = rt.block_on(async {
        let session = zenoh::open(zenoh_config(&cfg.zenoh)?)
            .await
            .map_err(|e| anyhow::anyhow!("opening zenoh: {e}"))?;
        let mut images = Vec::new();
        let mut camera_written = false;
        for i in 0..a.count {
            if let Some(part) = &a.part {
                let face = a.faces.nth(i);
                let place = Command::PlacePart {
                    part: part.clone(),
                    face: Some(face),
                };
                let reply = deploy::command(&cfg.zenoh, &robot, place, Duration::from_secs(5))
                    .await
                    .with_context(|| format!("asking {robot} to put {part} down"))?;
                if !reply.ok {
                    bail!("{robot} refused to put {part} down: {}", reply.detail);
                }
                // The camera's next frames show the part where it now lies; a frame rendered
                // before the put-down may still be in flight, so wait past it.
                tokio::time::sleep(Duration::from_secs_f64(a.interval_s.max(0.3))).await;
            } else if i > 0 {
                tokio::time::sleep(Duration::from_secs_f64(a.interval_s.max(0.0))).await;
            }
            let (color, depth, meta) = frame(&session, &robot).await?;
            if !camera_written {
                match ShotsCamera::from_meta(&meta) {
                    Some(c) => {
                        c.write(&a.out)?;
                        camera_written = true;
                    }
                    None => tracing::warn!(
                        "{robot}'s frames carry no camera pose (an older edge): no camera.json, \
                         `adapt` will assume the simulator's camera"
                    ),
                }
            }
            let file = format!("frame-{i:03}.png");
            color
                .save_png(&a.out.join(&file))
                .with_context(|| format!("writing {file}"))?;
            depth
                .save_png(&a.out.join(depth_name(&file)))
                .with_context(|| format!("writing the depth of {file}"))?;
            println!("{}/{}: {}", i + 1, a.count, a.out.join(&file).display());
            images.push(CocoImage {
                id: i as u64 + 1,
                file_name: file,
                width: color.width,
                height: color.height,
            });
        }
        if let Err(e) = session.close().await {
            tracing::warn!("closing the zenoh session: {e}");
        }
        anyhow::Ok(images)
    })?;
    let coco = Coco::with_face_categories(images);
    let path = a.out.join("unlabeled.json");
    std::fs::write(&path, serde_json::to_vec_pretty(&coco)?)
        .with_context(|| format!("writing {}", path.display()))?;
    println!(
        "wrote {} frames and {}; label them (front/back, one anchor each) into labels.json",
        a.count,
        path.display()
    );
    Ok(())
}

/// One colour + depth frame from `robot`'s `frame` queryable, and the colour's metadata.
async fn frame(
    session: &zenoh::Session,
    robot: &RobotId,
) -> Result<(RgbImage, DepthImage, CameraFrameMeta)> {
    let key = robot.key(Topic::Frame);
    // Two replies on one key: without this, Zenoh keeps only the latest.
    let replies = session
        .get(&key)
        .consolidation(zenoh::query::ConsolidationMode::None)
        .timeout(Duration::from_secs(6))
        .await
        .map_err(|e| anyhow::anyhow!("querying {key}: {e}"))?;
    let (mut color, mut depth, mut color_meta) = (None, None, None);
    while let Ok(r) = replies.recv_async().await {
        let sample = match r.into_result() {
            Ok(s) => s,
            Err(e) => bail!(
                "{key}: {}",
                String::from_utf8_lossy(&e.payload().to_bytes())
            ),
        };
        let Some(att) = sample.attachment() else {
            bail!("{key}: a reply without its metadata attachment");
        };
        let meta: CameraFrameMeta = wire::decode(&att.to_bytes())?;
        let data = sample.payload().to_bytes();
        let (w, h) = (meta.width, meta.height);
        let px = w as usize * h as usize;
        match meta.encoding.as_str() {
            "rgb8" if data.len() == px * 3 => {
                color = Some(RgbImage {
                    width: w,
                    height: h,
                    data: data.to_vec(),
                });
                color_meta = Some(meta);
            }
            "mono16le" if data.len() == px * 2 => {
                depth = Some(DepthImage {
                    width: w,
                    height: h,
                    data: data
                        .chunks_exact(2)
                        .map(|b| u16::from_le_bytes([b[0], b[1]]))
                        .collect(),
                })
            }
            other => bail!("{key}: a {other} reply of {} bytes for {w}×{h}", data.len()),
        }
    }
    match (color, depth, color_meta) {
        (Some(c), Some(d), Some(m)) => Ok((c, d, m)),
        _ => bail!(
            "no frame from {key} within 6 s: is robot {robot} running? (`agile-station status`)"
        ),
    }
}
