//! The session recorder writes an MCAP file the mcap reader takes apart again: channels with
//! jsonschema schemas (Foxglove's where they fit), every message with both times and per-channel
//! sequence numbers, the edge's sequence gaps in the metadata — and a file whose writer died
//! without closing it still reads up to its last flush.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_shared::keyexpr::{RobotId, Topic};
use agile_shared::wire::{
    self, AnchorMsg, CameraFrameMeta, ControlStats, EventKind, EventMsg, GripperState, Header,
    Level, MetricsMsg, PerceptionStats, Pose, RobotMode, ShadowMsg, ShadowTally, StateMsg,
    WireMessage, Wrench,
};
use agile_station::recorder::inspect::inspect;
use agile_station::recorder::{
    RecordError, RecorderOptions, SessionEnd, SessionWriter, SESSION_METADATA,
};
use std::collections::BTreeMap;
use std::path::PathBuf;

const T0: u64 = 1_800_000_000_000_000_000;
const MS: u64 = 1_000_000;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("agile-rec-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn header<T: WireMessage>(seq: u64, stamp_ns: u64) -> Header {
    Header {
        schema: T::SCHEMA,
        stamp_ns,
        seq,
    }
}

fn state(seq: u64, t: u64) -> Vec<u8> {
    wire::encode(&StateMsg {
        header: header::<StateMsg>(seq, t),
        q_rad: [0.1; 6],
        qd_rad_s: [0.0; 6],
        q_cmd_rad: [0.1; 6],
        tcp: Pose {
            position_m: [0.4, 0.0, 0.2],
            orientation_xyzw: [1.0, 0.0, 0.0, 0.0],
        },
        wrench: Wrench::default(),
        gripper: GripperState {
            width_mm: 85.0,
            force_n: 0.0,
            object_detected: false,
        },
        mode: RobotMode::Running,
    })
    .unwrap()
}

/// Records `secs` of a session: state at 50 Hz (seq 40..=42 lost on the way), anchors at
/// 10 Hz, a JPEG frame, its depth frame and an event every 500 ms, metrics and a shadow report at 1 Hz. Returns the messages written
/// per wire topic.
fn record(w: &mut SessionWriter, secs: u64) -> BTreeMap<&'static str, u64> {
    let mut sent = BTreeMap::new();
    let mut count = |t| *sent.entry(t).or_insert(0u64) += 1;
    for k in 0..secs * 50 {
        let t = T0 + k * 20 * MS;
        let recv = t + 3 * MS;
        if !(40..=42).contains(&k) {
            w.record(Topic::State, &state(k, t), None, recv).unwrap();
            count("state");
        }
        if k % 5 == 0 {
            let a = AnchorMsg {
                header: header::<AnchorMsg>(k / 5, t),
                detection: None,
                t_inf_us: 1800,
                model_version: "anchor-base-1".into(),
            };
            w.record(Topic::Anchor, &wire::encode(&a).unwrap(), None, recv)
                .unwrap();
            count("anchor");
        }
        if k % 25 == 0 {
            let meta = CameraFrameMeta {
                header: header::<CameraFrameMeta>(k / 25, t),
                width: 640,
                height: 480,
                encoding: "jpeg".into(),
                intrinsics: [600.0, 600.0, 320.0, 240.0],
                base_from_camera: Some(Pose {
                    position_m: [0.45, 0.0, 0.9],
                    orientation_xyzw: [1.0, 0.0, 0.0, 0.0],
                }),
                depth_unit_m: None,
                table: None,
            };
            let jpeg = [0xFF, 0xD8, 0xFF, 0xE0, 1, 2, 3, 0xFF, 0xD9];
            w.record(
                Topic::CameraColor,
                &jpeg,
                Some(&wire::encode(&meta).unwrap()),
                recv,
            )
            .unwrap();
            count("camera/color");
            let depth_meta = CameraFrameMeta {
                encoding: "png16".into(),
                depth_unit_m: Some(0.001),
                ..meta
            };
            let png = [0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A];
            w.record(
                Topic::CameraDepth,
                &png,
                Some(&wire::encode(&depth_meta).unwrap()),
                recv,
            )
            .unwrap();
            count("camera/depth");
            let e = EventMsg {
                header: header::<EventMsg>(k / 25, t),
                level: Level::Info,
                event: EventKind::Phase {
                    task_id: 1,
                    primitive: "pick_place".into(),
                    phase: "approach".into(),
                },
            };
            w.record(Topic::Event, &wire::encode(&e).unwrap(), None, recv)
                .unwrap();
            count("event");
        }
        if k % 50 == 49 {
            let m = MetricsMsg {
                header: header::<MetricsMsg>(k / 50, t),
                control: ControlStats {
                    rate_hz: 50.0,
                    period_error_p50_us: 1.0,
                    period_error_p99_us: 2.0,
                    period_error_max_us: 30.0,
                    deadline_misses: 0,
                    cycles: k + 1,
                },
                perception: PerceptionStats {
                    t_inf_p50_ms: 1.8,
                    t_inf_p99_ms: 2.9,
                    frames: k / 5,
                    sync_rejections: 0,
                    execution_provider: None,
                },
                model_version: "anchor-base-1".into(),
                uptime_s: (k + 1) as f64 * 0.02,
                shadow: None,
            };
            w.record(Topic::Metrics, &wire::encode(&m).unwrap(), None, recv)
                .unwrap();
            count("metrics");
            let m = ShadowMsg {
                header: header::<ShadowMsg>(k / 50, t),
                live_version: "anchor-base-1".into(),
                candidate_version: "part-1".into(),
                live: None,
                candidate: None,
                counted: false,
                face_agrees: None,
                anchor_px: None,
                anchor_mm: None,
                candidate_confidence: 0.1,
                candidate_t_inf_us: 4000,
                tally: ShadowTally {
                    frames: k / 50 + 1,
                    counted: 0,
                    counted_needed: 50,
                    face_agreement: 0.0,
                    anchor_median_px: None,
                    anchor_median_mm: None,
                    tasks: 0,
                    tasks_needed: 0,
                },
            };
            w.record(Topic::Shadow, &wire::encode(&m).unwrap(), None, recv)
                .unwrap();
            count("shadow");
        }
    }
    sent
}

fn opts() -> RecorderOptions {
    RecorderOptions {
        chunk_bytes: 64 * 1024,
        flush_ms: 1000,
    }
}

#[test]
fn a_session_reads_back_with_schemas_times_sequences_and_gaps() {
    let path = tmp("session.mcap");
    let robot = RobotId::new("cell-1").unwrap();
    let mut w = SessionWriter::create(&path, robot, opts()).unwrap();
    let sent = record(&mut w, 3);
    // A malformed message is refused, counted, and the session goes on.
    let bad = w.record(Topic::State, b"{\"seq\": \"x\"}", None, T0);
    assert!(matches!(
        bad,
        Err(RecordError::Malformed { topic: "state", .. })
    ));
    let summary = w.finish(SessionEnd::StationStopped).unwrap();
    assert_eq!(summary.rejected, 1);
    assert_eq!(summary.gaps.get("state"), Some(&3));

    let bytes = std::fs::read(&path).unwrap();
    let mut per_topic: BTreeMap<String, Vec<mcap::Message>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        per_topic
            .entry(m.channel.topic.clone())
            .or_default()
            .push(m);
    }
    let expect = [
        ("state", "agile.State", sent["state"]),
        ("tcp", "foxglove.FrameTransform", sent["state"]),
        ("anchor", "agile.Anchor", sent["anchor"]),
        ("camera/meta", "agile.CameraFrameMeta", sent["camera/color"]),
        (
            "camera/color",
            "foxglove.CompressedImage",
            sent["camera/color"],
        ),
        (
            "camera/calibration",
            "foxglove.CameraCalibration",
            sent["camera/color"],
        ),
        ("tf/camera", "foxglove.FrameTransform", sent["camera/color"]),
        (
            "camera/depth/meta",
            "agile.DepthFrameMeta",
            sent["camera/depth"],
        ),
        (
            "camera/depth",
            "foxglove.CompressedImage",
            sent["camera/depth"],
        ),
        ("event", "agile.Event", sent["event"]),
        ("log", "foxglove.Log", sent["event"]),
        ("metrics", "agile.Metrics", sent["metrics"]),
        ("shadow", "agile.Shadow", sent["shadow"]),
    ];
    for (suffix, schema, n) in expect {
        let topic = format!("/robot/cell-1/{suffix}");
        let msgs = per_topic
            .get(&topic)
            .unwrap_or_else(|| panic!("no {topic}"));
        assert_eq!(msgs.len() as u64, n, "{topic}");
        assert_eq!(summary.messages[&topic], n, "{topic}");
        let ch = &msgs[0].channel;
        assert_eq!(ch.message_encoding, "json");
        let s = ch.schema.as_ref().unwrap();
        assert_eq!(
            (s.name.as_str(), s.encoding.as_str()),
            (schema, "jsonschema")
        );
        let _: serde_json::Value = serde_json::from_slice(&s.data).unwrap();
        for (i, m) in msgs.iter().enumerate() {
            assert_eq!(m.sequence, i as u32 + 1, "{topic}: per-channel sequence");
            // Received 3 ms after the edge stamped it.
            assert_eq!(m.log_time, m.publish_time + 3 * MS, "{topic}");
            let _: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        }
    }
    // The derived Foxglove views carry what their sources said.
    let tf: serde_json::Value =
        serde_json::from_slice(&per_topic["/robot/cell-1/tcp"][0].data).unwrap();
    assert_eq!(tf["parent_frame_id"], "base");
    assert_eq!(tf["translation"]["x"], 0.4);
    assert_eq!(tf["timestamp"]["sec"], T0 / 1_000_000_000);
    let img: serde_json::Value =
        serde_json::from_slice(&per_topic["/robot/cell-1/camera/color"][0].data).unwrap();
    assert_eq!(img["format"], "jpeg");
    assert_eq!(img["data"], "/9j/4AECA//Z");
    let log: serde_json::Value =
        serde_json::from_slice(&per_topic["/robot/cell-1/log"][0].data).unwrap();
    assert_eq!(log["level"], 2);
    assert_eq!(
        log["message"], "task 1: pick_place approach",
        "readable, not JSON"
    );
    let cal: serde_json::Value =
        serde_json::from_slice(&per_topic["/robot/cell-1/camera/calibration"][0].data).unwrap();
    assert_eq!(cal["frame_id"], img["frame_id"], "the image's frame");
    assert_eq!(
        (cal["width"].as_u64(), cal["height"].as_u64()),
        (Some(640), Some(480))
    );
    assert_eq!(
        cal["K"],
        serde_json::json!([600.0, 0.0, 320.0, 0.0, 600.0, 240.0, 0.0, 0.0, 1.0])
    );
    let cam: serde_json::Value =
        serde_json::from_slice(&per_topic["/robot/cell-1/tf/camera"][0].data).unwrap();
    assert_eq!(
        (
            cam["parent_frame_id"].as_str(),
            cam["child_frame_id"].as_str()
        ),
        (Some("base"), Some("camera"))
    );
    assert_eq!(cam["translation"]["z"], 0.9);

    // The session metadata.
    let md = mcap::read::LinearReader::new(&bytes)
        .unwrap()
        .filter_map(|r| match r.unwrap() {
            mcap::records::Record::Metadata(m) if m.name == SESSION_METADATA => Some(m),
            _ => None,
        })
        .next()
        .expect("the session metadata record");
    assert_eq!(md.metadata["robot"], "cell-1");
    assert_eq!(md.metadata["gaps.state"], "3");
    assert_eq!(md.metadata["gaps.anchor"], "0");
    assert_eq!(md.metadata["rejected"], "1");
}

#[test]
fn a_session_whose_writer_died_reads_up_to_its_last_flush() {
    let path = tmp("crashed.mcap");
    let robot = RobotId::new("cell-1").unwrap();
    let mut w = SessionWriter::create(&path, robot, opts()).unwrap();
    let sent = record(&mut w, 5);
    // The process dies here: no finish, no footer, nothing after the last flush.
    std::mem::forget(w);
    let bytes = std::fs::read(&path).unwrap();
    let mut states = 0u64;
    let mut last_log_time = 0;
    let stream =
        mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
            .unwrap();
    for m in stream {
        let Ok(m) = m else { break };
        if m.channel.topic.ends_with("/state") {
            states += 1;
        }
        last_log_time = last_log_time.max(m.log_time);
    }
    // At most about one second (flush_ms) of the five is lost.
    let end = T0 + 5 * 50 * 20 * MS;
    assert!(
        end - last_log_time <= 1_100 * MS,
        "lost {} ms",
        (end - last_log_time) / MS
    );
    assert!(
        states >= sent["state"] - 51,
        "{states} of {}",
        sent["state"]
    );
}

#[test]
fn the_python_mcap_reader_reads_a_session_and_its_metadata() {
    let path = tmp("python.mcap");
    let robot = RobotId::new("cell-1").unwrap();
    let mut w = SessionWriter::create(&path, robot, opts()).unwrap();
    let sent = record(&mut w, 2);
    w.finish(SessionEnd::StationStopped).unwrap();
    let python = env!("AGILE_VENV_PYTHON");
    assert!(
        std::path::Path::new(python).exists(),
        "{python} missing: run scripts/setup-venv.sh (make test does)"
    );
    // An independent reader: PyPI `mcap`, summary and metadata through its own code.
    let script = "import sys, json\n\
from mcap.reader import make_reader\n\
r = make_reader(open(sys.argv[1], 'rb'))\n\
s = r.get_summary()\n\
counts = {s.channels[c].topic: n for c, n in s.statistics.channel_message_counts.items()}\n\
schemas = {s.channels[c].topic: s.schemas[s.channels[c].schema_id].name for c in s.channels}\n\
md = {m.name: dict(m.metadata) for m in r.iter_metadata()}\n\
first = {}\n\
for _, ch, m in make_reader(open(sys.argv[1], 'rb')).iter_messages(): first.setdefault(ch.topic, json.loads(m.data))\n\
print(json.dumps({'counts': counts, 'schemas': schemas, 'md': md, 'first': first}))\n";
    let out = std::process::Command::new(python)
        .args(["-c", script])
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "python mcap: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["counts"]["/robot/cell-1/state"], sent["state"]);
    assert_eq!(
        v["counts"]["/robot/cell-1/camera/color"],
        sent["camera/color"]
    );
    assert_eq!(v["schemas"]["/robot/cell-1/tcp"], "foxglove.FrameTransform");
    assert_eq!(v["schemas"]["/robot/cell-1/log"], "foxglove.Log");
    // What Foxglove needs to place the image, the anchors and the TCP together.
    assert_eq!(
        v["schemas"]["/robot/cell-1/camera/calibration"],
        "foxglove.CameraCalibration"
    );
    assert_eq!(
        v["schemas"]["/robot/cell-1/tf/camera"],
        "foxglove.FrameTransform"
    );
    let cal = &v["first"]["/robot/cell-1/camera/calibration"];
    assert_eq!(cal["K"][0], 600.0);
    assert_eq!(cal["frame_id"], "camera");
    assert_eq!(
        v["first"]["/robot/cell-1/tf/camera"]["child_frame_id"],
        "camera"
    );
    assert_eq!(
        v["first"]["/robot/cell-1/log"]["message"],
        "task 1: pick_place approach"
    );
    assert_eq!(v["md"][SESSION_METADATA]["gaps.state"], "3");
}

#[test]
fn sessions_are_listed_closed_being_written_or_cut_short_and_a_cut_file_is_repaired() {
    let dir = std::env::temp_dir().join(format!("agile-list-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let robot = RobotId::new("cell-1").unwrap();
    let mut w = SessionWriter::create(&dir.join("a.mcap"), robot.clone(), opts()).unwrap();
    let sent = record(&mut w, 3);
    w.finish(SessionEnd::RobotShutdown).unwrap();
    // b is held by a writer that never finishes (as a live station holds its file); d is what
    // a killed station leaves: the same bytes with no writer holding them.
    let mut b = SessionWriter::create(&dir.join("b.mcap"), robot.clone(), opts()).unwrap();
    let sent_b = record(&mut b, 3);
    std::fs::copy(dir.join("b.mcap"), dir.join("d.mcap")).unwrap();
    std::fs::write(dir.join("c.mcap"), b"not an mcap file").unwrap();
    // A second recorder cannot take b (nor truncate it).
    let len_b = std::fs::metadata(dir.join("b.mcap")).unwrap().len();
    let busy = SessionWriter::create(&dir.join("b.mcap"), robot, opts()).err();
    assert!(
        matches!(
            busy,
            Some(agile_station::recorder::RecorderError::Busy { .. })
        ),
        "{busy:?}"
    );
    assert_eq!(std::fs::metadata(dir.join("b.mcap")).unwrap().len(), len_b);

    let a = inspect(&dir.join("a.mcap")).unwrap();
    assert!(a.complete);
    assert_eq!(a.end, Some(SessionEnd::RobotShutdown));
    assert_eq!(a.robot, "cell-1");
    assert_eq!(a.messages["/robot/cell-1/state"], sent["state"]);
    assert_eq!(a.gaps["state"], 3);
    assert!((a.duration_s() - 2.98).abs() < 1e-6, "{}", a.duration_s());
    let bi = inspect(&dir.join("b.mcap")).unwrap();
    assert!(!bi.complete && bi.being_written);
    let d = inspect(&dir.join("d.mcap")).unwrap();
    assert!(!d.complete && !d.being_written);
    assert_eq!(d.robot, "cell-1");
    let scanned = d.messages["/robot/cell-1/state"];
    assert!(scanned > 0);
    assert!(inspect(&dir.join("c.mcap")).is_err());

    let station = |args: &[&std::ffi::OsStr]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_agile-station"))
            .args(args)
            .output()
            .unwrap()
    };
    // The command lists all four, each with how it ended, the bad one with its reason.
    let out = station(&["sessions".as_ref(), "--dir".as_ref(), dir.as_os_str()]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    let line = |f: &str| {
        text.lines()
            .find(|l| l.contains(f))
            .unwrap_or_else(|| panic!("{f} not listed: {text}"))
            .to_string()
    };
    assert!(line("a.mcap").contains("closed: robot shut down"), "{text}");
    assert!(line("b.mcap").contains("being written"), "{text}");
    assert!(
        line("d.mcap").contains("cut short") && line("d.mcap").contains("--repair"),
        "{text}"
    );
    assert!(
        line("c.mcap").contains("not a readable MCAP file"),
        "{text}"
    );

    // Repair: a closed file and one being written are refused, by name; the cut one is
    // rewritten under its name with a summary, its original kept.
    for (f, why) in [("a.mcap", "closed properly"), ("b.mcap", "being written")] {
        let out = station(&[
            "sessions".as_ref(),
            "--repair".as_ref(),
            dir.join(f).as_os_str(),
        ]);
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(f) && err.contains(why), "{err}");
    }
    let out = station(&[
        "sessions".as_ref(),
        "--repair".as_ref(),
        dir.join("d.mcap").as_os_str(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(dir.join("d.mcap.cut").exists());
    let r = inspect(&dir.join("d.mcap")).unwrap();
    assert!(r.complete);
    assert_eq!(r.end, Some(SessionEnd::Repaired));
    assert_eq!(r.messages["/robot/cell-1/state"], scanned);
    // The gaps are counted again from the messages' `seq` (the helper skips three states).
    assert_eq!(r.gaps["state"], 3);
    assert!(r.messages["/robot/cell-1/state"] <= sent_b["state"]);
    // An indexed reader (PyPI mcap's summary) opens the repaired file.
    let python = env!("AGILE_VENV_PYTHON");
    let script = "import sys\n\
from mcap.reader import make_reader\n\
s = make_reader(open(sys.argv[1], 'rb')).get_summary()\n\
print(sum(s.statistics.channel_message_counts.values()))\n";
    let out = std::process::Command::new(python)
        .args(["-c", script])
        .arg(dir.join("d.mcap"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let total: u64 = String::from_utf8_lossy(&out.stdout).trim().parse().unwrap();
    assert_eq!(total, d.messages.values().sum::<u64>());
    drop(b);
}
