//! Depth geometry around an anchor, on frames rendered by the simulator with sensor noise.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_edge::perception::geometry::{measure, PartGeometry, RimAnchor};
use agile_shared::Face;
use agile_sim::pose::PartPose;
use agile_sim::render::Look;
use agile_sim::scene::{cell_camera, cell_renderer};
use agile_sim::workpiece::Workpiece;
use rand::SeedableRng;

/// A 6 mm prism of `outline` (mm) in one colour.
fn prism(name: &str, family: &str, outline: &str) -> Workpiece {
    prism_with_holes(name, family, outline, "[]")
}

/// A 6 mm prism of `outline` with `holes` (mm) in one colour.
fn prism_with_holes(name: &str, family: &str, outline: &str, holes: &str) -> Workpiece {
    Workpiece::from_toml(
        &format!(
            r#"
name = "{name}"
family = "{family}"
outline_mm = {outline}
holes_mm = {holes}
thickness_mm = 6.0
mass_kg = 0.05
friction_table = 0.5
friction_finger = 0.8
[appearance]
front_rgb = [60, 90, 160]
back_rgb = [60, 90, 160]
side_rgb = [50, 70, 120]
"#
        ),
        name,
    )
    .unwrap()
}

/// `p` rendered front up at (`x`, `y`) with yaw `yaw` and depth noise from `seed`, and the
/// geometry measured at its true centroid pixel.
fn front_up(
    p: &Workpiece,
    x: f64,
    y: f64,
    yaw: f64,
    seed: u64,
) -> (PartPose, agile_sim::render::Frame, PartGeometry) {
    let pose = PartPose {
        x_m: x,
        y_m: y,
        yaw_rad: yaw,
        face: Face::Front,
    };
    let look = Look {
        depth_noise: true,
        ..Look::default()
    };
    let f = cell_renderer().render(
        p,
        &pose,
        &look,
        &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed),
    );
    let g = measure(&f.depth.data, None, &cell_camera(), f.truth.anchor_px, None).unwrap();
    (pose, f, g)
}

fn part() -> Workpiece {
    prism(
        "plate",
        "battery",
        "[[-35, -12], [35, -12], [35, 12], [-35, 12]]",
    )
}

fn angle_mod_pi(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(std::f64::consts::PI);
    d.min(std::f64::consts::PI - d)
}

#[test]
fn geometry_recovers_world_point_yaw_tangent_and_normal() {
    let r = cell_renderer();
    let p = part();
    let look = Look {
        depth_noise: true,
        ..Look::default()
    };
    for (yaw, face) in [(0.4, Face::Front), (-1.1, Face::Back)] {
        let pose = PartPose {
            x_m: 0.48,
            y_m: -0.05,
            yaw_rad: yaw,
            face,
        };
        let f = r.render(
            &p,
            &pose,
            &look,
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(1),
        );
        let t = &f.truth;
        let g = measure(
            &f.depth.data,
            None,
            &cell_camera(),
            t.anchor_px,
            (face == Face::Back).then_some(RimAnchor::Model),
        )
        .unwrap();
        let w = g.world_point.unwrap();
        let gt = if face == Face::Front {
            t.centroid_world
        } else {
            t.rim_world
        };
        assert!(
            (w - gt).norm() < 0.003,
            "{face:?}: world point off by {:.1} mm",
            (w - gt).norm() * 1e3
        );
        assert!(
            angle_mod_pi(g.yaw_rad, yaw) < 3f64.to_radians(),
            "yaw {} vs {yaw}",
            g.yaw_rad
        );
        assert!(g.normal.z > 0.999, "{:?}", g.normal);
        // The mask covers the part (area within 10 %).
        let ratio = g.mask.len() as f64 / t.mask_pixels as f64;
        assert!((ratio - 1.0).abs() < 0.1, "mask ratio {ratio}");
        if face == Face::Back {
            let tan = g.tangent.unwrap();
            // At a rectangle's corner the outline turns 90°: the measured tangent lies between the
            // two edges, within 50° of the ground truth's corner tangent.
            let gt_t = t.rim_tangent_world;
            let c = (tan.x * gt_t.x + tan.y * gt_t.y).abs();
            assert!(c > 50f64.to_radians().cos(), "tangent {tan:?} vs {gt_t:?}");
        }
    }
}

#[test]
fn no_part_near_the_anchor_gives_none() {
    let r = cell_renderer();
    let pose = PartPose {
        x_m: 0.48,
        y_m: -0.05,
        yaw_rad: 0.0,
        face: Face::Front,
    };
    let f = r.render(
        &part(),
        &pose,
        &Look::default(),
        &mut rand_chacha::ChaCha8Rng::seed_from_u64(1),
    );
    assert!(measure(&f.depth.data, None, &cell_camera(), [20.0, 20.0], None).is_none());
}

fn kite() -> Workpiece {
    // One tip (the long one) is farthest from the centroid by far: the rim anchor has no tie.
    prism(
        "kite",
        "irregular",
        "[[-25, -15], [50, 0], [-25, 15], [-32, 0]]",
    )
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// A back-up frame of `p` at `pose`, with sensor noise.
fn back_frame(p: &Workpiece, yaw: f64) -> agile_sim::render::Frame {
    let pose = PartPose {
        x_m: 0.47,
        y_m: 0.04,
        yaw_rad: yaw,
        face: Face::Back,
    };
    let look = Look {
        depth_noise: true,
        ..Look::default()
    };
    cell_renderer().render(
        p,
        &pose,
        &look,
        &mut rand_chacha::ChaCha8Rng::seed_from_u64(3),
    )
}

#[test]
fn the_outline_puts_a_rim_anchor_the_model_placed_loosely_on_the_farthest_tip() {
    let f = back_frame(&kite(), 0.7);
    let t = &f.truth;
    // The model's pixel 20 px short of the tip, toward the centroid.
    let (r, c) = (t.rim_px, t.centroid_px);
    let l = dist(r, c);
    let loose = [
        r[0] + (c[0] - r[0]) * 20.0 / l,
        r[1] + (c[1] - r[1]) * 20.0 / l,
    ];
    let model = measure(
        &f.depth.data,
        None,
        &cell_camera(),
        loose,
        Some(RimAnchor::Model),
    )
    .unwrap();
    assert_eq!(model.anchor_px, loose, "the model's pixel is kept");
    for rim in [RimAnchor::Outline, RimAnchor::Snap] {
        let g = measure(&f.depth.data, None, &cell_camera(), loose, Some(rim)).unwrap();
        // The 5×5 smoothing of the depth mask rounds a sharp tip by a few pixels.
        assert!(
            dist(g.anchor_px, r) < 5.0,
            "{rim:?}: {:?} vs the tip at {r:?}",
            g.anchor_px
        );
        // The world point and tangent are measured at the corrected pixel.
        let w = g.world_point.unwrap();
        assert!((w - t.rim_world).norm() < 0.006, "{w} vs {}", t.rim_world);
    }
}

#[test]
fn the_centre_anchor_ablation_anchors_a_back_part_at_its_centroid_along_its_long_axis() {
    let f = back_frame(&kite(), 0.7);
    let t = &f.truth;
    let g = measure(
        &f.depth.data,
        None,
        &cell_camera(),
        t.rim_px,
        Some(RimAnchor::Centroid),
    )
    .unwrap();
    assert!(
        dist(g.anchor_px, t.centroid_px) < 3.0,
        "{:?} vs the centroid at {:?}",
        g.anchor_px,
        t.centroid_px
    );
    // No rim to take a tangent from: the flip's axis runs along the principal axis.
    let tan = g.tangent.unwrap();
    assert!(
        angle_mod_pi(tan.y.atan2(tan.x), g.yaw_rad) < 1e-9,
        "{tan} vs yaw {}",
        g.yaw_rad
    );
}

#[test]
fn tied_corners_go_to_the_one_nearest_the_robot_unless_snapping_to_the_models_choice() {
    // A rectangle: four corners at the same distance from the centroid. The protocol's rim
    // anchor is the corner nearest the robot base.
    let p = part();
    let f = back_frame(&p, 0.3);
    let t = &f.truth;
    let cam = cell_camera();
    let pose = PartPose {
        x_m: 0.47,
        y_m: 0.04,
        yaw_rad: 0.3,
        face: Face::Back,
    };
    let corners: Vec<[f64; 2]> = p
        .def
        .outline_mm
        .iter()
        .map(|v| {
            let q = cam
                .project_world(&pose.top_point_world(*v, p.thickness_m()))
                .unwrap();
            [q.x, q.y]
        })
        .collect();
    // The model pointed at the corner opposite the labelled one.
    let other = *corners
        .iter()
        .max_by(|a, b| dist(**a, t.rim_px).total_cmp(&dist(**b, t.rim_px)))
        .unwrap();
    assert!(dist(other, t.rim_px) > 40.0);
    let outline = measure(&f.depth.data, None, &cam, other, Some(RimAnchor::Outline)).unwrap();
    assert!(
        dist(outline.anchor_px, t.rim_px) < 5.0,
        "{:?} vs the labelled corner {:?}",
        outline.anchor_px,
        t.rim_px
    );
    let snap = measure(&f.depth.data, None, &cam, other, Some(RimAnchor::Snap)).unwrap();
    assert!(
        dist(snap.anchor_px, other) < 5.0,
        "{:?} vs the model's corner {other:?}",
        snap.anchor_px
    );
}

#[test]
fn primitive_i_grasps_where_the_closing_pads_centre_an_irregular_part() {
    use agile_edge::anchoring::{anchor, AnchorObservation, Primitive};
    use agile_sim::world::fingers::{pad_contact, PadContact};
    use nalgebra::{Isometry3, Translation3, Vector3};
    // A 70 × 24 mm bar with a 20 × 16 mm tab on one long side: its centroid is 3.2 mm toward
    // the tab, and pads 22 mm wide closing across the bar over the centroid take in the tab, so
    // they stop at y −12 and +28 mm and centre the part 4.8 mm off its centroid.
    let p = prism(
        "tab",
        "t_bracket",
        "[[-35, -12], [35, -12], [35, 12], [15, 12], [15, 28], [-5, 28], [-5, 12], [-35, 12]]",
    );
    let (pose, f, g) = front_up(&p, 0.46, -0.02, 0.5, 3);
    let t = &f.truth;
    let at = g.world_point.unwrap();
    let across = Vector3::new(-g.yaw_rad.sin(), g.yaw_rad.cos(), 0.0);
    let mid = g
        .span_mid(&at, &across, agile_shared::tool::PAD_HALF_WIDTH_M)
        .unwrap();
    let obs = AnchorObservation {
        class: Face::Front,
        anchor: at,
        centroid: g.centroid,
        yaw_rad: g.yaw_rad,
        elongation: g.elongation,
        tangent: None,
        normal: g.normal,
        pivot: None,
        grip_mid: Some(mid),
    };
    let Primitive::PickPlace(plan) = anchor(&obs, 0.0).unwrap() else {
        panic!("front up must pick");
    };
    // How far the world's closing pads push the part, with the TCP over `xy` as planned.
    let iso = pose.isometry(p.thickness_m());
    let push_mm = |x: f64, y: f64| {
        let tcp = Isometry3::from_parts(
            Translation3::new(x, y, p.thickness_m() / 2.0 + 0.017),
            plan.grasp.rotation,
        );
        let PadContact::Material { offset_mm, .. } = pad_contact(&p, &iso, &tcp, 0.085, true)
        else {
            panic!("expected material between the pads");
        };
        offset_mm[0].hypot(offset_mm[1])
    };
    let g_xy = plan.grasp.translation.vector;
    assert!((g_xy.x - mid.x).abs() < 1e-12 && (g_xy.y - mid.y).abs() < 1e-12);
    let c = t.centroid_world;
    let at_centroid = push_mm(c.x, c.y);
    assert!((at_centroid - 4.8).abs() < 1.0, "{at_centroid} mm");
    let at_mid = push_mm(g_xy.x, g_xy.y);
    assert!(at_mid < 1.0, "the grasp still pushes the part {at_mid} mm");
    // And the plan sets the measured centroid, not the grasp point, on the goal.
    assert_eq!(plan.centroid, g.centroid);
}

#[test]
fn a_centroid_in_a_hole_is_anchored_on_the_plane_of_the_parts_top() {
    // A washer: 60 mm across with a 40 mm hole, so the centroid is 20 mm (15 px) from any
    // material and no depth of the part lies under it.
    let circle = |r: f64| {
        let pts: Vec<String> = (0..24)
            .map(|k| {
                let a = f64::from(k) * std::f64::consts::TAU / 24.0;
                format!("[{:.3}, {:.3}]", r * a.cos(), r * a.sin())
            })
            .collect();
        format!("[{}]", pts.join(", "))
    };
    let p = prism_with_holes(
        "washer",
        "ring",
        &circle(30.0),
        &format!("[{}]", circle(20.0)),
    );
    let (_, f, g) = front_up(&p, 0.44, 0.03, 0.2, 5);
    let t = &f.truth;
    let w = g
        .world_point
        .expect("a world point for the centroid anchor");
    let c = t.centroid_world;
    assert!(
        (w.x - c.x).hypot(w.y - c.y) < 0.002,
        "{w:?} vs the true centroid {c:?}"
    );
    assert!((w.z - 0.006).abs() < 0.001, "on the top at 6 mm: {}", w.z);
}

/// A 1.6 mm board, 80 × 50 mm with its corners rounded a little, dark green on its back: four
/// corners tied for the rim anchor, as on the catalog's PCBs.
fn board() -> Workpiece {
    Workpiece::from_toml(
        r#"
name = "board"
family = "pcb"
outline_mm = [[-40, -24], [-39.3, -24.7], [-38.6, -25], [38.6, -25], [39.3, -24.7], [40, -24],
              [40, 24], [39.3, 24.7], [38.6, 25], [-38.6, 25], [-39.3, 24.7], [-40, 24]]
thickness_mm = 1.6
mass_kg = 0.03
friction_table = 0.5
friction_finger = 0.8
[appearance]
front_rgb = [30, 110, 50]
back_rgb = [25, 90, 40]
side_rgb = [190, 180, 140]
"#,
        "board",
    )
    .unwrap()
}

#[test]
fn the_colour_outline_settles_a_thin_boards_tied_corners_where_depth_alone_does_not() {
    // Under randomised lights, tables and sensor noise, back up anywhere in the workspace. The
    // depth step of 1.6 mm is a few noise σ and its 5×5 mean rounds the corners: their distances
    // from the centroid come out unequal by more than the tie, and the wrong corner wins.
    let p = board();
    let cam = cell_camera();
    let renderer = cell_renderer();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let (mut frames, mut colour_right, mut depth_right) = (0, 0, 0);
    while frames < 16 {
        let pose = agile_sim::scene::random_pose(&mut rng, Some(Face::Back));
        let look = Look::randomized(&mut rng);
        let f = renderer.render(&p, &pose, &look, &mut rng);
        if !f.truth.fully_visible {
            continue;
        }
        frames += 1;
        let t = &f.truth;
        let rim = Some(RimAnchor::Outline);
        let colour = measure(&f.depth.data, Some(&f.color.data), &cam, t.rim_px, rim).unwrap();
        let depth = measure(&f.depth.data, None, &cam, t.rim_px, rim).unwrap();
        colour_right += usize::from(dist(colour.anchor_px, t.rim_px) < 3.0);
        depth_right += usize::from(dist(depth.anchor_px, t.rim_px) < 3.0);
    }
    eprintln!("within 3 px of the labelled corner: colour {colour_right}, depth {depth_right} of {frames}");
    assert!(
        colour_right >= frames - 1,
        "colour: {colour_right} of {frames}"
    );
    assert!(
        depth_right + 3 <= colour_right,
        "depth: {depth_right} of {frames}"
    );
}
