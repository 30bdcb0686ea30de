//! Part definitions: a user's TOML loads, bad ones name the field.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_sim::workpiece::{Family, HardReason, Workpiece, WorkpieceError};
use std::path::Path;

fn example() -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/parts/example-bracket.toml");
    std::fs::read_to_string(p).unwrap()
}

#[test]
fn shipped_example_part_loads_and_is_recentred() {
    let w = Workpiece::from_toml(&example(), "example-bracket.toml").unwrap();
    assert_eq!(w.def.family, Family::LBracket);
    // L of two 60×18 arms minus the 6×6 hole: 60·18 + 18·42 − 36 = 1800 mm².
    assert!((w.area_mm2 - 1800.0).abs() < 1e-9, "{}", w.area_mm2);
    let (a, c) = agile_sim::geometry::area_centroid(&w.def.outline_mm, &w.def.holes_mm);
    assert!((a - 1800.0).abs() < 1e-9);
    assert!(
        c[0].abs() < 1e-9 && c[1].abs() < 1e-9,
        "centroid moved to the origin: {c:?}"
    );
    // The L is concave: outline area 1836 mm² over its hull 60·60 − 42·42/2 = 2718 mm².
    assert!(w.hard_reasons().contains(&HardReason::Concave));
    assert!(
        (w.convexity() - 1836.0 / 2718.0).abs() < 1e-9,
        "{}",
        w.convexity()
    );
}

fn invalid(text: &str) -> (String, String) {
    match Workpiece::from_toml(text, "bad.toml") {
        Err(WorkpieceError::Invalid { field, message, .. }) => (field, message),
        Err(e) => (String::from("<parse>"), e.to_string()),
        Ok(_) => panic!("accepted: {text}"),
    }
}

#[test]
fn bad_parts_name_the_field() {
    let base = example();
    let cases = [
        (base.replace("mass_kg = 0.045", "mass_kg = -1.0"), "mass_kg"),
        (
            base.replace("thickness_mm = 3.0", "thickness_mm = 0.0"),
            "thickness_mm",
        ),
        (
            base.replace("friction_table = 0.45", "friction_table = 0.0"),
            "friction_table",
        ),
        (
            base.replace("reflectivity = 0.3", "reflectivity = 1.5"),
            "appearance.reflectivity",
        ),
        (
            base.replace("com_offset_mm = [0.0, 0.0]", "com_offset_mm = [500.0, 0.0]"),
            "com_offset_mm",
        ),
        (
            base.replace(
                "[[6, 6], [12, 6], [12, 12], [6, 12]]",
                "[[50, 50], [55, 50], [55, 55]]",
            ),
            "holes_mm[0]",
        ),
        (
            base.replace(
                "[[0, 0], [60, 0], [60, 18], [18, 18], [18, 60], [0, 60]]",
                "[[0, 0], [60, 60], [60, 0], [0, 60]]",
            ),
            "outline_mm",
        ),
        (
            base.replace(
                "[[0, 0], [60, 0], [60, 18], [18, 18], [18, 60], [0, 60]]",
                "[[0, 0], [200, 0], [200, 150], [0, 150]]",
            ),
            "outline_mm",
        ),
        (
            base.replace(
                "[[0, 0], [60, 0], [60, 18], [18, 18], [18, 60], [0, 60]]",
                "[[0, 0], [1, 1]]",
            ),
            "outline_mm",
        ),
    ];
    for (text, field) in cases {
        let (got, msg) = invalid(&text);
        assert_eq!(got, field, "{msg}");
    }
}

#[test]
fn unknown_and_missing_keys_are_parse_errors_naming_them() {
    let base = example();
    let err = Workpiece::from_toml(&base.replace("mass_kg", "mass_g"), "bad.toml").unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("bad.toml") && msg.contains("mass_g"), "{msg}");
    let err = Workpiece::from_toml(
        &base.replace("family = \"l_bracket\"", "family = \"gear\""),
        "bad.toml",
    )
    .unwrap_err();
    assert!(err.to_string().contains("gear"), "{err}");
    let err = Workpiece::load(Path::new("/nonexistent/part.toml")).unwrap_err();
    assert!(err.to_string().contains("/nonexistent/part.toml"));
}

#[test]
fn rim_candidates_are_the_farthest_vertices() {
    let w = Workpiece::from_toml(&example(), "x").unwrap();
    let o = &w.def.outline_mm;
    let max = o.iter().map(|p| p[0].hypot(p[1])).fold(0.0, f64::max);
    let cands = w.rim_candidates();
    assert!(!cands.is_empty());
    for i in cands {
        assert!(o[i][0].hypot(o[i][1]) >= 0.98 * max);
    }
}

#[test]
fn unknown_feature_keys_are_refused() {
    let text = example().replace("radius_mm = 4", "radius_mm = 4\ncolour = 3");
    let err = Workpiece::from_toml(&text, "bad.toml").unwrap_err();
    assert!(err.to_string().contains("colour"), "{err}");
}

#[test]
fn family_names_are_the_file_spelling_and_parse_back() {
    for f in Family::ALL {
        // The name a part file (serde, snake_case) uses is the one the command line takes.
        let serde_name = serde_json::to_value(f).unwrap();
        assert_eq!(serde_name, serde_json::Value::String(f.name().to_owned()));
        assert_eq!(f.name().parse::<Family>(), Ok(f));
    }
    let err = "washer".parse::<Family>().unwrap_err();
    assert!(err.to_string().contains("`washer`"), "{err}");
    assert!(err.to_string().contains("ring"), "{err}");
}

#[test]
fn mutated_part_files_load_or_name_what_is_wrong_never_a_panic() {
    let mut m = agile_shared::mutate::Mutator::new(85);
    let seed = example();
    let mut loaded = 0;
    for _ in 0..100_000 {
        let text = String::from_utf8_lossy(&m.mutate(seed.as_bytes())).into_owned();
        // A refusal is a typed error; that it came back instead of a panic is the check. What
        // loads is a part the rest of the system can measure.
        if let Ok(p) = Workpiece::from_toml(&text, "bent.toml") {
            assert!(p.area_mm2 > 0.0 && p.area_mm2.is_finite(), "{}", p.area_mm2);
            assert!(p.min_width.0 > 0.0, "{:?}", p.min_width);
            loaded += 1;
        }
    }
    assert!(loaded > 100, "{loaded} loaded");
}

#[test]
fn hardness_names_are_the_serialised_spelling() {
    use HardReason as H;
    for h in [
        H::HeavyOffCentre,
        H::LowFriction,
        H::ThinRim,
        H::Concave,
        H::Reflective,
        H::NearStroke,
    ] {
        let serde_name = serde_json::to_value(h).unwrap();
        assert_eq!(serde_name, serde_json::Value::String(h.name().to_owned()));
    }
}

#[test]
fn a_rectangles_major_axis_is_its_long_side_and_a_square_has_none() {
    use agile_sim::geometry::{principal_axis, rotate};
    let rect = |w: f64, h: f64, turn: f64| -> Vec<[f64; 2]> {
        [[-w, -h], [w, -h], [w, h], [-w, h]]
            .iter()
            .map(|p| rotate([p[0] / 2.0, p[1] / 2.0], turn))
            .collect()
    };
    // 80 × 40 mm turned by 0.5 rad: spreads in the ratio of the sides.
    let (angle, elongation) = principal_axis(&rect(80.0, 40.0, 0.5), &[]);
    assert!((angle - 0.5).abs() < 1e-9, "{angle}");
    assert!((elongation - 2.0).abs() < 1e-9, "{elongation}");
    let (_, square) = principal_axis(&rect(50.0, 50.0, 0.3), &[]);
    assert!((square - 1.0).abs() < 1e-9, "{square}");
    // A hole off the middle of a square makes it longer the other way: 50 × 50 with a
    // 10 × 50 mm strip cut out at one side is a 40 × 50 rectangle plus nothing.
    let mut strip = rect(10.0, 50.0, 0.0)
        .iter()
        .map(|p| [p[0] + 20.0, p[1]])
        .collect::<Vec<_>>();
    strip.reverse(); // holes run clockwise
    let (angle, elongation) = principal_axis(&rect(50.0, 50.0, 0.0), &[strip]);
    assert!(
        (angle.abs() - std::f64::consts::FRAC_PI_2).abs() < 1e-9,
        "{angle}"
    );
    assert!((elongation - 1.25).abs() < 1e-9, "{elongation}");
}
