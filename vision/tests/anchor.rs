//! The anchor tensor contract: preprocessing and decoding.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_shared::Face;
use agile_vision::anchor::*;

fn flat_frame(table_mm: u16) -> (Vec<u8>, Vec<u16>) {
    (
        vec![128; CAMERA_W * CAMERA_H * 3],
        vec![table_mm; CAMERA_W * CAMERA_H],
    )
}

#[test]
fn preprocess_normalises_colour_and_height_above_the_table() {
    let (mut rgb, mut depth) = flat_frame(700);
    // A 40×40 px block 12 mm above the table, white, at camera (200..240, 100..140).
    for y in 100..140 {
        for x in 200..240 {
            depth[y * CAMERA_W + x] = 688;
            rgb[(y * CAMERA_W + x) * 3..(y * CAMERA_W + x) * 3 + 3]
                .copy_from_slice(&[255, 255, 255]);
        }
    }
    let t = preprocess(&rgb, &depth, CAMERA_W, CAMERA_H, 0.001).unwrap();
    let plane = INPUT_W * INPUT_H;
    assert_eq!(t.len(), IN_CH * plane);
    let at = |c: usize, x: usize, y: usize| t[c * plane + y * INPUT_W + x];
    // Grey 128: (128/255 − 0.5)/0.25 = 0.00784; white: 2.0.
    assert!((at(0, 0, 0) - (128.0 / 255.0 - 0.5) / 0.25).abs() < 1e-6);
    assert!((at(1, 55, 30) - 2.0).abs() < 1e-6);
    assert_eq!(at(3, 0, 0), 0.0);
    assert!((at(3, 55, 30) - 1.2).abs() < 1e-5, "{}", at(3, 55, 30));
}

#[test]
fn a_tilted_camera_sees_the_table_at_height_zero_across_the_frame() {
    // The table recedes from 600 mm at the top row to 800 mm at the bottom (a camera pitched
    // by some 20°); one depth for all of it would read the near rows as 10 cm of slab.
    let (c, b) = (1.0 / 600.0, (1.0 / 800.0 - 1.0 / 600.0) / 480.0);
    let (rgb, mut depth) = flat_frame(0);
    for y in 0..CAMERA_H {
        for x in 0..CAMERA_W {
            let table = 1.0 / (b * (y as f64 + 0.5) + c);
            // A 12 mm block at camera (200..240, 100..140).
            let block = (200..240).contains(&x) && (100..140).contains(&y);
            depth[y * CAMERA_W + x] = (table - if block { 12.0 } else { 0.0 }).round() as u16;
        }
    }
    let t = preprocess(&rgb, &depth, CAMERA_W, CAMERA_H, 0.001).unwrap();
    let plane = INPUT_W * INPUT_H;
    let h = |x: usize, y: usize| t[3 * plane + y * INPUT_W + x];
    for (x, y) in [(0, 0), (80, 60), (159, 119), (10, 110), (150, 5)] {
        assert!(h(x, y).abs() < 0.1, "table at ({x}, {y}): {}", h(x, y));
    }
    assert!((h(55, 30) - 1.2).abs() < 0.1, "block: {}", h(55, 30));
}

#[test]
fn preprocess_refuses_bad_frames() {
    let (rgb, depth) = flat_frame(700);
    assert!(matches!(
        preprocess(&rgb, &depth, 320, 240, 0.001),
        Err(PreprocessError::WrongSize { .. })
    ));
    assert!(matches!(
        preprocess(&rgb[..10], &depth, CAMERA_W, CAMERA_H, 0.001),
        Err(PreprocessError::WrongLength { what: "colour", .. })
    ));
    let empty = vec![0u16; CAMERA_W * CAMERA_H];
    assert!(matches!(
        preprocess(&rgb, &empty, CAMERA_W, CAMERA_H, 0.001),
        Err(PreprocessError::NoDepth { valid: 0, .. })
    ));
    assert!(matches!(
        preprocess(&rgb, &depth, CAMERA_W, CAMERA_H, f64::NAN),
        Err(PreprocessError::BadDepthUnit(_))
    ));
}

#[test]
fn decode_inverts_encode_target() {
    for (px, face) in [
        ([321.3, 200.7], Face::Front),
        ([7.9, 470.2], Face::Back),
        ([0.0, 0.0], Face::Front),
    ] {
        let (gy, gx, ox, oy) = encode_target(px).unwrap();
        let plane = GRID_W * GRID_H;
        let mut maps = vec![-5.0f32; OUT_CH * plane];
        let c = if face == Face::Front { 0 } else { 1 };
        let i = gy * GRID_W + gx;
        maps[c * plane + i] = 3.0;
        maps[2 * plane + i] = ox;
        maps[3 * plane + i] = oy;
        let d = decode(&maps).unwrap();
        assert_eq!(d.class, face);
        assert!(
            (d.anchor_px[0] - px[0]).abs() < 1e-4 && (d.anchor_px[1] - px[1]).abs() < 1e-4,
            "{d:?}"
        );
        assert!((d.confidence - 1.0 / (1.0 + (-3.0f64).exp())).abs() < 1e-9);
    }
    assert!(encode_target([640.0, 10.0]).is_none());
    assert!(encode_target([-0.1, 10.0]).is_none());
}

#[test]
fn decode_refuses_bad_output() {
    assert!(matches!(
        decode(&[0.0; 7]),
        Err(DecodeError::WrongLength { got: 7, .. })
    ));
    let mut maps = vec![0.0f32; OUT_CH * GRID_W * GRID_H];
    maps[100] = f32::NAN;
    assert_eq!(decode(&maps), Err(DecodeError::NonFinite));
}

/// Maps with a Front peak of logit 3 at the centre of cell (20, 30) and a weaker Back peak of
/// logit 1 at cell (10, 50) with offsets (0.25, 0.75).
fn two_peaks() -> Vec<f32> {
    let plane = GRID_W * GRID_H;
    let mut maps = vec![-5.0f32; OUT_CH * plane];
    let front = 20 * GRID_W + 30;
    let back = 10 * GRID_W + 50;
    maps[front] = 3.0;
    maps[2 * plane + front] = 0.5;
    maps[3 * plane + front] = 0.5;
    maps[plane + back] = 1.0;
    maps[2 * plane + back] = 0.25;
    maps[3 * plane + back] = 0.75;
    maps
}

#[test]
fn a_face_head_decides_the_class_and_the_anchor_follows_its_map() {
    let maps = two_peaks();
    let objectness = 1.0 / (1.0 + (-3.0f64).exp());
    // Without face logits the stronger Front peak wins.
    let d = decode_with_face(&maps, None).unwrap();
    assert_eq!(
        (d.class, d.anchor_px),
        (Face::Front, [30.5 * CELL_PX, 20.5 * CELL_PX])
    );
    // A face head that says Front agrees.
    let d = decode_with_face(&maps, Some(&[2.0, -1.0])).unwrap();
    assert_eq!(
        (d.class, d.anchor_px),
        (Face::Front, [30.5 * CELL_PX, 20.5 * CELL_PX])
    );
    // One that says Back takes the Back map's peak as the anchor (the rim), and the confidence
    // stays that a part is there at all: the stronger peak of either map.
    let d = decode_with_face(&maps, Some(&[-1.0, 0.5])).unwrap();
    assert_eq!(d.class, Face::Back);
    assert_eq!(d.anchor_px, [50.25 * CELL_PX, 10.75 * CELL_PX]);
    assert!((d.confidence - objectness).abs() < 1e-9, "{d:?}");
}

#[test]
fn bad_face_logits_are_refused() {
    let maps = two_peaks();
    assert_eq!(
        decode_with_face(&maps, Some(&[1.0])),
        Err(DecodeError::FaceLength(1))
    );
    assert_eq!(
        decode_with_face(&maps, Some(&[1.0, 2.0, 3.0])),
        Err(DecodeError::FaceLength(3))
    );
    assert_eq!(
        decode_with_face(&maps, Some(&[f32::NAN, 0.0])),
        Err(DecodeError::NonFinite)
    );
}

#[test]
fn mirror_input_moves_each_pixel_to_its_mirror_and_twice_is_identity() {
    let plane = INPUT_H * INPUT_W;
    let input: Vec<f32> = (0..IN_CH * plane).map(|i| i as f32).collect();
    let at = |v: &[f32], c: usize, y: usize, x: usize| v[(c * INPUT_H + y) * INPUT_W + x];
    let lr = mirror_input(&input, true, false);
    let tb = mirror_input(&input, false, true);
    let half = mirror_input(&input, true, true);
    for &(c, y, x) in &[(0, 0, 0), (1, 5, 7), (3, INPUT_H - 1, 3)] {
        assert_eq!(at(&lr, c, y, x), at(&input, c, y, INPUT_W - 1 - x));
        assert_eq!(at(&tb, c, y, x), at(&input, c, INPUT_H - 1 - y, x));
        assert_eq!(
            at(&half, c, y, x),
            at(&input, c, INPUT_H - 1 - y, INPUT_W - 1 - x)
        );
    }
    assert_eq!(mirror_input(&lr, true, false), input);
    assert_eq!(mirror_input(&half, true, true), input);
    assert_eq!(mirror_input(&input, false, false), input);
    // Channels stay in place: the colour planes are not mixed with depth.
    assert_eq!(at(&half, 3, 0, 0), at(&input, 3, INPUT_H - 1, INPUT_W - 1));
}
