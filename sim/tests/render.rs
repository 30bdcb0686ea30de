//! Renderer: geometry of the image against the camera model, ground truth, the sensor models.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_shared::Face;
use agile_sim::pose::PartPose;
use agile_sim::render::{depth_std_m, Look};
use agile_sim::scene::{cell_renderer, CAMERA_POSITION_M};
use agile_sim::workpiece::Workpiece;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn plate(reflectivity: f64) -> Workpiece {
    let text = format!(
        r#"
name = "plate"
family = "battery"
outline_mm = [[-25, -15], [25, -15], [25, 15], [-25, 15]]
thickness_mm = 5.0
mass_kg = 0.05
friction_table = 0.5
friction_finger = 0.8
[appearance]
front_rgb = [60, 90, 160]
back_rgb = [60, 90, 160]
side_rgb = [50, 70, 120]
reflectivity = {reflectivity}
[[front_features]]
kind = "label"
shape = "rect"
center_mm = [0, 0]
size_mm = [30, 18]
rgb = [250, 250, 240]
"#
    );
    Workpiece::from_toml(&text, "plate").unwrap()
}

fn centre(face: Face) -> PartPose {
    PartPose {
        x_m: CAMERA_POSITION_M[0],
        y_m: CAMERA_POSITION_M[1],
        yaw_rad: 0.0,
        face,
    }
}

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

#[test]
fn depth_matches_the_camera_height_and_part_thickness() {
    let r = cell_renderer();
    let f = r.render(
        &plate(0.0),
        &centre(Face::Front),
        &Look::default(),
        &mut rng(1),
    );
    let w = f.depth.width as usize;
    assert_eq!(
        f.depth.data[5 * w + 5],
        700,
        "table is 0.70 m below the camera"
    );
    let c = f.truth.centroid_px;
    let i = c[1] as usize * w + c[0] as usize;
    assert_eq!(f.depth.data[i], 695, "top face is 5 mm above the table");
    assert!((c[0] - 320.0).abs() < 1e-9 && (c[1] - 240.0).abs() < 1e-9);
}

#[test]
fn mask_area_and_centroid_agree_with_projection() {
    let r = cell_renderer();
    let f = r.render(
        &plate(0.0),
        &centre(Face::Front),
        &Look::default(),
        &mut rng(1),
    );
    // 50 × 30 mm at 0.695 m: (615 / 0.695)² px/m² · 1.5e-3 m² = 1174.6 px.
    let expect = (615.0f64 / 0.695).powi(2) * 0.05 * 0.03;
    let got = f.truth.mask_pixels as f64;
    assert!((got - expect).abs() / expect < 0.03, "{got} vs {expect}");
    let w = f.color.width as usize;
    let (mut su, mut sv, mut n) = (0.0, 0.0, 0.0);
    for (i, &m) in f.truth.mask.iter().enumerate() {
        if m != 0 {
            su += (i % w) as f64 + 0.5;
            sv += (i / w) as f64 + 0.5;
            n += 1.0;
        }
    }
    assert!((su / n - f.truth.centroid_px[0]).abs() < 0.5);
    assert!((sv / n - f.truth.centroid_px[1]).abs() < 0.5);
}

#[test]
fn anchor_is_centroid_for_front_and_nearest_farthest_corner_for_back() {
    let r = cell_renderer();
    let part = plate(0.0);
    let front = r.render(&part, &centre(Face::Front), &Look::default(), &mut rng(1));
    assert_eq!(front.truth.anchor_px, front.truth.centroid_px);
    let pose = PartPose {
        yaw_rad: 0.3,
        ..centre(Face::Back)
    };
    let back = r.render(&part, &pose, &Look::default(), &mut rng(1));
    let t = &back.truth;
    assert_eq!(t.anchor_px, t.rim_px);
    // The rim anchor is a corner (farthest from the centroid: √(25² + 15²) = 29.15 mm) …
    let d =
        ((t.rim_world.x - t.centroid_world.x).hypot(t.rim_world.y - t.centroid_world.y)) * 1000.0;
    assert!((d - 25f64.hypot(15.0)).abs() < 1e-6, "{d}");
    // … and of the four, the one nearest the robot base.
    let corners: Vec<f64> = part
        .def
        .outline_mm
        .iter()
        .map(|p| {
            let w = pose.top_point_world(*p, part.thickness_m());
            w.x.hypot(w.y)
        })
        .collect();
    let min = corners.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!((t.rim_world.x.hypot(t.rim_world.y) - min).abs() < 1e-12);
    // All four corners tie, and the label is one of them.
    let mut ties = t.rim_ties.clone();
    ties.sort_unstable();
    assert_eq!(ties.len(), 4, "{ties:?}");
    assert!(ties.iter().any(|&i| {
        let w = pose.top_point_world(part.def.outline_mm[i], part.thickness_m());
        (w - t.rim_world).norm() < 1e-12
    }));
    // The rim pixel is on the mask boundary.
    let w = back.color.width as usize;
    let (u, v) = (t.rim_px[0].round() as usize, t.rim_px[1].round() as usize);
    let near: usize = (v - 2..=v + 2)
        .flat_map(|y| (u - 2..=u + 2).map(move |x| (x, y)))
        .map(|(x, y)| usize::from(t.mask[y * w + x]))
        .sum();
    assert!(
        near > 0 && near < 25,
        "rim pixel not on the boundary ({near}/25 masked)"
    );
}

#[test]
fn the_back_face_lacks_the_fronts_features() {
    let r = cell_renderer();
    let part = plate(0.0);
    let label_px = |face| {
        let f = r.render(&part, &centre(face), &Look::default(), &mut rng(1));
        f.truth
            .mask
            .iter()
            .enumerate()
            .filter(|(i, &m)| m != 0 && f.color.data[i * 3] > 200 && f.color.data[i * 3 + 2] > 180)
            .count()
    };
    let (front, back) = (label_px(Face::Front), label_px(Face::Back));
    assert!(front > 150, "front shows its label ({front} px)");
    assert_eq!(back, 0, "back shows no label");
}

#[test]
fn rendering_is_deterministic_in_its_seed() {
    let r = cell_renderer();
    let part = plate(0.7);
    let look = Look::randomized(&mut rng(5));
    let a = r.render(&part, &centre(Face::Back), &look, &mut rng(9));
    let b = r.render(&part, &centre(Face::Back), &look, &mut rng(9));
    let c = r.render(&part, &centre(Face::Back), &look, &mut rng(10));
    assert_eq!(a.color, b.color);
    assert_eq!(a.depth, b.depth);
    assert_ne!(a.color, c.color);
    assert_ne!(Look::randomized(&mut rng(5)), Look::randomized(&mut rng(6)));
}

#[test]
fn depth_noise_follows_the_stereo_model() {
    let r = cell_renderer();
    let look = Look {
        depth_noise: true,
        ..Look::default()
    };
    let f = r.render(&plate(0.0), &centre(Face::Front), &look, &mut rng(3));
    let table: Vec<f64> = f
        .depth
        .data
        .iter()
        .zip(&f.truth.mask)
        .filter(|(_, &m)| m == 0)
        .map(|(&d, _)| f64::from(d))
        .collect();
    let mean = table.iter().sum::<f64>() / table.len() as f64;
    let std = (table.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / table.len() as f64).sqrt();
    // σ_z = z²·0.08/(615·0.05) = 1.275 mm at 0.70 m, plus 1 mm quantisation (1/√12).
    let model = depth_std_m(0.70, 615.0) * 1000.0;
    let expect = (model * model + 1.0 / 12.0).sqrt();
    assert!((mean - 700.0).abs() < 0.05, "{mean}");
    assert!((std - expect).abs() < 0.05, "{std} vs {expect}");
}

#[test]
fn reflective_parts_lose_depth_at_their_edges_matte_parts_do_not() {
    let r = cell_renderer();
    let look = Look {
        depth_dropouts: true,
        ..Look::default()
    };
    let holes = |reflectivity| {
        let f = r.render(
            &plate(reflectivity),
            &centre(Face::Front),
            &look,
            &mut rng(4),
        );
        f.depth
            .data
            .iter()
            .zip(&f.truth.mask)
            .filter(|(&d, &m)| m != 0 && d == 0)
            .count() as f64
            / f.truth.mask_pixels as f64
    };
    assert_eq!(holes(0.0), 0.0);
    let shiny = holes(0.9);
    assert!(shiny > 0.1 && shiny < 0.6, "{shiny}");
}

#[test]
fn the_shadow_falls_away_from_the_light() {
    let r = cell_renderer();
    let look = Look {
        to_light: nalgebra::Vector3::new(1.0, 0.0, 1.0).normalize(),
        ..Look::default()
    };
    let f = r.render(&plate(0.0), &centre(Face::Front), &look, &mut rng(1));
    let w = f.color.width as usize;
    // The part spans u ≈ 298..342 at v = 240; the 5 mm shadow lies on the −x (−u) side.
    let lum = |u: usize| f.color.data[(240 * w + u) * 3] as f64;
    assert!(lum(295) < 0.6 * lum(345), "{} vs {}", lum(295), lum(345));
}

#[test]
fn a_part_outside_the_view_leaves_an_empty_mask() {
    let r = cell_renderer();
    let pose = PartPose {
        x_m: 2.0,
        ..centre(Face::Front)
    };
    let f = r.render(&plate(0.0), &pose, &Look::default(), &mut rng(1));
    assert_eq!(f.truth.mask_pixels, 0);
    assert!(!f.truth.fully_visible);
}

/// The chunk types of a PNG file, in order.
fn png_chunks(bytes: &[u8]) -> Vec<String> {
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    let mut chunks = Vec::new();
    let mut i = 8;
    while i + 8 <= bytes.len() {
        let len = u32::from_be_bytes(bytes[i..i + 4].try_into().unwrap()) as usize;
        chunks.push(String::from_utf8_lossy(&bytes[i + 4..i + 8]).into_owned());
        i += 12 + len;
    }
    assert_eq!(i, bytes.len(), "chunks end exactly at the end of the file");
    chunks
}

#[test]
fn saved_frames_are_plain_pngs_that_read_back_unchanged() {
    // Strict readers (Pillow, and so the labeling tools that use it) refuse APNG frame chunks
    // in a still image; an earlier writer appended empty `fdAT` chunks after the image data.
    let r = cell_renderer();
    let f = r.render(
        &plate(0.5),
        &centre(Face::Front),
        &Look::default(),
        &mut rng(3),
    );
    let dir = std::env::temp_dir().join(format!("agile-png-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (color, depth) = (dir.join("color.png"), dir.join("depth.png"));
    f.color.save_png(&color).unwrap();
    f.depth.save_png(&depth).unwrap();
    for path in [&color, &depth] {
        let chunks = png_chunks(&std::fs::read(path).unwrap());
        assert_eq!(chunks.first().map(String::as_str), Some("IHDR"));
        assert_eq!(chunks.last().map(String::as_str), Some("IEND"));
        assert!(
            chunks[1..chunks.len() - 1].iter().all(|c| c == "IDAT"),
            "{}: only image data between header and end: {chunks:?}",
            path.display()
        );
    }
    assert_eq!(
        agile_sim::render::RgbImage::load_png(&color).unwrap(),
        f.color
    );
    assert_eq!(
        agile_sim::render::DepthImage::load_png(&depth).unwrap(),
        f.depth
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_kept_table_texture_renders_the_same_frames_as_a_fresh_renderer() {
    let (part, pose) = (plate(0.6), centre(Face::Back));
    let mut r = rng(5);
    let looks: Vec<Look> = (0..6).map(|_| Look::randomized(&mut r)).collect();
    let kept = cell_renderer();
    // More looks than the renderer keeps, revisited, so hits, misses and evictions all occur.
    for (k, i) in [0, 1, 0, 2, 3, 4, 5, 0, 5].into_iter().enumerate() {
        let a = kept.render(&part, &pose, &looks[i], &mut rng(k as u64));
        let b = cell_renderer().render(&part, &pose, &looks[i], &mut rng(k as u64));
        assert_eq!(a.color.data, b.color.data, "colour, look {i}");
        assert_eq!(a.depth.data, b.depth.data, "depth, look {i}");
        assert_eq!(a.truth.mask, b.truth.mask, "mask, look {i}");
    }
}
