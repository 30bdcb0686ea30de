//! Task events as the wire's event messages.

use crate::agent::TaskEvent;
use agile_shared::wire::{EventKind, Level, ShadowStatus};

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
        TaskEvent::Contact { primitive, contact } => vec![(
            Level::Warn,
            EventKind::Fault {
                code: "contact".into(),
                detail: format!(
                    "{primitive} {} met the table {:.1} mm above the plan ({:.0} N): held, \
                     going on to the table where it is",
                    contact.phase,
                    contact.table_offset_m * 1000.0,
                    contact.force_n
                ),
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
        TaskEvent::Shadow {
            version,
            live_version,
            status,
            detail,
        } => vec![(
            match status {
                ShadowStatus::Started | ShadowStatus::Promoted => Level::Info,
                ShadowStatus::RolledBack | ShadowStatus::Dropped => Level::Warn,
            },
            EventKind::Shadow {
                version: version.clone(),
                live_version: live_version.clone(),
                status: *status,
                detail: detail.clone(),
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
        TaskEvent::FlipChosen {
            flip,
            demand,
            assumed,
            after_pivot,
        } => vec![(
            Level::Info,
            EventKind::Fault {
                code: "flip_choice".into(),
                detail: if *after_pivot {
                    format!("{flip}: a pivot of this task let the part fall back")
                } else if demand <= assumed {
                    format!(
                        "{flip}: the pivot asks {demand:.2} of the table's friction, within \
                         the {assumed:.2} assumed"
                    )
                } else {
                    format!(
                        "{flip}: the pivot would ask {demand:.2} of the table's friction, more \
                         than the {assumed:.2} assumed"
                    )
                },
            },
        )],
        TaskEvent::Replanning { rest } => vec![(
            Level::Warn,
            EventKind::Fault {
                code: "replan".into(),
                detail: format!("{rest} after the approach: looking again before the grasp"),
            },
        )],
        TaskEvent::Rechecking { to_m } => vec![(
            Level::Warn,
            EventKind::Fault {
                code: "recheck".into(),
                detail: format!(
                    "every vote reads the part back up after a pick-and-place carried it front \
                     up, so one of the two places misread it: carrying it to ({:.0}, {:.0}) mm, \
                     away from both, to look there before any flip",
                    to_m[0] * 1000.0,
                    to_m[1] * 1000.0
                ),
            },
        )],
        TaskEvent::Rechecked { front_up } => vec![(
            Level::Info,
            EventKind::Fault {
                code: "rechecked".into(),
                detail: if *front_up {
                    "front up at the third place: the contradicting looks were misreads"
                } else {
                    "back up at the third place too: flipping it"
                }
                .into(),
            },
        )],
        TaskEvent::MisreadOverruled => vec![(
            Level::Warn,
            EventKind::Fault {
                code: "misread".into(),
                detail: "the look reads back up a part seen front up at the third place and \
                         carried by a pick-and-place since: taken as front up"
                    .into(),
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

#[cfg(test)]
mod tests {
    use super::*;

    fn codes(e: &TaskEvent) -> Vec<(Level, String)> {
        to_wire(e, 3, 0, 1_000_000_000)
            .into_iter()
            .map(|(level, kind)| match kind {
                EventKind::Fault { code, .. } => (level, code),
                other => (level, format!("{other:?}")),
            })
            .collect()
    }

    #[test]
    fn a_guarded_contact_is_told_with_how_much_higher_the_table_was() {
        let e = TaskEvent::Contact {
            primitive: "pick_place",
            contact: crate::primitives::Contact {
                phase: "descend",
                force_n: 13.6,
                table_offset_m: 0.0051,
            },
        };
        assert_eq!(codes(&e), [(Level::Warn, "contact".to_string())]);
        let EventKind::Fault { detail, .. } = &to_wire(&e, 3, 0, 0)[0].1 else {
            panic!("a fault");
        };
        assert!(
            detail.contains("pick_place descend met the table 5.1 mm above the plan (14 N)"),
            "{detail}"
        );
    }

    #[test]
    fn a_recheck_is_told_as_faults_a_person_can_follow() {
        assert_eq!(
            codes(&TaskEvent::Rechecking { to_m: [0.4, 0.12] }),
            [(Level::Warn, "recheck".to_string())]
        );
        let to = to_wire(&TaskEvent::Rechecking { to_m: [0.4, 0.12] }, 3, 0, 0);
        let EventKind::Fault { detail, .. } = &to[0].1 else {
            panic!("{to:?}");
        };
        assert!(detail.contains("(400, 120) mm"), "{detail}");
        assert_eq!(
            codes(&TaskEvent::Rechecked { front_up: false }),
            [(Level::Info, "rechecked".to_string())]
        );
        assert_eq!(
            codes(&TaskEvent::MisreadOverruled),
            [(Level::Warn, "misread".to_string())]
        );
    }

    #[test]
    fn a_flip_choice_is_told_with_the_friction_it_was_chosen_by() {
        let detail = |e: &TaskEvent| match &to_wire(e, 3, 0, 0)[..] {
            [(Level::Info, EventKind::Fault { code, detail })] if code == "flip_choice" => {
                detail.clone()
            }
            other => panic!("{other:?}"),
        };
        let air = detail(&TaskEvent::FlipChosen {
            flip: "direct_flip",
            demand: 0.41,
            assumed: 0.3,
            after_pivot: false,
        });
        assert!(
            air.contains("ask 0.41") && air.contains("more than the 0.30"),
            "{air}"
        );
        let table = detail(&TaskEvent::FlipChosen {
            flip: "pivot_flip",
            demand: 0.21,
            assumed: 0.3,
            after_pivot: false,
        });
        assert!(
            table.starts_with("pivot_flip") && table.contains("within"),
            "{table}"
        );
        let again = detail(&TaskEvent::FlipChosen {
            flip: "direct_flip",
            demand: 0.21,
            assumed: 0.3,
            after_pivot: true,
        });
        assert!(again.contains("fall back"), "{again}");
    }
}
