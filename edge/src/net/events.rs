//! Task events as the wire's event messages.

use crate::agent::TaskEvent;
use agile_shared::wire::{EventKind, Level};

/// The wire form of `e`, for task `task_id` started at `started_ns` (same clock as `at_ns`).
pub fn to_wire(
    e: &TaskEvent,
    task_id: u64,
    started_ns: u64,
    at_ns: u64,
) -> Vec<(Level, EventKind)> {
    let duration_s = at_ns.saturating_sub(started_ns) as f64 / 1e9;
    let outcome = |outcome: &str| EventKind::Outcome {
        task_id,
        outcome: outcome.to_string(),
        duration_s,
    };
    match e {
        TaskEvent::Primitive(p) => vec![(
            Level::Info,
            EventKind::Phase {
                task_id,
                primitive: (*p).to_string(),
                phase: "start".into(),
            },
        )],
        TaskEvent::Phase { primitive, phase } => vec![(
            Level::Info,
            EventKind::Phase {
                task_id,
                primitive: (*primitive).to_string(),
                phase: (*phase).to_string(),
            },
        )],
        TaskEvent::WatchdogHold { age_ms } => vec![(
            Level::Warn,
            EventKind::Fault {
                code: "watchdog".into(),
                detail: format!("perception is {age_ms:.0} ms old: holding the approach"),
            },
        )],
        TaskEvent::WatchdogResume => vec![(
            Level::Info,
            EventKind::Fault {
                code: "watchdog_cleared".into(),
                detail: "fresh perception: the approach resumes".into(),
            },
        )],
        TaskEvent::HomingFailed(why) => vec![(
            Level::Error,
            EventKind::Fault {
                code: "homing".into(),
                detail: why.clone(),
            },
        )],
        TaskEvent::ModelSwapped { version, previous } => vec![(
            Level::Info,
            EventKind::ModelSwapped {
                version: version.clone(),
                previous: previous.clone(),
            },
        )],
        TaskEvent::Relocating { flip, shift_m } => vec![(
            Level::Warn,
            EventKind::Fault {
                code: "relocate".into(),
                detail: format!(
                    "{flip} here: moving the part {:.0} mm (x {:+.0}, y {:+.0} mm) first",
                    shift_m[0].hypot(shift_m[1]) * 1000.0,
                    shift_m[0] * 1000.0,
                    shift_m[1] * 1000.0
                ),
            },
        )],
        TaskEvent::Replanning { rest } => vec![(
            Level::Warn,
            EventKind::Fault {
                code: "replan".into(),
                detail: format!("{rest} after the approach: looking again before the grasp"),
            },
        )],
        TaskEvent::Succeeded => vec![(Level::Info, outcome("success"))],
        TaskEvent::Failed(f) => vec![
            (
                Level::Error,
                EventKind::Fault {
                    code: f.code().into(),
                    detail: f.to_string(),
                },
            ),
            (Level::Error, outcome(f.code())),
        ],
    }
}
