//! Shadow deployment end to end, edge, recorder and deploy command as separate processes and
//! Zenoh peers on loopback: a model with another interface is refused before it runs; a bad
//! candidate (a graph with the anchor interface that reads nothing like the live model) is
//! rolled back by the robot's rule without ever acting; a candidate whose station stops
//! recording mid-shadow is dropped; a good one is promoted — after the running task ended —
//! and the recording holds every frame's comparison and every verdict; the recording, replayed
//! through the promoted model and through the bad one, tells them apart. The deadline misses
//! and inference time with and without the shadow are printed (a measurement, not asserted).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

mod common;

use agile_shared::wire::{EventKind, ShadowMsg, ShadowStatus};
use common::models::{base, model_file, probe_graph, station, text, wait_for_version};
use common::{edge_binary, free_port, interrupt, terminate, test_dir, wait_exit, write, Proc};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};

const ROBOT: &str = "cell-s";

fn recorder(cfg: &Path) -> Proc {
    Proc(
        Command::new(env!("CARGO_BIN_EXE_agile-station"))
            .args(["serve", "--config"])
            .arg(cfg)
            .args(["--duration-s", "400"])
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    )
}

fn shadow(cfg: &Path, model: &Path) -> std::process::Output {
    station(
        &[
            "deploy",
            "--model",
            model.to_str().unwrap(),
            "--robot",
            ROBOT,
            "--shadow",
            "--baseline-s",
            "3",
            "--verdict-timeout-s",
            "120",
        ],
        cfg,
    )
}

/// Every message of every session file under `dir`, by topic, in publish-time order.
fn recorded(dir: &Path) -> Vec<(String, u64, serde_json::Value)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        if name.starts_with(&format!("{ROBOT}-")) && name.ends_with(".mcap") {
            let bytes = std::fs::read(&p).unwrap();
            for m in mcap::MessageStream::new(&bytes).unwrap() {
                let m = m.unwrap();
                let topic = m.channel.topic.rsplit('/').next().unwrap().to_string();
                if let Ok(v) = serde_json::from_slice(&m.data) {
                    out.push((topic, m.publish_time, v));
                }
            }
        }
    }
    out.sort_by_key(|(_, t, _)| *t);
    out
}

#[test]
fn a_shadow_is_refused_rolled_back_dropped_or_promoted_by_the_rule_without_acting() {
    let dir = test_dir("shadow");
    let port = free_port();
    let rec = dir.join("rec");
    let cfg = dir.join("station.toml");
    write(
        &cfg,
        &format!(
            "[zenoh]\nconnect = [\"tcp/127.0.0.1:{port}\"]\n[recorder]\ndir = \"{r}\"\n\
             [rerun]\nmode = \"off\"\n[registry]\ndir = \"{reg}\"\nkey_path = \"{k}\"\n",
            r = rec.display(),
            reg = dir.join("registry").display(),
            k = dir.join("station.ed25519").display()
        ),
    );
    let o = station(&["key"], &cfg);
    assert!(o.status.success(), "{}", text(&o));
    let public = String::from_utf8(o.stdout).unwrap().trim().to_string();
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/anchor-base.onnx");
    write(
        &dir.join("edge.toml"),
        &format!(
            "robot_id = \"{ROBOT}\"\n[perception]\nmodel = \"{model}\"\n\
             [zenoh]\nlisten = [\"tcp/127.0.0.1:{port}\"]\n\
             [deploy]\ntrusted_station_keys = [\"{public}\"]\n\
             [deploy.shadow]\nframes = 40\nstation_grace_s = 2.0\n\
             [telemetry]\ncamera_depth = true\n"
        ),
    );
    let mut edge = Proc(
        Command::new(edge_binary())
            .args(["run", "--config"])
            .arg(dir.join("edge.toml"))
            .args(["--duration-s", "400", "--auto-task"])
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let mut rec_proc = recorder(&cfg);
    wait_for_version(&cfg, ROBOT, "anchor-base-5", 60);

    let (onnx, m) = base();
    let models = dir.join("models");
    std::fs::create_dir_all(&models).unwrap();

    // Another interface: refused with the check that failed, before anything runs.
    let o = shadow(
        &cfg,
        &model_file(&models, "shape-1", &probe_graph(4, 1.0), &m),
    );
    let t = text(&o);
    assert!(!o.status.success(), "{t}");
    assert!(t.contains("shape check failed"), "{t}");
    assert!(t.contains("anchor-base-5 keeps running"), "{t}");

    // A bad candidate: the anchor interface, readings unlike the live model's. Rolled back.
    let o = shadow(
        &cfg,
        &model_file(&models, "probe-1", &probe_graph(2, 1.0), &m),
    );
    let t = text(&o);
    println!("{t}");
    assert!(!o.status.success(), "the bad candidate was promoted:\n{t}");
    assert!(t.contains("probe-1 rolled back"), "{t}");
    assert!(t.contains("anchor-base-5 keeps running"), "{t}");
    wait_for_version(&cfg, ROBOT, "anchor-base-5", 10);

    // The station stops recording mid-shadow: the candidate is dropped.
    let good_a = model_file(&models, "anchor-base-5s", &onnx, &m);
    let mut waiting = Command::new(env!("CARGO_BIN_EXE_agile-station"))
        .args([
            "deploy",
            "--model",
            good_a.to_str().unwrap(),
            "--robot",
            ROBOT,
        ])
        .args(["--shadow", "--baseline-s", "0", "--verdict-timeout-s", "60"])
        .arg("--config")
        .arg(&cfg)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(waiting.stdout.take().unwrap()).lines();
    let accepted = lines
        .by_ref()
        .map(|l| l.unwrap())
        .find(|l| l.contains("accepted"))
        .expect("the shadow push was accepted");
    assert!(accepted.contains("in shadow"), "{accepted}");
    terminate(&rec_proc);
    wait_exit(&mut rec_proc, 20);
    let out = waiting.wait_with_output().unwrap();
    let t = format!(
        "{}{}",
        lines.map(|l| l.unwrap() + "\n").collect::<String>(),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!out.status.success(), "{t}");
    assert!(t.contains("anchor-base-5s dropped"), "{t}");
    assert!(t.contains("no station has recorded"), "{t}");
    wait_for_version(&cfg, ROBOT, "anchor-base-5", 10);

    // Recording again: a good candidate (the live graph under a new version) is promoted.
    let mut rec_proc = recorder(&cfg);
    std::thread::sleep(std::time::Duration::from_secs(2));
    let good = model_file(&models, "anchor-base-5t", &onnx, &m);
    let o = shadow(&cfg, &good);
    let t = text(&o);
    println!("{t}");
    assert!(o.status.success(), "{t}");
    assert!(t.contains("anchor-base-5t promoted"), "{t}");
    assert!(t.contains("face agreement 100.0 %"), "{t}");
    assert!(t.contains("with the shadow:"), "{t}");
    wait_for_version(&cfg, ROBOT, "anchor-base-5t", 10);

    interrupt(&rec_proc);
    assert!(wait_exit(&mut rec_proc, 30).success());
    interrupt(&edge);
    wait_exit(&mut edge, 30);

    let msgs = recorded(&rec);
    // Every frame the good candidate read is in the recording, with both readings.
    let frames: Vec<ShadowMsg> = msgs
        .iter()
        .filter(|(t, _, v)| t == "shadow" && v["candidate_version"] == "anchor-base-5t")
        .map(|(_, _, v)| serde_json::from_value(v.clone()).unwrap())
        .collect();
    assert!(
        frames.len() >= 40,
        "{} shadow frames recorded",
        frames.len()
    );
    assert!(frames.iter().filter(|f| f.counted).count() >= 40);
    assert!(frames
        .iter()
        .filter(|f| f.counted)
        .all(|f| f.face_agrees == Some(true) && f.anchor_px.is_some_and(|d| d < 0.5)));
    // The bad candidate's frames say why it was rolled back.
    assert!(msgs.iter().any(|(t, _, v)| t == "shadow"
        && v["candidate_version"] == "probe-1"
        && v["face_agrees"] == false));
    let events: Vec<EventKind> = msgs
        .iter()
        .filter(|(t, _, _)| t == "event")
        .map(|(_, _, v)| serde_json::from_value(v["event"].clone()).unwrap())
        .collect();
    let verdict = |version: &str| {
        events.iter().find_map(|e| match e {
            EventKind::Shadow {
                version: v, status, ..
            } if v == version && *status != ShadowStatus::Started => Some(*status),
            _ => None,
        })
    };
    assert_eq!(verdict("probe-1"), Some(ShadowStatus::RolledBack));
    assert_eq!(verdict("anchor-base-5t"), Some(ShadowStatus::Promoted));
    // Never acted: no swap to the rolled-back or dropped candidates; the promoted one swapped
    // in with no task running (the last task event before the swap is an outcome).
    let swapped_to = |version: &str| {
        events
            .iter()
            .position(|e| matches!(e, EventKind::ModelSwapped { version: v, .. } if v == version))
    };
    assert_eq!(swapped_to("probe-1"), None);
    assert_eq!(swapped_to("anchor-base-5s"), None);
    let at = swapped_to("anchor-base-5t").expect("the promotion's swap was recorded");
    let last_task_event = events[..at]
        .iter()
        .rev()
        .find(|e| matches!(e, EventKind::TaskStarted { .. } | EventKind::Outcome { .. }));
    assert!(
        matches!(last_task_event, Some(EventKind::Outcome { .. }) | None),
        "swapped in during a task: {last_task_event:?}"
    );

    // Replay regression: the largest session's frames through the promoted model agree with
    // what was recorded; through the bad candidate they do not, and the command says so.
    let session = std::fs::read_dir(&rec)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .max_by_key(|p| std::fs::metadata(p).unwrap().len())
        .unwrap();
    let replay = |model: &str| {
        station(
            &[
                "replay",
                session.to_str().unwrap(),
                "--model",
                model,
                "--frames",
                "5",
                "--edge-config",
                dir.join("edge.toml").to_str().unwrap(),
            ],
            &cfg,
        )
    };
    let o = replay("anchor-base-5t");
    let t = text(&o);
    println!("{t}");
    assert!(o.status.success(), "{t}");
    assert!(
        t.contains("the shadow rule would promote anchor-base-5t"),
        "{t}"
    );
    let o = replay("probe-1");
    let t = text(&o);
    println!("{t}");
    assert!(!o.status.success(), "{t}");
    assert!(t.contains("would roll probe-1 back"), "{t}");
}
