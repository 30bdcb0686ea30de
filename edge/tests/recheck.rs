//! A part read back up right after a pick-and-place carried it front up is looked at again at a
//! third place, away from where it was read either way, before anything flips it (did-041 in
//! docs/fewshot.md: adapted models misread the ring at one place on every look — on the goal,
//! or where it started — and read it right elsewhere).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

#[allow(dead_code)] // this file uses the look fixtures, not the look ticks
mod common {
    pub mod cell;
    pub mod look;
}
use agile_edge::agent::plan::VIEW_MARGIN_PX;
use agile_edge::agent::recheck::{Places, MIN_APART_M, SHIFT_M};
use agile_edge::agent::TaskEvent;
use agile_shared::config::EdgeConfig;
use agile_vision::camera::{MountedCamera, PinholeCamera};
use common::cell::Cell;
use common::look::{back_up_at_xy, front_up_at};
use nalgebra::{Point3, Vector3};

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
fn placed_then_contradicted(cell: &mut Cell) {
    cell.look_then_run(front_up_at(SEEN[0], SEEN[1]));
    let g = goal();
    for _ in 0..3 {
        cell.tick(Some(back_up_at_xy(g[0], g[1])));
    }
}

/// Where each [`TaskEvent::Rechecking`] was to take the part, in order.
fn rechecks(cell: &Cell) -> Vec<[f64; 2]> {
    cell.events
        .iter()
        .filter_map(|e| match e {
            TaskEvent::Rechecking { to_m } => Some(*to_m),
            _ => None,
        })
        .collect()
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Runs the primitive started, until the task looks again.
fn run_primitive(cell: &mut Cell) {
    let mut ticks = 0;
    while cell.tick(None) {
        ticks += 1;
        assert!(ticks < 50_000, "{:?}", cell.events);
    }
}

#[test]
fn a_placed_part_read_back_up_is_carried_to_a_third_place_and_looked_at_before_any_flip() {
    let mut cell = Cell::new();
    placed_then_contradicted(&mut cell);
    let to = rechecks(&cell);
    assert_eq!(to.len(), 1, "{:?}", cell.events);
    let third = to[0];
    assert!(dist(third, SEEN) >= MIN_APART_M, "{third:?}");
    assert!((dist(third, goal()) - SHIFT_M).abs() < 1e-6, "{third:?}");
    assert!(!turning_over(&cell));
    assert_eq!(started(&cell), ["pick_place", "pick_place"]);
    assert_eq!(cell.planner.goals, [goal(), third]);
    run_primitive(&mut cell);
    // Front up there: to the goal, where the misread is overruled.
    cell.look_then_run(front_up_at(third[0], third[1]));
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
    assert_eq!(cell.planner.goals, [goal(), third, goal()]);
    assert_eq!(cell.task.outcome(), Some(&Ok(())));
}

#[test]
fn a_part_read_back_up_at_the_third_place_is_flipped() {
    let mut cell = Cell::new();
    placed_then_contradicted(&mut cell);
    run_primitive(&mut cell);
    let third = rechecks(&cell)[0];
    for _ in 0..3 {
        cell.tick(Some(back_up_at_xy(third[0], third[1])));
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
fn a_third_place_out_of_reach_gives_way_to_the_next() {
    let mut cell = Cell::new();
    let g = goal();
    // Only the goal and where the part was first seen can be reached.
    cell.planner.refuse = Some(Box::new(move |to| {
        dist(to, g) > 1e-9 && dist(to, SEEN) > 1e-9
    }));
    let mut first = None;
    cell.look_then_run(front_up_at(SEEN[0], SEEN[1]));
    for _ in 0..3 {
        cell.tick(Some(back_up_at_xy(g[0], g[1])));
        first = first.or(rechecks(&cell).first().copied());
    }
    let to = rechecks(&cell);
    assert!(to.len() >= 2, "{:?}", cell.events);
    assert_eq!(Some(to[0]), first);
    assert!(to.windows(2).all(|w| dist(w[0], w[1]) > 1e-3), "{to:?}");
    // None reachable: the contradicting look is believed, on a fresh look, and the part flipped.
    assert!(!cell
        .events
        .iter()
        .any(|e| matches!(e, TaskEvent::Rechecked { .. })));
    for _ in 0..3 {
        cell.tick(Some(back_up_at_xy(g[0], g[1])));
    }
    assert!(turning_over(&cell), "{:?}", cell.events);
    assert_eq!(rechecks(&cell).len(), to.len(), "rechecked once only");
}

#[test]
fn the_next_reachable_third_place_is_the_one_carried_to() {
    let mut cell = Cell::new();
    let g = goal();
    let mut best = Cell::new();
    placed_then_contradicted(&mut best);
    let refused = rechecks(&best)[0];
    cell.planner.refuse = Some(Box::new(move |to| dist(to, refused) < 1e-9));
    placed_then_contradicted(&mut cell);
    let to = rechecks(&cell);
    assert_eq!(to.len(), 2, "{:?}", cell.events);
    assert_eq!(to[0], refused);
    assert!(dist(to[1], SEEN) >= MIN_APART_M && dist(to[1], refused) > 1e-3);
    assert_eq!(started(&cell), ["pick_place", "pick_place"]);
    assert_eq!(cell.planner.goals, [g, to[0], to[1]]);
}

/// Every place `places` offers, best first.
fn all(places: &Places) -> Vec<[f64; 2]> {
    (0..).map_while(|i| places.get(i)).collect()
}

#[test]
fn third_places_keep_away_from_where_the_part_was_read_front_up_farthest_first() {
    let now = back_up_at_xy(0.45, 0.0);
    // Read front up 80 mm toward +x: the place in that direction coincides with it.
    let front = [0.53, 0.0];
    let places = all(&Places::around(&now, front, None));
    assert_eq!(places.len(), 7, "{places:?}");
    assert!(dist(places[0], [0.37, 0.0]) < 1e-9, "{places:?}");
    assert!(places
        .windows(2)
        .all(|w| dist(w[0], front) >= dist(w[1], front)));
    assert!(places.iter().all(|&p| dist(p, front) >= MIN_APART_M));
    assert!(places
        .iter()
        .all(|&p| (dist(p, [0.45, 0.0]) - SHIFT_M).abs() < 1e-9));
}

#[test]
fn no_third_place_is_offered_out_of_the_cameras_view() {
    // The simulated cell's camera: 0.70 m above the goal.
    let cam = MountedCamera::overhead(PinholeCamera::default(), Vector3::new(0.45, 0.0, 0.70));
    let now = back_up_at_xy(0.45, 0.0);
    let places = all(&Places::around(&now, [0.30, 0.10], Some(&cam)));
    assert_eq!(
        places.len(),
        8,
        "all around the goal are in view: {places:?}"
    );
    for p in &places {
        let d = Vector3::new(p[0] - 0.45, p[1], 0.0);
        for q in [now.centroid, now.anchor, now.pivot.unwrap()] {
            assert!(cam.sees(&(q + d), VIEW_MARGIN_PX), "{p:?}");
        }
    }
    // 30 mm inside the image's edge (along +y), only the places back toward the middle stay
    // in view.
    let mut y = 0.0;
    while cam.sees(&Point3::new(0.45, y + 0.03, 0.01), VIEW_MARGIN_PX) {
        y += 0.005;
    }
    let edge = back_up_at_xy(0.45, y);
    let inward = all(&Places::around(&edge, [0.0, 0.0], Some(&cam)));
    assert!(!inward.is_empty() && inward.len() < 8, "{inward:?}");
    assert!(inward.iter().all(|p| p[1] < y + 1e-9), "{y}: {inward:?}");
    // Out of view altogether: none.
    let far = back_up_at_xy(0.45, 10.0);
    assert!(all(&Places::around(&far, [0.0, 0.0], Some(&cam))).is_empty());
}
