//! Key expressions and robot ids.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_shared::keyexpr::{all_alive, all_robots, parse_key, KeyError, RobotId, Topic};

#[test]
fn builds_every_topic_key() {
    let id = RobotId::new("cell-3").unwrap();
    let keys: Vec<String> = Topic::ALL.iter().map(|t| id.key(*t)).collect();
    assert_eq!(
        keys,
        [
            "agile/robot/cell-3/state",
            "agile/robot/cell-3/anchor",
            "agile/robot/cell-3/camera/color",
            "agile/robot/cell-3/event",
            "agile/robot/cell-3/metrics",
            "agile/robot/cell-3/alive",
            "agile/robot/cell-3/model",
            "agile/robot/cell-3/cmd",
            "agile/robot/cell-3/frame",
            "agile/robot/cell-3/estop",
            "agile/robot/cell-3/shadow",
            "agile/robot/cell-3/camera/depth",
        ]
    );
    assert_eq!(all_robots(), "agile/robot/**");
    assert_eq!(all_alive(), "agile/robot/*/alive");
}

#[test]
fn parse_inverts_build() {
    let id = RobotId::new("line_2.arm-1").unwrap();
    for t in Topic::ALL {
        assert_eq!(parse_key(&id.key(t)).unwrap(), (id.clone(), t));
    }
    assert!(matches!(
        parse_key("agile/robot/a/nope"),
        Err(KeyError::UnknownTopic { .. })
    ));
    assert!(matches!(
        parse_key("other/a/state"),
        Err(KeyError::NotOurs(_))
    ));
}

#[test]
fn robot_ids_with_zenoh_specials_are_rejected() {
    assert_eq!(RobotId::new(""), Err(KeyError::EmptyId));
    for bad in ["a*", "a/b", "$x", "a?b", "a#", "a b", "é"] {
        assert!(
            matches!(RobotId::new(bad), Err(KeyError::BadChar { .. })),
            "{bad} accepted"
        );
    }
    assert!(matches!(
        RobotId::new("x".repeat(65)),
        Err(KeyError::TooLong(_))
    ));
    // Deserialising goes through the same check.
    assert!(serde_json::from_str::<RobotId>("\"a/b\"").is_err());
    assert_eq!(
        serde_json::from_str::<RobotId>("\"ok-1\"")
            .unwrap()
            .as_str(),
        "ok-1"
    );
}
