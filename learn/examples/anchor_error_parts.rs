//! Where a model's own anchor error comes from. On 50 unseen frames of each held-out part (the
//! frames `fewshot_bench` measures on), each frame's true face's map decoded as the edge decodes
//! it; per part and face: how often the strongest cell is the true cell (`hit %`), the median
//! error as decoded, over the hits and over the rest, with the true cell's own offsets (`true
//! off`: the offsets are trained at the true cell only), with the strongest cell's centre, and
//! how many frames are more than 3.5 px off (`off`), of those how many on another of the part's
//! far rim points (an outline vertex at ≥ 90 % of the farthest one's distance from the centroid).
//! Then, for the Back frames more than 3.5 px off: how many lie within 3.5 px of the part's
//! projected outline, their median distance to it, and their distance from the centroid as a
//! fraction of the rim anchor's (the rim anchor is the outline point farthest from the
//! centroid, near-ties going to the one nearest the robot base).
//!
//! `cargo run -p agile-learn --example anchor_error_parts -- --parts 4 --kind easy` (the flags of
//! `fewshot_bench`'s part set; default 8 parts; `--help` lists them).

use agile_learn::fewshot::unseen::{unseen_parts, PartKind};
use agile_learn::model::dataset::{render_frame, Sample};
use agile_learn::model::file::read_model_with_manifest;
use agile_learn::model::import::import;
use agile_learn::model::net::AnchorNet;
use agile_learn::model::train::input_tensor;
use agile_shared::Face;
use agile_sim::render::Frame;
use agile_sim::scene::{cell_camera, cell_renderer};
use agile_sim::workpiece::Workpiece;
use agile_vision::anchor::{CELL_PX, GRID_H, GRID_W, OUT_CH};
use candle_core::{DType, Device};
use candle_nn::VarBuilder;

#[path = "common/base.rs"]
mod base;
use clap::Parser;

/// Where a model's own anchor error comes from, part by part and face by face.
#[derive(Parser)]
struct Args {
    #[command(flatten)]
    set: base::PartsArgs,
}

/// The median as `fewshot_bench` takes it (the upper of an even count's two).
fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * 0.5).round() as usize]
}

/// The pixels of the part's outline vertices `vertices` in `frame`.
fn outline_px(part: &Workpiece, frame: &Frame, vertices: &[usize]) -> Vec<[f64; 2]> {
    let cam = cell_camera();
    vertices
        .iter()
        .filter_map(|&i| {
            let w = frame
                .truth
                .pose
                .top_point_world(part.def.outline_mm[i], part.thickness_m());
            cam.project_world(&w).map(|q| [q.x, q.y])
        })
        .collect()
}

/// The pixels of the part's far rim points in `frame` (outline vertices at ≥ 90 % of the
/// farthest one's distance from the centroid).
fn far_rim_px(part: &Workpiece, frame: &Frame) -> Vec<[f64; 2]> {
    outline_px(part, frame, &part.far_vertices(0.9))
}

/// The distance (px) from `q` to the part's projected outline in `frame`, and `q`'s distance from
/// the centroid as a fraction of the rim anchor's.
fn to_outline(part: &Workpiece, frame: &Frame, q: [f64; 2]) -> (f64, f64) {
    let all: Vec<usize> = (0..part.def.outline_mm.len()).collect();
    let o = outline_px(part, frame, &all);
    let seg = |a: [f64; 2], b: [f64; 2]| {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let l2 = (dx * dx + dy * dy).max(1e-12);
        let t = (((q[0] - a[0]) * dx + (q[1] - a[1]) * dy) / l2).clamp(0.0, 1.0);
        (q[0] - a[0] - t * dx).hypot(q[1] - a[1] - t * dy)
    };
    let d = (0..o.len())
        .map(|i| seg(o[i], o[(i + 1) % o.len()]))
        .fold(f64::INFINITY, f64::min);
    let (c, r) = (frame.truth.centroid_px, frame.truth.rim_px);
    let ratio = (q[0] - c[0]).hypot(q[1] - c[1]) / (r[0] - c[0]).hypot(r[1] - c[1]).max(1e-9);
    (d, ratio)
}

/// Per frame: whether the strongest cell is the true one, the error as decoded, with the true
/// cell's offset, of the strongest cell's centre, and the decoded pixel.
fn breakdown(maps: &[f32], s: &Sample) -> (bool, f64, f64, f64, [f64; 2]) {
    let plane = GRID_W * GRID_H;
    let c = match s.class {
        Face::Front => 0,
        Face::Back => 1,
    };
    let ch = &maps[c * plane..(c + 1) * plane];
    let (i, _) =
        ch.iter().enumerate().fold(
            (0, f32::NEG_INFINITY),
            |b, (i, &v)| if v > b.1 { (i, v) } else { b },
        );
    let px = |i: usize, ox: f64, oy: f64| {
        [
            ((i % GRID_W) as f64 + ox) * CELL_PX,
            ((i / GRID_W) as f64 + oy) * CELL_PX,
        ]
    };
    let off = |i: usize| {
        (
            f64::from(maps[2 * plane + i]).clamp(0.0, 1.0),
            f64::from(maps[3 * plane + i]).clamp(0.0, 1.0),
        )
    };
    let err = |p: [f64; 2]| (p[0] - s.anchor_px[0]).hypot(p[1] - s.anchor_px[1]);
    let (ox, oy) = off(i);
    let truth = s.cell.0 * GRID_W + s.cell.1;
    let (tx, ty) = off(truth);
    let decoded = px(i, ox, oy);
    (
        i == truth,
        err(decoded),
        err(px(truth, tx, ty)),
        err(px(i, 0.5, 0.5)),
        decoded,
    )
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let n_parts = a.set.parts.unwrap_or(8);
    let seed = a.set.seed;
    let kind: PartKind = a.set.kind;
    let (onnx, manifest) = read_model_with_manifest(&a.set.base_path())?;
    let dev = Device::Cpu;
    let m = import(&onnx, &dev)?;
    let net = AnchorNet::new(m.net, VarBuilder::from_varmap(&m.vars, DType::F32, &dev))?;
    let renderer = cell_renderer();
    println!(
        "{:<8} {:>5} {:>6} {:>8} {:>8} {:>8} {:>9} {:>9} {:>8} {:>10}",
        "part",
        "cls",
        "frames",
        "hit %",
        "med",
        "med hit",
        "med miss",
        "true off",
        "centre",
        "off, rim"
    );
    for p in unseen_parts(&manifest, kind)?.into_iter().take(n_parts) {
        let (frames, samples): (Vec<Frame>, Vec<Sample>) = (0..50)
            .map(|i| render_frame(&renderer, &[&p.part], seed ^ 0xe7a1, i))
            .collect::<Result<Vec<_>, _>>()?
            .into_iter()
            .unzip();
        let refs: Vec<&Sample> = samples.iter().collect();
        let mut rows = Vec::new();
        let mut off_back = Vec::new();
        for (c, chunk) in refs.chunks(25).enumerate() {
            let out = net.forward(&input_tensor(chunk, &dev)?)?;
            let flat = out.flatten_all()?.to_vec1::<f32>()?;
            let per = OUT_CH * GRID_H * GRID_W;
            for (b, s) in chunk.iter().enumerate() {
                let r = breakdown(&flat[b * per..(b + 1) * per], s);
                // Read off, but on another far rim point.
                let on_rim = s.class == Face::Back
                    && r.1 > 3.5
                    && far_rim_px(&p.part, &frames[c * 25 + b])
                        .iter()
                        .any(|q| (q[0] - r.4[0]).hypot(q[1] - r.4[1]) <= 3.5);
                if s.class == Face::Back && r.1 > 3.5 {
                    off_back.push(to_outline(&p.part, &frames[c * 25 + b], r.4));
                }
                rows.push((s.class, r, on_rim));
            }
        }
        let mut d: Vec<f64> = off_back.iter().map(|x| x.0).collect();
        let mut ratio: Vec<f64> = off_back.iter().map(|x| x.1).collect();
        let near = off_back.iter().filter(|x| x.0 <= 3.5).count();
        println!(
            "{:<8} Back frames read off: {} ; {} within 3.5 px of the outline; median distance to it {:.2} px, median radius / the rim anchor's {:.2}",
            p.part.name(),
            off_back.len(),
            near,
            median(&mut d),
            median(&mut ratio)
        );
        for class in [None, Some(Face::Front), Some(Face::Back)] {
            let sel: Vec<_> = rows
                .iter()
                .filter(|(c, _, _)| class.is_none_or(|k| k == *c))
                .map(|(_, r, rim)| (r.0, r.1, r.2, r.3, *rim))
                .collect();
            let hits = sel.iter().filter(|r| r.0).count();
            let mut all: Vec<f64> = sel.iter().map(|r| r.1).collect();
            let mut hit: Vec<f64> = sel.iter().filter(|r| r.0).map(|r| r.1).collect();
            let mut miss: Vec<f64> = sel.iter().filter(|r| !r.0).map(|r| r.1).collect();
            let mut truth: Vec<f64> = sel.iter().map(|r| r.2).collect();
            let mut centre: Vec<f64> = sel.iter().map(|r| r.3).collect();
            let off = sel.iter().filter(|r| r.1 > 3.5).count();
            let on_rim = sel.iter().filter(|r| r.4).count();
            println!(
                "{:<8} {:>5} {:>6} {:>7.0}% {:>8.2} {:>8.2} {:>9.2} {:>9.2} {:>8.2} {:>6}, {:>2}",
                p.part.name(),
                match class {
                    None => "all",
                    Some(Face::Front) => "F",
                    Some(Face::Back) => "B",
                },
                sel.len(),
                100.0 * hits as f64 / sel.len().max(1) as f64,
                median(&mut all),
                median(&mut hit),
                median(&mut miss),
                median(&mut truth),
                median(&mut centre),
                off,
                on_rim,
            );
        }
    }
    Ok(())
}
