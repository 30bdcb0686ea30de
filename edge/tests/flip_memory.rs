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
use common::cell::Cell;
use common::look::back_up_at;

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
