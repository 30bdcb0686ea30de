//! DID-127-sim: size, split, determinism, and that hardness is measured.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_sim::catalog::{did127, Split, DID127_SEED, EASY, HARD};
use agile_sim::workpiece::{HardReason, GRIPPER_STROKE_MM};
use std::collections::HashSet;

#[test]
fn catalog_has_75_easy_and_52_hard_parts() {
    let cat = did127(DID127_SEED).unwrap();
    assert_eq!(cat.len(), 127);
    assert_eq!((EASY, HARD), (75, 52));
    assert_eq!(cat.iter().filter(|c| !c.is_hard()).count(), 75);
    assert_eq!(cat.iter().filter(|c| c.is_hard()).count(), 52);
    assert!(cat[..75].iter().all(|c| !c.is_hard()) && cat[75..].iter().all(|c| c.is_hard()));
    for (i, c) in cat.iter().enumerate() {
        assert_eq!(c.index, i);
        assert_eq!(c.part.name(), format!("did-{i:03}"));
        // Stored reasons are exactly what the measurement says.
        assert_eq!(c.hard, c.part.hard_reasons());
    }
}

#[test]
fn every_hard_reason_and_many_families_are_covered() {
    let cat = did127(DID127_SEED).unwrap();
    let reasons: HashSet<HardReason> = cat.iter().flat_map(|c| c.hard.iter().copied()).collect();
    assert_eq!(reasons.len(), 6, "{reasons:?}");
    let families: HashSet<_> = cat.iter().map(|c| c.part.def.family).collect();
    assert!(families.len() >= 10, "{families:?}");
}

#[test]
fn every_part_fits_the_gripper_and_held_out_parts_exist_in_both_subsets() {
    let cat = did127(DID127_SEED).unwrap();
    assert!(cat.iter().all(|c| c.part.min_width.0 <= GRIPPER_STROKE_MM));
    let held_easy = cat
        .iter()
        .filter(|c| !c.is_hard() && c.split == Split::HeldOut)
        .count();
    let held_hard = cat
        .iter()
        .filter(|c| c.is_hard() && c.split == Split::HeldOut)
        .count();
    assert_eq!((held_easy, held_hard), (15, 10));
}

#[test]
fn catalog_is_deterministic_in_its_seed() {
    let a = did127(DID127_SEED).unwrap();
    let b = did127(DID127_SEED).unwrap();
    let c = did127(DID127_SEED + 1).unwrap();
    assert!(a.iter().zip(&b).all(|(x, y)| x.part == y.part));
    assert!(a.iter().zip(&c).any(|(x, y)| x.part != y.part));
}
