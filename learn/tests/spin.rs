//! Turning the part where it lies in a shot looks like the part lying at another yaw: the
//! augmentation's spin against the renderer's own frame of that pose.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_learn::fewshot::augment::{moved, sample, Moves};
use agile_learn::fewshot::shots::Shot;
use agile_learn::fewshot::spin::Footprint;
use agile_shared::anchor::{INPUT_H, INPUT_W};
use agile_shared::Face;
use agile_sim::catalog::{did127, DID127_SEED};
use agile_sim::pose::PartPose;
use agile_sim::render::{Frame, Look};
use agile_sim::scene::{cell_camera, cell_renderer};
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;

const PLANE: usize = INPUT_H * INPUT_W;

fn render(part: &agile_sim::workpiece::Workpiece, yaw: f64, face: Face) -> Frame {
    let pose = PartPose {
        x_m: 0.45,
        y_m: 0.02,
        yaw_rad: yaw,
        face,
    };
    // A clean look (no noise) with the light from above, so that shading does not turn with
    // the part.
    let mut look = Look::default();
    (look.to_light.x, look.to_light.y, look.to_light.z) = (0.0, 0.0, 1.0);
    cell_renderer().render(part, &pose, &look, &mut ChaCha8Rng::seed_from_u64(1))
}

fn shot(f: &Frame) -> Shot {
    Shot {
        file: "shot.png".into(),
        color: f.color.clone(),
        depth: f.depth.clone(),
        class: f.truth.face,
        anchor_px: f.truth.anchor_px,
        sha256: String::new(),
        depth_sha256: String::new(),
    }
}

/// Mean absolute difference of the colour channels of two model inputs over the cells of `disc`.
fn colour_difference(a: &[f32], b: &[f32], disc: &Footprint) -> f64 {
    let mut sum = 0.0;
    let mut n = 0;
    for y in 0..INPUT_H {
        for x in 0..INPUT_W {
            let p = [(x as f64 + 0.5) * 4.0, (y as f64 + 0.5) * 4.0];
            let [cx, cy] = disc.centre_px;
            if (p[0] - cx).hypot(p[1] - cy) > disc.radius_px {
                continue;
            }
            for ch in 0..3 {
                let i = ch * PLANE + y * INPUT_W + x;
                sum += f64::from((a[i] - b[i]).abs());
                n += 1;
            }
        }
    }
    sum / f64::from(n)
}

#[test]
fn a_spun_shot_looks_like_the_part_lying_at_that_yaw() {
    let catalog = did127(DID127_SEED).unwrap();
    let ring = catalog.iter().find(|c| c.part.name() == "did-011").unwrap();
    let camera = cell_camera();
    let quarter = std::f64::consts::FRAC_PI_2;
    for face in [Face::Front, Face::Back] {
        let at_0 = render(&ring.part, 0.3, face);
        let s = shot(&at_0);
        let disc = Footprint::find(
            &sample(&s, &camera).unwrap().input[3 * PLANE..],
            s.anchor_px,
        )
        .unwrap();
        let spun = moved(
            &s,
            &camera,
            &Moves {
                spin_rad: quarter,
                ..Moves::NONE
            },
            &mut ChaCha8Rng::seed_from_u64(2),
        )
        .unwrap();
        // The image's axes may turn either way against the world's: the quarter turn is one of
        // the two renders.
        let diffs: Vec<f64> = [0.3 + quarter, 0.3 - quarter]
            .iter()
            .map(|&yaw| {
                let there = sample(&shot(&render(&ring.part, yaw, face)), &camera).unwrap();
                colour_difference(&spun.input, &there.input, &disc)
            })
            .collect();
        let matched = diffs[0].min(diffs[1]);
        let other = diffs[0].max(diffs[1]);
        let unspun = colour_difference(&sample(&s, &camera).unwrap().input, &spun.input, &disc);
        eprintln!(
            "{face:?}: {matched:.4} {other:.4} {unspun:.4} anchors {:?} -> {:?}; truth {:?} / {:?}",
            s.anchor_px,
            spun.anchor_px,
            render(&ring.part, 0.3 + quarter, face).truth.anchor_px,
            render(&ring.part, 0.3 - quarter, face).truth.anchor_px
        );
        assert!(
            matched < 0.5 * other && matched < 0.5 * unspun,
            "{face:?}: spun against the turned render {matched:.4}, the other turn {other:.4}, \
             the shot itself {unspun:.4}"
        );
    }
}
