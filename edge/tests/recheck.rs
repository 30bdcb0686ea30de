//! A part read back up right after a pick-and-place carried it front up is looked at again where
//! it was seen front up before anything flips it (did-041 at N = 5 in docs/fewshot.md: an
//! adapted model misread the ring on the goal on every look, and the agent flipped a front-up
//! ring until it gave up).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

#[allow(dead_code)] // this file uses the look fixtures, not the look ticks
mod common {
    pub mod cell;
    pub mod look;
}
use agile_edge::agent::TaskEvent;
use agile_shared::config::EdgeConfig;
use common::cell::Cell;
use common::look::{back_up_at_xy, front_up_at};

/// Where the part is first seen front up: 130 mm from the goal.
const SEEN: [f64; 2] = [0.40, 0.12];

fn goal() -> [f64; 2] {
    EdgeConfig::default().task.goal_xy_m
}

fn started(cell: &Cell) -> Vec<&'static str> {
    cell.events
        .iter()
        .filter_map(|e| match e {
            TaskEvent::Primitive(p) => Some(*p),
            _ => None,
        })
        .collect()
}

/// Whether a flip has started, where the part lies or after a move to where it can run.
fn turning_over(cell: &Cell) -> bool {
    cell.events.iter().any(|e| {
        matches!(
            e,
            TaskEvent::Primitive("pivot_flip") | TaskEvent::Relocating { .. }
        )
    })
}

/// Seen front up at [`SEEN`], carried to the goal, then read back up there by every vote.
fn placed_then_contradicted() -> Cell {
    let mut cell = Cell::new();
    cell.look_then_run(front_up_at(SEEN[0], SEEN[1]));
    let g = goal();
    cell.look_then_run(back_up_at_xy(g[0], g[1]));
    cell
}

#[test]
fn a_placed_part_read_back_up_is_carried_back_and_looked_at_before_any_flip() {
    let mut cell = placed_then_contradicted();
    assert!(
        cell.events.contains(&TaskEvent::Rechecking { to_m: SEEN }),
        "{:?}",
        cell.events
    );
    assert_eq!(started(&cell), ["pick_place", "pick_place"]);
    assert_eq!(cell.planner.goals, [goal(), SEEN]);
    // Front up there: back to the goal, and the goal's misread is overruled.
    cell.look_then_run(front_up_at(SEEN[0], SEEN[1]));
    assert!(cell
        .events
        .contains(&TaskEvent::Rechecked { front_up: true }));
    let g = goal();
    for _ in 0..3 {
        cell.tick(Some(back_up_at_xy(g[0], g[1])));
    }
    assert!(cell.events.contains(&TaskEvent::MisreadOverruled));
    assert_eq!(cell.events.last(), Some(&TaskEvent::Succeeded));
    assert_eq!(started(&cell), ["pick_place"; 3]);
    assert_eq!(cell.task.outcome(), Some(&Ok(())));
}

#[test]
fn a_part_read_back_up_where_it_was_seen_front_up_is_flipped() {
    let mut cell = placed_then_contradicted();
    for _ in 0..3 {
        cell.tick(Some(back_up_at_xy(SEEN[0], SEEN[1])));
    }
    assert!(cell
        .events
        .contains(&TaskEvent::Rechecked { front_up: false }));
    assert!(!cell.events.contains(&TaskEvent::MisreadOverruled));
    assert!(turning_over(&cell), "{:?}", cell.events);
    assert_eq!(started(&cell).len(), 3);
    assert_eq!(cell.task.outcome(), None);
}

#[test]
fn a_contradiction_near_where_the_part_was_seen_front_up_is_believed() {
    let g = goal();
    let mut cell = Cell::new();
    // Seen front up 20 mm off the goal, nudged onto it: a misread there would repeat.
    cell.look_then_run(front_up_at(g[0] - 0.02, g[1]));
    for _ in 0..3 {
        cell.tick(Some(back_up_at_xy(g[0], g[1])));
    }
    assert!(
        !cell
            .events
            .iter()
            .any(|e| matches!(e, TaskEvent::Rechecking { .. })),
        "{:?}",
        cell.events
    );
    assert!(turning_over(&cell), "{:?}", cell.events);
    assert_eq!(started(&cell).len(), 2);
}
