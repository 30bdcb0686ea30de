//! A user's part files by path or glob: every file loads or the set is refused naming the file;
//! names are unique and never a catalog part's; a glob matching nothing is let through, listed.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_sim::part_files::{load, load_beside_catalog, PartFilesError};
use std::path::{Path, PathBuf};

fn example() -> String {
    std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../configs/parts/example-bracket.toml"
    ))
    .unwrap()
}

/// The example bracket renamed `name`, written to `dir/file`.
fn part(dir: &Path, file: &str, name: &str) -> PathBuf {
    let text = example().replace("name = \"example-bracket\"", &format!("name = \"{name}\""));
    let p = dir.join(file);
    std::fs::write(&p, text).unwrap();
    p
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("agile-part-files-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

#[test]
fn globs_and_paths_load_every_part_once_in_sorted_order() {
    let d = dir("ok");
    part(&d, "b.toml", "plate-b");
    part(&d, "a.toml", "plate-a");
    std::fs::write(d.join("notes.txt"), "not a part").unwrap();
    std::fs::create_dir_all(d.join("sub.toml")).unwrap(); // a folder the glob meets
    let empty = format!("{}/none/*.toml", s(&d));
    let got = load(
        &[
            format!("{}/*.toml", s(&d)),
            s(&d.join("a.toml")),
            empty.clone(),
        ],
        &["did-000"],
    )
    .unwrap();
    assert_eq!(got.names(), ["plate-a", "plate-b"]);
    assert_eq!(got.parts[0].0, d.join("a.toml"));
    assert_eq!(got.unmatched, [empty]);
    assert_eq!(got.workpieces()[1].name(), "plate-b");
}

#[test]
fn a_broken_file_among_good_ones_is_named_and_nothing_loads() {
    let d = dir("broken");
    part(&d, "a.toml", "plate-a");
    std::fs::write(
        d.join("b.toml"),
        example().replace("thickness_mm = 3.0", "thickness_mm = -1.0"),
    )
    .unwrap();
    let e = load(&[format!("{}/*.toml", s(&d))], &[]).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, PartFilesError::Load { .. }), "{msg}");
    assert!(
        msg.contains(&s(&d.join("b.toml"))) && msg.contains("thickness_mm"),
        "{msg}"
    );
    // Syntax errors name the file once, with toml's line.
    std::fs::write(d.join("b.toml"), "name = \n").unwrap();
    let msg = load(&[format!("{}/*.toml", s(&d))], &[])
        .unwrap_err()
        .to_string();
    assert_eq!(msg.matches("b.toml").count(), 1, "{msg}");
    // A file named outright that is not there is an error, not a warning.
    let msg = load(&[s(&d.join("missing.toml"))], &[])
        .unwrap_err()
        .to_string();
    assert!(msg.contains("missing.toml"), "{msg}");
    // So is a glob that is not one.
    let e = load(&[format!("{}/[*.toml", s(&d))], &[]).unwrap_err();
    assert!(matches!(e, PartFilesError::Pattern { .. }), "{e}");
}

#[test]
fn names_are_unique_and_never_a_catalog_parts() {
    let d = dir("names");
    part(&d, "a.toml", "plate");
    part(&d, "b.toml", "plate");
    let msg = load(&[format!("{}/*.toml", s(&d))], &[])
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("a.toml") && msg.contains("b.toml") && msg.contains("`plate`"),
        "{msg}"
    );
    std::fs::remove_file(d.join("b.toml")).unwrap();
    part(&d, "c.toml", "did-007");
    let e = load(&[format!("{}/*.toml", s(&d))], &["did-007"]).unwrap_err();
    assert!(matches!(e, PartFilesError::CatalogName { .. }), "{e}");
    assert!(e.to_string().contains("c.toml"), "{e}");
    // Beside the catalog itself: its names are taken.
    let e = load_beside_catalog(&[format!("{}/*.toml", s(&d))]).unwrap_err();
    assert!(matches!(e, PartFilesError::CatalogName { .. }), "{e}");
    std::fs::remove_file(d.join("c.toml")).unwrap();
    let ok = load_beside_catalog(&[format!("{}/*.toml", s(&d))]).unwrap();
    assert_eq!(ok.names(), ["plate"]);
}

#[test]
fn a_part_wider_than_the_gripper_stroke_is_still_refused_by_the_loader() {
    let d = dir("wide");
    let wide = example()
        .replace("name = \"example-bracket\"", "name = \"wide\"")
        .replace(
            "outline_mm = [[0, 0], [60, 0], [60, 18], [18, 18], [18, 60], [0, 60]]",
            "outline_mm = [[0, 0], [120, 0], [120, 100], [0, 100]]",
        )
        .replace(
            "holes_mm = [[[6, 6], [12, 6], [12, 12], [6, 12]]]",
            "holes_mm = []",
        );
    std::fs::write(d.join("wide.toml"), wide).unwrap();
    let msg = load(&[format!("{}/*.toml", s(&d))], &[])
        .unwrap_err()
        .to_string();
    assert!(msg.contains("wide.toml") && msg.contains("stroke"), "{msg}");
}

#[test]
fn the_outside_the_generator_catalog_loads_and_names_its_sources() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../configs/parts/real");
    let got = load(&[format!("{dir}/*.toml")], &[]).unwrap();
    assert!(got.parts.len() >= 20, "{} parts", got.parts.len());
    for (file, part) in &got.parts {
        let text = std::fs::read_to_string(file).unwrap();
        // Every file says where its dimensions come from, in its opening comment.
        let header: String = text.lines().take_while(|l| l.starts_with('#')).collect();
        assert!(header.len() > 100, "{}: no source comment", file.display());
        assert!(
            header.contains("outside the generator"),
            "{}",
            file.display()
        );
        assert!(part.min_width.0 <= 85.0, "{}", part.name());
        assert!(!part.name().starts_with("did-"), "{}", part.name());
    }
    // What the generator does not draw: sub-millimetre, near the stroke, a T and a U.
    let thinnest = got
        .parts
        .iter()
        .map(|(_, p)| p.def.thickness_mm)
        .fold(f64::MAX, f64::min);
    assert!(thinnest < 1.0, "{thinnest}");
    assert!(got.parts.iter().any(|(_, p)| p.min_width.0 >= 75.0));
    assert!(got.names().iter().any(|n| n == "t-plate-3in"));
    assert!(got.names().iter().any(|n| n == "strut-channel-slice"));
}
