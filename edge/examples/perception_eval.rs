//! Perception on DID-127-sim held-out parts (never trained on), through ONNX Runtime exactly as
//! the edge runs it: Front/Back accuracy, anchor pixel error, miss rate (easy and hard apart),
//! inference latency T_inf p50/p99 and the process RSS with the model loaded.
//!
//! `cargo run -p agile-edge --example perception_eval -- --help` lists the flags. `--split` is
//! `held-out` (the measurement), `train` (training parts at unseen poses and looks: the
//! calibration set for the confidence threshold) or `catalog-<seed>` (every part of another
//! generated catalog: unseen parts to choose models on, when training used extra catalogs —
//! `train-base --extra-catalogs` takes seeds 128 on, so pick one far from them). The perception
//! stage is configured from the edge's `[perception]` defaults with `--set` overrides
//! (`perception.face_views`, `perception.rim_anchor`, `perception.outline_colour`,
//! `perception.front_anchor`, `perception.min_confidence`), validated as in a config file.

use agile_edge::perception::{AnchorModel, Perception, SessionSettings};
use agile_shared::config::{EdgeConfig, Override};
use agile_sim::catalog::{did127, Split, DID127_SEED};
use agile_sim::render::Look;
use agile_sim::scene::{cell_camera, cell_renderer, random_pose};
use clap::Parser;
use rand::{Rng, SeedableRng};
use std::path::PathBuf;

fn rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmRSS:")).and_then(|l| {
                l.split_whitespace()
                    .nth(1)
                    .and_then(|v| v.parse::<f64>().ok())
            })
        })
        .map(|kb| kb / 1024.0)
        .unwrap_or(f64::NAN)
}

#[path = "common/quantile.rs"]
mod quantile;
use quantile::q;

/// "over N frames: p50 a ms, p99 b ms, max c ms" of timings `v` (ms).
fn timing(v: &mut [f64]) -> String {
    format!(
        "over {} frames: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        v.len(),
        q(v, 0.5),
        q(v, 0.99),
        q(v, 1.0)
    )
}

/// One right-class frame more than 8 px off, for `LOG_FAR=1`: the part, the true anchor, and
/// the outline vertex nearest the reported pixel with its distance from the centroid as a
/// fraction of the farthest (≥ 0.98 is the protocol's tie) and from the robot base — whether
/// the outline took another tied corner, a near-tied one, or no corner at all.
fn log_far_anchor(
    part: &agile_sim::workpiece::Workpiece,
    pose: &agile_sim::pose::PartPose,
    cam: &agile_vision::camera::MountedCamera,
    truth: &agile_sim::render::GroundTruth,
    px: [f64; 2],
    err: f64,
) {
    let o = &part.def.outline_mm;
    let d: Vec<f64> = o.iter().map(|p| p[0].hypot(p[1])).collect();
    let max = d.iter().copied().fold(0.0, f64::max);
    let t = part.thickness_m();
    let mut best: Option<(usize, f64)> = None;
    for (i, v) in o.iter().enumerate() {
        let w = pose.top_point_world(*v, t);
        if let Some(p) = cam.project_world(&w) {
            let e = (px[0] - p.x).hypot(px[1] - p.y);
            if best.is_none_or(|(_, b)| e < b) {
                best = Some((i, e));
            }
        }
    }
    let robot = |i: usize| {
        let w = pose.top_point_world(o[i], t);
        w.x.hypot(w.y)
    };
    // The label's tied corners (agile_vision::rim), the one it chose starred.
    let label = o.iter().position(|v| {
        let w = pose.top_point_world(*v, t);
        (w - truth.rim_world).norm() < 1e-9
    });
    let ties: Vec<String> = truth
        .rim_ties
        .iter()
        .map(|&i| {
            let star = if Some(i) == label { "*" } else { "" };
            format!("v{i}{star} {:.3} {:.1}mm", d[i] / max, 1000.0 * robot(i))
        })
        .collect();
    match best {
        Some((i, e)) => println!(
            "    far {:?} {} {:?} {:.1} px: reported near v{i} ({e:.1} px; {:.3} of max, {:.1} mm from base); ties [{}]; thickness {:.2} mm",
            part.def.family, part.def.name, truth.face, err, d[i] / max, 1000.0 * robot(i), ties.join(", "), part.def.thickness_mm
        ),
        None => println!("    far {} {err:.1} px: no vertex in view", part.def.name),
    }
}

/// Perception on unseen parts through ONNX Runtime, as the edge runs it.
#[derive(Parser)]
#[command(after_help = "Examples:
  cargo run -p agile-edge --example perception_eval
  cargo run -p agile-edge --example perception_eval -- --set perception.face_views=1
  cargo run -p agile-edge --example perception_eval -- --frames 150 --seed 7 --split train \\
      --set perception.min_confidence=0")]
struct Args {
    /// The ONNX anchor model.
    #[arg(long, default_value = "models/anchor-base.onnx")]
    model: PathBuf,
    /// Frames per subset (easy, hard).
    #[arg(long, default_value_t = 300)]
    frames: usize,
    /// Seed of the poses, looks and noise.
    #[arg(long, default_value_t = 2026)]
    seed: u64,
    /// `held-out`, `train` or `catalog-<seed>`.
    #[arg(long, default_value = "held-out")]
    split: String,
    /// Override a `[perception]` value, validated as in a config file. Repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<Override>,
    /// Write every frame whose face is misread to this folder as a PNG (subset, frame number,
    /// part and true face in the name).
    #[arg(long)]
    dump_wrong: Option<PathBuf>,
    /// Print every right-class frame more than 8 px off, with the outline vertex its anchor is
    /// nearest and the protocol's tied vertices.
    #[arg(long)]
    log_far: bool,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a = Args::parse();
    let model_path = a.model.display().to_string();
    let (frames, seed) = (a.frames, a.seed);
    // `catalog-<seed>`: every part of another procedurally generated catalog — unseen parts for
    // choosing between models without looking at DID-127-sim's held-out ones.
    let split_arg = a.split.as_str();
    let (catalog_seed, split) = match split_arg {
        "held-out" => (DID127_SEED, Some(Split::HeldOut)),
        "train" => (DID127_SEED, Some(Split::Train)),
        other => match other.strip_prefix("catalog-").map(str::parse::<u64>) {
            Some(Ok(s)) => (s, None),
            _ => {
                return Err(format!(
                    "--split must be held-out, train or catalog-<seed>, not {other:?}"
                )
                .into())
            }
        },
    };
    let cfg = EdgeConfig::defaults_with(std::path::Path::new("(defaults)"), &a.overrides)?;
    let p = &cfg.perception;
    let (min_confidence, rim, face_views, outline_colour, front) = (
        p.min_confidence,
        p.rim_anchor,
        p.face_views,
        p.outline_colour,
        p.front_anchor,
    );
    let rss_before = rss_mib();
    let model = AnchorModel::load(&a.model, SessionSettings::default())?;
    let rss_model = rss_mib();
    let head = if model.face_head_pruned() {
        "its own pruned graph"
    } else if model.has_face_head() {
        "the whole graph"
    } else {
        "none"
    };
    let mut perception = Perception::configured(model, cell_camera(), p);
    let catalog = did127(catalog_seed)?;
    let renderer = cell_renderer();
    let cam = cell_camera();
    let mut all_t = Vec::new();
    // The whole stage: preprocessing, inference, decoding and the depth geometry.
    let mut all_stage = Vec::new();
    // Front/Back errors per family, to see where the model is weak.
    let mut by_family: std::collections::BTreeMap<String, (usize, usize)> = Default::default();
    let mut rejections: std::collections::BTreeMap<&'static str, usize> = Default::default();
    let mut confidences = Vec::new();
    // Front/Back errors per part (wrong, frames): are the misreads spread or a few parts'?
    let mut by_part: std::collections::BTreeMap<String, (usize, usize)> = Default::default();
    let far_log = a.log_far;
    let dump = a.dump_wrong.clone();
    if let Some(d) = &dump {
        std::fs::create_dir_all(d)
            .map_err(|e| format!("--dump-wrong: cannot create {}: {e}", d.display()))?;
    }
    println!("model {model_path}; {split_arg} parts; {frames} frames per subset; seed {seed}; min confidence {min_confidence}; rim anchor {rim:?} ({}); front anchor {front:?}; face views {face_views} (mirrored views on {head})", if outline_colour { "colour outline" } else { "depth outline" });
    println!("| subset | frames | Front/Back acc | median px | p95 px | median px, any tied corner | p95 px, any | miss rate |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
    for (name, hard) in [("easy", false), ("hard", true)] {
        let parts: Vec<_> = catalog
            .iter()
            .filter(|c| split.is_none_or(|s| c.split == s) && c.is_hard() == hard)
            .map(|c| &c.part)
            .collect();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ u64::from(hard));
        let (mut right, mut wrong, mut misses) = (0usize, 0usize, 0usize);
        // Misreads by true face: is the head biased?
        let (mut front_as_back, mut back_as_front) = (0usize, 0usize);
        let mut errs = Vec::new();
        // The same, by true face: Front (centroid) and Back (rim) anchors apart.
        let (mut errs_front, mut errs_back) = (Vec::new(), Vec::new());
        // Back frames: distance to the nearest of the label's tied corners (the tie-break among
        // them is a labelling convention, not physics).
        let mut errs_any = Vec::new();
        // The segmented centroid on the table against the true one (mm): what the agent's
        // "placed" check reads, against what the judge reads.
        let mut centroid_mm = Vec::new();
        // Right-class frames more than 8 px off (the p95 goal), by face, and by family.
        let (mut far_front, mut far_back, mut far_back_other_end) = (0usize, 0usize, 0usize);
        let mut far_by_family: std::collections::BTreeMap<String, usize> = Default::default();
        let mut n = 0;
        while n < frames {
            let part = parts[rng.gen_range(0..parts.len())];
            let fam = format!("{:?}", part.def.family);
            let pose = random_pose(&mut rng, None);
            let look = Look::randomized(&mut rng);
            let f = renderer.render(part, &pose, &look, &mut rng);
            if !f.truth.fully_visible {
                continue;
            }
            n += 1;
            let t0 = std::time::Instant::now();
            let out = perception.perceive(&f.color.data, &f.depth.data)?;
            all_stage.push(t0.elapsed().as_secs_f64() * 1000.0);
            all_t.push(out.t_inf_us as f64 / 1000.0);
            if out.raw.class == f.truth.face {
                confidences.push(out.raw.confidence);
            }
            if let Some(o) = &out.observation {
                centroid_mm.push(1000.0 * (o.centroid.x - pose.x_m).hypot(o.centroid.y - pose.y_m));
            }
            if let Some(r) = out.rejected {
                *rejections.entry(r).or_default() += 1;
            }
            let entry = by_family.entry(fam.clone()).or_default();
            entry.1 += 1;
            let part_entry = by_part.entry(part.def.name.clone()).or_default();
            part_entry.1 += 1;
            match out.detection {
                None => misses += 1,
                Some(d) if d.class == f.truth.face => {
                    right += 1;
                    let gt = f.truth.anchor_px;
                    let e = (d.anchor_px[0] - gt[0]).hypot(d.anchor_px[1] - gt[1]);
                    errs.push(e);
                    match f.truth.face {
                        agile_shared::Face::Front => errs_front.push(e),
                        agile_shared::Face::Back => errs_back.push(e),
                    }
                    let any = if f.truth.face == agile_shared::Face::Back {
                        f.truth
                            .rim_ties
                            .iter()
                            .filter_map(|&i| {
                                let w = pose
                                    .top_point_world(part.def.outline_mm[i], part.thickness_m());
                                cam.project_world(&w)
                            })
                            .map(|p| (d.anchor_px[0] - p.x).hypot(d.anchor_px[1] - p.y))
                            .fold(e, f64::min)
                    } else {
                        e
                    };
                    errs_any.push(any);
                    if e > 8.0 {
                        if far_log {
                            log_far_anchor(part, &pose, &cam, &f.truth, d.anchor_px, e);
                        }
                        *far_by_family.entry(fam.clone()).or_default() += 1;
                        match f.truth.face {
                            agile_shared::Face::Front => far_front += 1,
                            agile_shared::Face::Back => {
                                far_back += 1;
                                far_back_other_end += usize::from(any <= 8.0);
                            }
                        }
                    }
                }
                Some(_) => {
                    wrong += 1;
                    match f.truth.face {
                        agile_shared::Face::Front => front_as_back += 1,
                        agile_shared::Face::Back => back_as_front += 1,
                    }
                    entry.0 += 1;
                    part_entry.0 += 1;
                    if let Some(d) = &dump {
                        let name =
                            format!("{name}-{n:04}-{}-{:?}.png", part.def.name, f.truth.face);
                        f.color.save_png(&d.join(name))?;
                    }
                }
            }
        }
        println!(
            "| {name} | {frames} | {:.1}% | {:.2} | {:.2} | {:.2} | {:.2} | {:.1}% |",
            100.0 * right as f64 / (right + wrong).max(1) as f64,
            q(&mut errs, 0.5),
            q(&mut errs, 0.95),
            q(&mut errs_any, 0.5),
            q(&mut errs_any, 0.95),
            100.0 * misses as f64 / frames as f64
        );
        println!(
            "  {name}: segmented centroid vs true, over {} frames: median {:.2} mm, p95 {:.2} mm, max {:.2} mm",
            centroid_mm.len(),
            q(&mut centroid_mm, 0.5),
            q(&mut centroid_mm, 0.95),
            q(&mut centroid_mm, 1.0)
        );
        println!(
            "  {name}: anchor error median / p95, Front anchors {:.2} / {:.2} px ({} frames), Back anchors {:.2} / {:.2} px ({})",
            q(&mut errs_front, 0.5),
            q(&mut errs_front, 0.95),
            errs_front.len(),
            q(&mut errs_back, 0.5),
            q(&mut errs_back, 0.95),
            errs_back.len()
        );
        println!("  {name}: misread faces: {front_as_back} front up read as back, {back_as_front} back up read as front");
        println!(
            "  {name}: right-class frames > 8 px off: {far_front} front, {far_back} back ({far_back_other_end} of them within 8 px of another tied corner); by family {far_by_family:?}"
        );
    }
    // Empty tables: anything reported is a false anchor.
    let mut false_anchors = 0;
    let mut empty_conf = Vec::new();
    let empty_frames = 50;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0xE);
    for _ in 0..empty_frames {
        let mut pose = random_pose(&mut rng, None);
        pose.x_m = 5.0; // out of view
        let look = Look::randomized(&mut rng);
        let f = renderer.render(&catalog[0].part, &pose, &look, &mut rng);
        let out = perception.perceive(&f.color.data, &f.depth.data)?;
        empty_conf.push(out.raw.confidence);
        if out.detection.is_some() {
            false_anchors += 1;
        }
    }
    println!(
        "empty table: {false_anchors}/{empty_frames} frames gave an anchor (raw confidence p50 {:.2}, max {:.2})",
        q(&mut empty_conf, 0.5),
        q(&mut empty_conf, 1.0)
    );
    let fams: Vec<String> = by_family
        .iter()
        .map(|(f, (w, n))| format!("{f} {w}/{n}"))
        .collect();
    println!(
        "Front/Back errors by family (wrong/frames): {}",
        fams.join(", ")
    );
    let worst: Vec<String> = {
        let mut v: Vec<_> = by_part.iter().filter(|(_, (w, _))| *w > 0).collect();
        v.sort_by_key(|(_, (w, n))| std::cmp::Reverse(w * 1000 / n.max(&1)));
        v.iter().map(|(p, (w, n))| format!("{p} {w}/{n}")).collect()
    };
    println!(
        "Front/Back errors by part, worst first (wrong/frames): {}",
        worst.join(", ")
    );
    println!(
        "raw confidence of right-class frames p1 {:.3} p10 {:.2} p50 {:.2} p90 {:.2}; rejections {:?}",
        q(&mut confidences, 0.01),
        q(&mut confidences, 0.1),
        q(&mut confidences, 0.5),
        q(&mut confidences, 0.9),
        rejections
    );
    println!(
        "T_inf (ONNX Runtime CPU, 1 intra-op thread) {}",
        timing(&mut all_t)
    );
    println!(
        "whole perception stage (preprocess, T_inf, decode, depth geometry) {}",
        timing(&mut all_stage)
    );
    println!(
        "RSS: {:.1} MiB before the model, {:.1} MiB with it loaded, {:.1} MiB after the run",
        rss_before,
        rss_model,
        rss_mib()
    );
    Ok(())
}
