//! A task remembers that a flip let the part fall back across the relocation that follows it,
//! so the next flip lets go past vertical (did-080 in the closed loop: its second flip, planned
//! after a relocation, let go short of vertical again and fell back again).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

#[allow(dead_code)] // this file uses the look fixture, not the look ticks
mod common {
    pub mod cell;
    pub mod look;
}
use agile_edge::agent::TaskEvent;
use agile_shared::config::{EdgeConfig, FlipSupport};
use common::cell::Cell;
use common::look::back_up_at;

/// A cell choosing each flip's support, assuming the table's friction is `mu`.
fn choosing(mu: f64) -> Cell {
    let mut cfg = EdgeConfig::default();
    cfg.primitives.flip_support = FlipSupport::Choose;
    cfg.primitives.table_friction = mu;
    Cell::with(cfg)
}

/// The flip choices told so far: (flip, demand, after_pivot).
fn choices(cell: &Cell) -> Vec<(&'static str, f64, bool)> {
    cell.events
        .iter()
        .filter_map(|e| match e {
            TaskEvent::FlipChosen {
                flip,
                demand,
                after_pivot,
                ..
            } => Some((*flip, *demand, *after_pivot)),
            _ => None,
        })
        .collect()
}

#[test]
fn a_flip_that_let_the_part_fall_back_is_remembered_across_the_relocation_after_it() {
    let mut cell = Cell::new();
    // Back up in reach: flipped where it lies.
    cell.look_then_run(back_up_at(0.42));
    assert!(cell.events.contains(&TaskEvent::Phase {
        primitive: "pivot_flip",
        phase: "clear",
    }));
    // Still back up, now too far out to flip: moved toward the base first.
    cell.look_then_run(back_up_at(0.62));
    assert!(
        cell.events
            .iter()
            .any(|e| matches!(e, TaskEvent::Relocating { .. })),
        "{:?}",
        cell.events
    );
    assert!(cell.events.contains(&TaskEvent::Phase {
        primitive: "pick_place",
        phase: "retreat",
    }));
    // Still back up after the move: the flip that follows lets go past vertical.
    for _ in 0..3 {
        cell.tick(Some(back_up_at(0.50)));
    }
    assert_eq!(cell.planner.after_flip, [false, true, true]);
}

#[test]
fn a_pivot_the_assumed_friction_covers_is_made_on_the_table_and_after_it_fell_back_in_the_air() {
    // The fixture's part, 10 cm long and 1 cm thick, pinched 8 mm inside its rim with its
    // centroid halfway: the pivot asks about 0.4 of the table's friction.
    let mut cell = choosing(0.6);
    cell.look_then_run(back_up_at(0.42));
    let first = choices(&cell);
    assert_eq!(first.len(), 1, "{:?}", cell.events);
    assert_eq!((first[0].0, first[0].2), ("pivot_flip", false));
    assert!(first[0].1 > 0.3 && first[0].1 < 0.45, "{first:?}");
    assert!(cell.events.contains(&TaskEvent::Phase {
        primitive: "pivot_flip",
        phase: "clear",
    }));
    // Still back up: the pivot let it fall back, so the next attempt turns it in the air,
    // whatever the friction would allow.
    cell.look_then_run(back_up_at(0.42));
    let second = choices(&cell);
    assert_eq!(second.len(), 2, "{:?}", cell.events);
    assert_eq!((second[1].0, second[1].2), ("direct_flip", true));
    assert!(cell.events.contains(&TaskEvent::Phase {
        primitive: "direct_flip",
        phase: "aerial_rotation",
    }));
}

#[test]
fn a_pivot_asking_more_friction_than_assumed_is_made_in_the_air_from_the_first_attempt() {
    let mut cell = choosing(0.3);
    cell.look_then_run(back_up_at(0.42));
    let c = choices(&cell);
    assert_eq!(c.len(), 1, "{:?}", cell.events);
    assert_eq!((c[0].0, c[0].2), ("direct_flip", false));
    assert!(c[0].1 > 0.3, "{c:?}");
    assert!(!cell.events.contains(&TaskEvent::Phase {
        primitive: "pivot_flip",
        phase: "leverage_rotation",
    }));
}

#[test]
fn a_configured_support_is_used_without_a_choice() {
    let mut cell = Cell::new();
    cell.look_then_run(back_up_at(0.42));
    cell.look_then_run(back_up_at(0.42));
    assert!(choices(&cell).is_empty(), "{:?}", cell.events);
    assert!(!cell.events.contains(&TaskEvent::Primitive("direct_flip")));
}
