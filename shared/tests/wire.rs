//! Every wire message round-trips; bad bytes are errors, never panics.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_shared::manifest::{DType, ModelManifest, Normalization, TensorSpec};
use agile_shared::wire::*;
use std::collections::BTreeMap;

fn h(seq: u64) -> Header {
    Header {
        schema: 1,
        stamp_ns: 1_700_000_000_123_456_789,
        seq,
    }
}

fn roundtrip<T: WireMessage + PartialEq + std::fmt::Debug>(msg: T) -> Vec<u8> {
    let bytes = encode(&msg).expect("encodes");
    let back: T = decode(&bytes).expect("decodes");
    assert_eq!(back, msg);
    bytes
}

fn state() -> StateMsg {
    StateMsg {
        header: h(3),
        q_rad: [0.1, -1.2, 1.4, -1.7, -1.5, 0.3],
        qd_rad_s: [0.0, 0.01, -0.02, 0.0, 0.0, 0.5],
        q_cmd_rad: [0.1, -1.2, 1.4, -1.7, -1.5, 0.31],
        tcp: Pose {
            position_m: [0.45, 0.02, 0.2],
            orientation_xyzw: [1.0, 0.0, 0.0, 0.0],
        },
        wrench: Wrench {
            force_n: [0.1, -0.2, -3.0],
            torque_nm: [0.0, 0.01, 0.0],
        },
        gripper: GripperState {
            width_mm: 42.5,
            force_n: 60.0,
            object_detected: true,
        },
        mode: RobotMode::Running,
    }
}

fn manifest() -> ModelManifest {
    ModelManifest {
        version: "anchor-base-1".into(),
        parent_version: None,
        sha256: "ab".repeat(32),
        inputs: vec![TensorSpec {
            name: "rgbd".into(),
            shape: vec![-1, 4, 240, 320],
            dtype: DType::F32,
        }],
        outputs: vec![TensorSpec {
            name: "heatmaps".into(),
            shape: vec![-1, 2, 60, 80],
            dtype: DType::F32,
        }],
        normalization: Normalization {
            channels: vec!["r".into(), "g".into(), "b".into(), "depth".into()],
            scale: vec![255.0, 255.0, 255.0, 1.0],
            mean: vec![0.5; 4],
            std: vec![0.25; 4],
        },
        created_unix_s: 1_765_000_000,
        training_seed: Some(42),
        training_parts: Some(agile_shared::manifest::TrainingParts {
            excluded_families: vec!["ring".into()],
            extra_catalogs: 2,
        }),
        metrics: BTreeMap::from([("median_px".to_string(), 2.1)]),
        lineage: Some(agile_shared::manifest::Lineage {
            shots: vec![agile_shared::manifest::ShotRecord {
                file: "shot-0.png".into(),
                sha256: "cd".repeat(32),
                depth_sha256: "ef".repeat(32),
                class: agile_shared::Face::Back,
                anchor_px: [320.5, 240.25],
            }],
            settings: serde_json::json!({"epochs": 30}),
        }),
    }
}

#[test]
fn state_round_trips_with_flat_header() {
    let bytes = roundtrip(state());
    let v: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
    assert_eq!(v["schema"], 1);
    assert_eq!(v["seq"], 3);
    assert_eq!(v["stamp_ns"], 1_700_000_000_123_456_789u64);
    assert_eq!(v["mode"], "running");
}

#[test]
fn anchor_round_trips_with_and_without_detection() {
    roundtrip(AnchorMsg {
        header: h(10),
        detection: Some(AnchorDetection {
            class: Face::Back,
            anchor_px: [321.5, 200.25],
            confidence: 0.97,
            world_point_m: Some([0.45, 0.01, 0.003]),
            tangent: Some([0.0, 1.0, 0.0]),
            yaw_rad: Some(0.3),
        }),
        t_inf_us: 4200,
        model_version: "anchor-base-1".into(),
    });
    roundtrip(AnchorMsg {
        header: h(11),
        detection: None,
        t_inf_us: 4100,
        model_version: "anchor-base-1".into(),
    });
}

#[test]
fn camera_event_metrics_and_replies_round_trip() {
    roundtrip(CameraFrameMeta {
        header: h(0),
        width: 640,
        height: 480,
        encoding: "jpeg".into(),
        intrinsics: [615.0, 615.0, 320.0, 240.0],
        base_from_camera: Some(Pose {
            position_m: [0.45, 0.0, 0.9],
            orientation_xyzw: [1.0, 0.0, 0.0, 0.0],
        }),
        depth_unit_m: Some(0.001),
        table: Some([0.002, 0.001, -0.0005]),
    });
    // An older edge's frame, without extrinsics, still reads.
    let old = br#"{"schema":1,"stamp_ns":5,"seq":0,"width":640,"height":480,"encoding":"jpeg","intrinsics":[1.0,1.0,1.0,1.0]}"#;
    assert_eq!(
        decode::<CameraFrameMeta>(old).unwrap().base_from_camera,
        None
    );
    let line = EventKind::Outcome {
        task_id: 3,
        outcome: "success".into(),
        duration_s: 12.04,
    }
    .to_string();
    assert_eq!(line, "task 3: success after 12.0 s");
    for event in [
        EventKind::TaskStarted {
            task_id: 1,
            part: "did-007".into(),
        },
        EventKind::Phase {
            task_id: 1,
            primitive: "pivot_flip".into(),
            phase: "leverage_rotation".into(),
        },
        EventKind::Outcome {
            task_id: 1,
            outcome: "success".into(),
            duration_s: 8.2,
        },
        EventKind::Fault {
            code: "ik_failure".into(),
            detail: "pose unreachable".into(),
        },
        EventKind::ModelSwapped {
            version: "b".into(),
            previous: "a".into(),
        },
        EventKind::Shadow {
            version: "part-1".into(),
            live_version: "anchor-base-1".into(),
            status: ShadowStatus::RolledBack,
            detail: "face agreement 40 %".into(),
        },
        EventKind::Shutdown {
            reason: "stopped".into(),
        },
        EventKind::Command {
            command: "e_stop".into(),
            via: "agile/robot/cell-1/estop".into(),
            detail: "e-stop engaged".into(),
        },
    ] {
        roundtrip(EventMsg {
            header: h(5),
            level: Level::Info,
            event,
        });
    }
    roundtrip(MetricsMsg {
        header: h(2),
        control: ControlStats {
            rate_hz: 50.0,
            period_error_p50_us: 12.0,
            period_error_p99_us: 60.0,
            period_error_max_us: 300.0,
            deadline_misses: 0,
            cycles: 5000,
        },
        perception: PerceptionStats {
            t_inf_p50_ms: 4.0,
            t_inf_p99_ms: 6.5,
            frames: 1000,
            sync_rejections: 3,
            execution_provider: Some(agile_shared::config::ExecutionProvider::Cpu),
        },
        model_version: "anchor-base-1".into(),
        uptime_s: 100.0,
        shadow: Some(ShadowProgress {
            version: "part-1".into(),
            live_version: "anchor-base-1".into(),
            tally: tally(),
        }),
    });
    roundtrip(ModelReply {
        header: h(0),
        accepted: true,
        shadow: true,
        running_version: "a".into(),
        failed_check: None,
        detail: "b runs in shadow".into(),
    });
    roundtrip(ShadowMsg {
        header: h(7),
        live_version: "anchor-base-1".into(),
        candidate_version: "part-1".into(),
        live: None,
        candidate: None,
        counted: false,
        face_agrees: None,
        anchor_px: None,
        anchor_mm: Some(1.5),
        candidate_confidence: 0.25,
        candidate_t_inf_us: 4100,
        tally: tally(),
    });
    roundtrip(ModelReply {
        header: h(0),
        accepted: false,
        shadow: false,
        running_version: "a".into(),
        failed_check: Some("sha256".into()),
        detail: "sha256 mismatch".into(),
    });
    roundtrip(CmdReply {
        header: h(0),
        ok: true,
        detail: "task 4".into(),
    });
}

#[test]
fn station_to_edge_messages_round_trip() {
    for command in [
        Command::StartTask {
            part: "did-001".into(),
            goal_xy_m: [0.5, 0.1],
            goal_yaw_rad: 0.0,
            place_face: None,
        },
        Command::StartTask {
            part: "did-002".into(),
            goal_xy_m: [0.5, 0.1],
            goal_yaw_rad: 0.0,
            place_face: Some(agile_shared::Face::Back),
        },
        Command::Stop,
        Command::EStop,
        Command::Reset,
        Command::OpenGripper,
        Command::RollbackModel,
    ] {
        roundtrip(CmdRequest {
            header: h(1),
            command,
        });
    }
    roundtrip(ModelPushManifest {
        header: Header {
            schema: ModelPushManifest::SCHEMA,
            ..h(0)
        },
        manifest_json: serde_json::to_string(&manifest()).unwrap(),
        signature_hex: "00".repeat(64),
        public_key_hex: "11".repeat(32),
        grant_json: "{}".into(),
        grant_signature_hex: "22".repeat(64),
    });
    // A push from a station that predates grants is refused by its schema, not misread.
    let mut old: serde_json::Value = serde_json::from_slice(
        &encode(&ModelPushManifest {
            header: Header {
                schema: ModelPushManifest::SCHEMA,
                ..h(0)
            },
            manifest_json: "{}".into(),
            signature_hex: String::new(),
            public_key_hex: String::new(),
            grant_json: String::new(),
            grant_signature_hex: String::new(),
        })
        .unwrap(),
    )
    .unwrap();
    old["schema"] = 1.into();
    let bytes = serde_json::to_vec(&old).unwrap();
    assert!(decode::<ModelPushManifest>(&bytes).is_err());
}

#[test]
fn bad_bytes_are_errors_not_panics() {
    let good = encode(&state()).unwrap();
    let cases: Vec<Vec<u8>> = vec![
        vec![],
        b"not json".to_vec(),
        vec![0xff, 0xfe, 0x00, 0x80],
        good[..good.len() / 2].to_vec(),
        [good.as_slice(), b"{}"].concat(),
        br#"{"schema":1,"stamp_ns":-5,"seq":0}"#.to_vec(),
        b"[1,2,3]".to_vec(),
    ];
    for bytes in cases {
        let err = decode::<StateMsg>(&bytes).unwrap_err();
        assert!(
            matches!(err, WireError::Malformed { name: "state", .. }),
            "{err}"
        );
    }
    // Every prefix of a valid message fails cleanly.
    for n in 0..good.len() {
        assert!(decode::<StateMsg>(&good[..n]).is_err());
    }
}

#[test]
fn other_schema_versions_are_refused() {
    let mut v: serde_json::Value = serde_json::from_slice(&encode(&state()).unwrap()).unwrap();
    v["schema"] = 2.into();
    let err = decode::<StateMsg>(&serde_json::to_vec(&v).unwrap()).unwrap_err();
    assert!(
        matches!(
            err,
            WireError::Schema {
                expected: 1,
                got: 2,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn nan_is_refused_at_encode_time() {
    let mut s = state();
    s.q_rad[2] = f64::NAN;
    let err = encode(&s).unwrap_err();
    assert!(matches!(err, WireError::NotRepresentable { .. }), "{err}");
}

#[test]
fn pose_converts_to_isometry_and_back() {
    let iso = nalgebra::Isometry3::new(
        nalgebra::Vector3::new(0.4, -0.1, 0.3),
        nalgebra::Vector3::new(0.1, 0.2, -0.3),
    );
    let back = Pose::from(&iso).to_isometry();
    assert!((back.translation.vector - iso.translation.vector).norm() < 1e-15);
    assert!(back.rotation.angle_to(&iso.rotation) < 1e-12);
}

fn start(part: &str, goal_yaw_rad: f64) -> CmdRequest {
    CmdRequest {
        header: h(0),
        command: Command::StartTask {
            part: part.into(),
            goal_xy_m: [0.45, 0.0],
            goal_yaw_rad,
            place_face: None,
        },
    }
}

fn refusal(bytes: &[u8]) -> String {
    decode_cmd(bytes).unwrap_err().to_string()
}

#[test]
fn the_edge_takes_a_cmd_request_only_as_the_protocol_writes_it() {
    // What the station sends is accepted as it is.
    let ok = encode(&start("did-012", 1.0)).unwrap();
    assert_eq!(decode_cmd(&ok).unwrap(), start("did-012", 1.0));
    let stop = encode(&CmdRequest {
        header: h(3),
        command: Command::Stop,
    })
    .unwrap();
    assert_eq!(decode_cmd(&stop).unwrap().command, Command::Stop);

    // Unknown fields, at the top and in a command, are named.
    let mut v: serde_json::Value = serde_json::from_slice(&ok).unwrap();
    v["speed"] = 2.into();
    let e = refusal(&serde_json::to_vec(&v).unwrap());
    assert_eq!(e, "unknown field `speed`");
    let mut v: serde_json::Value = serde_json::from_slice(&ok).unwrap();
    v["command"]["force_n"] = 300.into();
    let e = refusal(&serde_json::to_vec(&v).unwrap());
    assert_eq!(e, "unknown field `command.force_n`");
    let mut v: serde_json::Value = serde_json::from_slice(&stop).unwrap();
    v["command"]["part"] = "did-001".into();
    let e = refusal(&serde_json::to_vec(&v).unwrap());
    assert_eq!(e, "unknown field `command.part`");

    // A recovery step: its action, nothing else, and only the five dashboard steps.
    let recover = encode(&CmdRequest {
        header: h(4),
        command: Command::Recover {
            action: agile_shared::wire::RecoverAction::UnlockProtectiveStop,
        },
    })
    .unwrap();
    let text = String::from_utf8_lossy(&recover).into_owned();
    assert!(
        text.contains(r#""cmd":"recover","action":"unlock_protective_stop""#),
        "{text}"
    );
    assert!(matches!(
        decode_cmd(&recover).unwrap().command,
        Command::Recover { .. }
    ));
    let mut v: serde_json::Value = serde_json::from_slice(&recover).unwrap();
    v["command"]["force"] = true.into();
    assert_eq!(
        refusal(&serde_json::to_vec(&v).unwrap()),
        "unknown field `command.force`"
    );
    let mut v: serde_json::Value = serde_json::from_slice(&recover).unwrap();
    v["command"]["action"] = "shutdown".into();
    assert!(refusal(&serde_json::to_vec(&v).unwrap()).contains("shutdown"));

    // Putting a part down: its name and an optional face, bounded as start_task's part.
    let place = |part: &str| {
        encode(&CmdRequest {
            header: h(5),
            command: Command::PlacePart {
                part: part.into(),
                face: Some(agile_shared::Face::Back),
            },
        })
        .unwrap()
    };
    let text = String::from_utf8_lossy(&place("t-plate")).into_owned();
    assert!(
        text.contains(r#""cmd":"place_part","part":"t-plate","face":"back""#),
        "{text}"
    );
    assert_eq!(
        decode_cmd(&place("t-plate")).unwrap().command,
        Command::PlacePart {
            part: "t-plate".into(),
            face: Some(agile_shared::Face::Back)
        }
    );
    assert_eq!(
        Command::PlacePart {
            part: "a".into(),
            face: None
        }
        .name(),
        "place_part"
    );
    let e = refusal(&place(&"y".repeat(65)));
    assert!(
        e.starts_with("`command.part` must be 1 to 64 bytes (got 65)"),
        "{e}"
    );
    assert!(refusal(&place("a\nb")).contains("control characters"));
    let mut v: serde_json::Value = serde_json::from_slice(&place("t-plate")).unwrap();
    v["command"]["goal_xy_m"] = serde_json::json!([0.5, 0.0]);
    assert_eq!(
        refusal(&serde_json::to_vec(&v).unwrap()),
        "unknown field `command.goal_xy_m`"
    );

    // Bounded strings and numbers, the field named; nothing echoed back.
    let e = refusal(&encode(&start(&"x".repeat(65), 0.0)).unwrap());
    assert!(
        e.starts_with("`command.part` must be 1 to 64 bytes (got 65)"),
        "{e}"
    );
    let e = refusal(&encode(&start("", 0.0)).unwrap());
    assert!(
        e.starts_with("`command.part` must be 1 to 64 bytes (got 0)"),
        "{e}"
    );
    let e = refusal(&encode(&start("did\u{7}", 0.0)).unwrap());
    assert!(e.contains("control characters"), "{e}");
    let e = refusal(&encode(&start("did-001", 1e308)).unwrap());
    assert!(
        e.starts_with("`command.goal_yaw_rad` must be within"),
        "{e}"
    );
    assert!(decode_cmd(&encode(&start("did-001", -12.0)).unwrap()).is_ok());

    // A 10 MB request is refused unread, with a short answer.
    let huge = encode(&start(&"p".repeat(10_000_000), 0.0)).unwrap();
    let e = refusal(&huge);
    assert!(
        e.starts_with("the request is 10000") && e.len() < 100,
        "{e}"
    );
    // Malformed stays the codec's own error.
    assert!(refusal(b"{").starts_with("cmd message:"));
}

fn tally() -> ShadowTally {
    ShadowTally {
        frames: 12,
        counted: 10,
        counted_needed: 50,
        face_agreement: 0.9,
        anchor_median_px: Some(1.25),
        anchor_median_mm: None,
        tasks: 1,
        tasks_needed: 0,
    }
}

#[test]
fn a_model_reply_without_the_shadow_field_still_decodes() {
    // What an edge from before shadow deployment sends.
    let old = r#"{"schema":1,"stamp_ns":1,"seq":0,"accepted":true,"running_version":"a","failed_check":null,"detail":"d"}"#;
    let r: ModelReply = agile_shared::wire::decode(old.as_bytes()).unwrap();
    assert!(r.accepted && !r.shadow);
}

#[test]
fn a_metric_that_is_not_a_number_is_left_out_so_the_manifest_parses_again() {
    let mut m = manifest();
    m.metrics.insert("val_median_px".into(), f64::NAN);
    m.metrics.insert("val_class_accuracy".into(), 0.0);
    let json = serde_json::to_string(&m).unwrap();
    let back: ModelManifest = serde_json::from_str(&json).unwrap();
    assert_eq!(back.metrics.get("val_class_accuracy"), Some(&0.0));
    assert!(!back.metrics.contains_key("val_median_px"));
}
