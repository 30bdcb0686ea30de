//! `agile sim-show`: look at the simulated world.

use agile_shared::Face;
use agile_sim::catalog::{self, DID127_SEED};
use agile_sim::contact::{self, PivotSetup, Support};
use agile_sim::pose::PartPose;
use agile_sim::render::{Frame, Look, RgbImage};
use agile_sim::scene;
use agile_sim::workpiece::Workpiece;
use anyhow::{bail, Context, Result};
use rand::SeedableRng;
use std::path::{Path, PathBuf};

/// Arguments of `agile sim-show`.
#[derive(clap::Args)]
pub struct Args {
    /// Catalog index 0..=126 (0–74 easy, 75–126 hard).
    #[arg(long, default_value_t = 0, conflicts_with = "part_file")]
    part: usize,
    /// A part definition TOML of your own instead of a catalog part.
    #[arg(long)]
    part_file: Option<PathBuf>,
    /// Output folder (created).
    #[arg(long)]
    out: PathBuf,
    /// Seed of pose, lighting and noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Randomise lighting, colours and sensor noise as training data is.
    #[arg(long)]
    randomize: bool,
    /// Catalog seed.
    #[arg(long, default_value_t = DID127_SEED)]
    catalog_seed: u64,
}

pub fn run(args: &Args) -> Result<()> {
    let (part, hard, split) = if let Some(f) = &args.part_file {
        let p = Workpiece::load(f).with_context(|| format!("loading part file {}", f.display()))?;
        let hard = p.hard_reasons();
        (p, hard, None)
    } else {
        let cat = catalog::did127(args.catalog_seed).context("generating DID-127-sim")?;
        let n = cat.len();
        let Some(entry) = cat.into_iter().nth(args.part) else {
            bail!(
                "--part {} is out of range: the catalog has parts 0..={}",
                args.part,
                n - 1
            );
        };
        (entry.part, entry.hard, Some(entry.split))
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating output folder {}", args.out.display()))?;
    let renderer = scene::cell_renderer();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(args.seed);
    let base = scene::random_pose(&mut rng, Some(Face::Front));
    let mut report = serde_json::json!({
        "part": part.name(),
        "family": part.def.family,
        "hard_reasons": hard,
        "split": split,
        "thickness_mm": part.def.thickness_mm,
        "mass_kg": part.def.mass_kg,
        "friction_table": part.def.friction_table,
        "min_width_mm": part.min_width.0,
        "frames": {},
    });
    for face in [Face::Front, Face::Back] {
        let pose = PartPose { face, ..base };
        let look = if args.randomize {
            Look::randomized(&mut rng)
        } else {
            Look::default()
        };
        let t0 = std::time::Instant::now();
        let frame = renderer.render(&part, &pose, &look, &mut rng);
        let render_ms = t0.elapsed().as_secs_f64() * 1e3;
        let tag = match face {
            Face::Front => "front",
            Face::Back => "back",
        };
        write_frame(&args.out, tag, &frame)?;
        let t = &frame.truth;
        report["frames"][tag] = serde_json::json!({
            "pose": t.pose,
            "anchor_px": t.anchor_px,
            "centroid_px": t.centroid_px,
            "rim_px": t.rim_px,
            "rim_world_m": [t.rim_world.x, t.rim_world.y, t.rim_world.z],
            "rim_tangent_world": [t.rim_tangent_world.x, t.rim_tangent_world.y, t.rim_tangent_world.z],
            "mask_pixels": t.mask_pixels,
            "fully_visible": t.fully_visible,
            "render_ms": render_ms,
        });
    }
    // What the contact model says about flipping this part at its rim anchor.
    let rim = part.rim_candidates().first().copied().unwrap_or(0);
    let setup = PivotSetup::for_part(&part, rim, 100.0, 20f64.to_radians());
    let end = setup.balance_angle_rad() + 15f64.to_radians();
    for (name, support) in [
        ("pivot_on_table", Support::Table),
        ("aerial_flip", Support::Aerial),
    ] {
        let r = contact::rotate(&setup, support, end, 91);
        report["flip"][name] = serde_json::json!({
            "feasible": r.feasible(),
            "failure": r.failure.map(|f| format!("{f:?}")),
            "max_friction_use": finite_or_null(r.max_friction_use),
            "max_grasp_load": r.max_grasp_load,
            "max_wrist_torque_nm": r.max_wrist_torque_nm,
        });
    }
    let json_path = args.out.join("truth.json");
    std::fs::write(&json_path, serde_json::to_vec_pretty(&report)?)
        .with_context(|| format!("writing {}", json_path.display()))?;
    println!("{}", serde_json::to_string_pretty(&report)?);
    println!("wrote {}", args.out.display());
    Ok(())
}

fn finite_or_null(v: f64) -> serde_json::Value {
    if v.is_finite() {
        v.into()
    } else {
        serde_json::Value::Null
    }
}

fn write_frame(dir: &Path, tag: &str, f: &Frame) -> Result<()> {
    let save = |img: &RgbImage, name: &str| -> Result<()> {
        let p = dir.join(format!("{name}_{tag}.png"));
        img.save_png(&p)
            .with_context(|| format!("writing {}", p.display()))
    };
    save(&f.color, "color")?;
    let dp = dir.join(format!("depth_{tag}.png"));
    f.depth
        .save_png(&dp)
        .with_context(|| format!("writing {}", dp.display()))?;
    let valid: Vec<u16> = f.depth.data.iter().copied().filter(|&d| d > 0).collect();
    let near = valid.iter().copied().min().unwrap_or(0);
    let far = valid.iter().copied().max().unwrap_or(1);
    save(&f.depth.visualize(near, far), "depth_vis")?;
    let mut overlay = f.color.clone();
    for (i, &m) in f.truth.mask.iter().enumerate() {
        if m != 0 {
            let px = &mut overlay.data[i * 3..i * 3 + 3];
            px[1] = px[1].saturating_add(60);
        }
    }
    let t = &f.truth;
    overlay.cross(t.centroid_px[0], t.centroid_px[1], 7, [255, 40, 40]);
    overlay.ring(t.rim_px[0], t.rim_px[1], 7.0, [40, 120, 255]);
    let tan = t.rim_tangent_world;
    overlay.line(
        t.rim_px[0] - 20.0 * tan.x,
        t.rim_px[1] + 20.0 * tan.y,
        t.rim_px[0] + 20.0 * tan.x,
        t.rim_px[1] - 20.0 * tan.y,
        [40, 120, 255],
    );
    overlay.ring(t.anchor_px[0], t.anchor_px[1], 11.0, [255, 255, 0]);
    save(&overlay, "overlay")
}
