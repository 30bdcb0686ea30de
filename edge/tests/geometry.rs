//! Depth geometry around an anchor, on frames rendered by the simulator with sensor noise.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_edge::perception::geometry::measure;
use agile_shared::Face;
use agile_sim::pose::PartPose;
use agile_sim::render::Look;
use agile_sim::scene::{cell_camera, cell_renderer};
use agile_sim::workpiece::Workpiece;
use rand::SeedableRng;

fn part() -> Workpiece {
    Workpiece::from_toml(
        r#"
name = "plate"
family = "battery"
outline_mm = [[-35, -12], [35, -12], [35, 12], [-35, 12]]
thickness_mm = 6.0
mass_kg = 0.05
friction_table = 0.5
friction_finger = 0.8
[appearance]
front_rgb = [60, 90, 160]
back_rgb = [60, 90, 160]
side_rgb = [50, 70, 120]
"#,
        "plate",
    )
    .unwrap()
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
            &cell_camera(),
            t.anchor_px,
            face == Face::Back,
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
    assert!(measure(&f.depth.data, &cell_camera(), [20.0, 20.0], false).is_none());
}
