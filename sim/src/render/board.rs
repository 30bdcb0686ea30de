//! The calibration board the arm holds, drawn into a rendered frame: a printed plate at any
//! pose, in front of whatever the frame shows where it is nearer the camera. Lit as the part
//! is (Lambert on its normal, the look's light and noise); it casts no shadow and the arm
//! holding it is not drawn (the renderer draws no arm anywhere).

use super::{noise, Frame, Renderer};
use crate::render::Look;
use agile_vision::calib::Board;
use nalgebra::{Isometry3, Point3};
use rand::Rng;

/// Albedo of the printed black and white.
const BLACK: f64 = 0.06;
const WHITE: f64 = 0.88;
/// The plate's back and edges: grey anodised aluminium.
const BACK: f64 = 0.45;

impl Renderer {
    /// Draws `board` at `world_from_board` over `frame` (colour and depth; the ground truth
    /// stays the part's).
    pub fn overlay_board(
        &self,
        frame: &mut Frame,
        board: &Board,
        world_from_board: &Isometry3<f64>,
        look: &Look,
        rng: &mut impl Rng,
    ) {
        let intr = &self.camera.intrinsics;
        let n = world_from_board.rotation * nalgebra::Vector3::z();
        let origin = Point3::from(world_from_board.translation.vector);
        let board_from_world = world_from_board.inverse();
        let o = self.origin;
        let Some(bbox) = self.pixel_box(board.outline().iter().map(|p| world_from_board * p), 2.0)
        else {
            return;
        };
        let w = intr.width as usize;
        for v in bbox[1]..=bbox[3] {
            for u in bbox[0]..=bbox[2] {
                let i = v * w + u;
                let d = self.rays[i];
                let denom = n.dot(&d);
                if denom.abs() < 1e-9 {
                    continue;
                }
                let t = n.dot(&(origin - o)) / denom;
                if t <= 0.0 {
                    continue;
                }
                let z = t * self.axial[i];
                let behind = frame.depth.data[i];
                if behind != 0 && f64::from(behind) * intr.depth_unit_m < z {
                    continue;
                }
                let p = board_from_world * (o + d * t);
                let Some(black) = board.is_black(p.x, p.y) else {
                    continue;
                };
                // The printed face is the one the normal leaves; from behind, bare plate.
                let front = denom < 0.0;
                let albedo = match (front, black) {
                    (false, _) => BACK,
                    (true, true) => BLACK,
                    (true, false) => WHITE,
                };
                let facing = if front { n } else { -n };
                let shade = look.ambient + look.light * facing.dot(&look.to_light).max(0.0);
                for c in 0..3 {
                    let mut x = albedo * shade * look.tint[c] * 255.0;
                    if look.color_noise_std > 0.0 {
                        x += look.color_noise_std * noise::gaussian(rng);
                    }
                    frame.color.data[i * 3 + c] = noise::round_half_away(x).clamp(0.0, 255.0) as u8;
                }
                let mut zn = z;
                if look.depth_noise {
                    zn += noise::depth_std_m(z, intr.fx) * noise::gaussian(rng);
                }
                let raw = noise::round_half_away(zn / intr.depth_unit_m);
                frame.depth.data[i] = if raw > 0.0 && raw < f64::from(u16::MAX) {
                    raw as u16
                } else {
                    0
                };
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::cell_renderer;
    use agile_vision::calib::{board_pose, detect};
    use nalgebra::{Translation3, UnitQuaternion};
    use rand::SeedableRng;

    fn frame_with_board(pose: &Isometry3<f64>, look: &Look) -> Frame {
        let r = cell_renderer();
        let part = crate::catalog::did127(crate::catalog::DID127_SEED).unwrap()[3]
            .part
            .clone();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let part_pose = crate::pose::PartPose {
            x_m: 0.30,
            y_m: 0.18,
            yaw_rad: 0.4,
            face: agile_shared::Face::Front,
        };
        let mut f = r.render(&part, &part_pose, look, &mut rng);
        r.overlay_board(&mut f, &Board::default(), pose, look, &mut rng);
        f
    }

    #[test]
    fn a_rendered_board_is_found_and_its_pose_recovered_within_a_millimetre() {
        let board = Board::default();
        let c = board.center();
        let world_from_board = Isometry3::from_parts(
            Translation3::new(0.47, -0.03, 0.22),
            UnitQuaternion::from_euler_angles(0.2, -0.15, 0.7),
        ) * Isometry3::translation(-c.x, -c.y, 0.0);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let look = Look::randomized(&mut rng);
        let f = frame_with_board(&world_from_board, &look);
        let cam = cell_renderer().camera().to_owned();
        let corners = detect(&f.color, &board).unwrap();
        let (cam_from_board, rms) = board_pose(&board, &corners, &cam.intrinsics).unwrap();
        let got = cam.world_from_camera * cam_from_board;
        let mm = (got.translation.vector - world_from_board.translation.vector).norm() * 1e3;
        let deg = got
            .rotation
            .angle_to(&world_from_board.rotation)
            .to_degrees();
        assert!(rms < 0.5, "{rms} px");
        assert!(mm < 1.0 && deg < 0.2, "{mm} mm, {deg}°");
        // The depth sees the plate where it is: its centre 0.22 m above the table.
        let px = cam.project_world(&(world_from_board * c)).unwrap();
        let i = px.y as usize * 640 + px.x as usize;
        let z = f64::from(f.depth.data[i]) * cam.intrinsics.depth_unit_m;
        assert!((z - (0.70 - 0.22)).abs() < 0.02, "{z}");
    }

    #[test]
    fn a_board_seen_from_behind_shows_no_corners() {
        let board = Board::default();
        let world_from_board = Isometry3::from_parts(
            Translation3::new(0.45, 0.0, 0.2),
            UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
        );
        let f = frame_with_board(&world_from_board, &Look::default());
        assert!(detect(&f.color, &board).is_err());
    }
}
