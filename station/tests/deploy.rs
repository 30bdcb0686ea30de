//! Remote deployment end to end, edge and station as separate processes and Zenoh peers: a
//! signed model is hot-swapped in and reported, rolled back; a corrupt file, a model signed by
//! an untrusted station, a wrong-shape graph and a NaN-producing graph are each refused with
//! the check that failed while the old model keeps running; a version adapted on five shots is
//! deployed the same way; and the control loop keeps running through the swaps (its deadline
//! misses around them are printed, a measurement, not asserted).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

mod common;

use agile_learn::fewshot::shots;
use agile_shared::wire::{EventKind, EventMsg, MetricsMsg};
use agile_sim::catalog::{did127, Split, DID127_SEED};
use common::models::{base, model_file, probe_graph, station, text, wait_for_version};
use common::{edge_binary, free_port, interrupt, test_dir, wait_exit, write, Proc};
use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const ROBOT: &str = "cell-7";

fn refused(cfg: &Path, model: &Path, check: &str) {
    let o = station(
        &[
            "deploy",
            "--model",
            model.to_str().unwrap(),
            "--robot",
            ROBOT,
        ],
        cfg,
    );
    let t = text(&o);
    assert!(
        !o.status.success(),
        "{} was accepted:\n{t}",
        model.display()
    );
    assert!(
        t.contains(&format!("{check} check failed")),
        "{}: expected the {check} check to fail:\n{t}",
        model.display()
    );
    assert!(
        t.contains("anchor-base-5 keeps running"),
        "the old model keeps running:\n{t}"
    );
}

#[test]
fn models_are_checked_swapped_reported_and_rolled_back() {
    let dir = test_dir("deploy");
    let port = free_port();
    let rec = dir.join("rec");
    let station_toml = |name: &str, key: &str| {
        let p = dir.join(name);
        write(
            &p,
            &format!(
                "[zenoh]\nconnect = [\"tcp/127.0.0.1:{port}\"]\n[recorder]\ndir = \"{r}\"\n\
                 [rerun]\nmode = \"off\"\n[registry]\ndir = \"{reg}\"\nkey_path = \"{k}\"\n",
                r = rec.display(),
                reg = dir.join(format!("registry-{name}")).display(),
                k = dir.join("keys").join(key).display()
            ),
        );
        p
    };
    let cfg = station_toml("station.toml", "station.ed25519");
    let stranger = station_toml("stranger.toml", "stranger.ed25519");

    // The key is made on first use, readable by its owner only, and printed.
    let o = station(&["key"], &cfg);
    assert!(o.status.success(), "{}", text(&o));
    let public = String::from_utf8(o.stdout).unwrap().trim().to_string();
    assert_eq!(public.len(), 64, "{public}");
    let mode = std::fs::metadata(dir.join("keys/station.ed25519"))
        .unwrap()
        .permissions()
        .mode();
    assert_eq!(mode & 0o777, 0o600);
    // Asking again gives the same key.
    let again = station(&["key"], &cfg);
    assert_eq!(String::from_utf8(again.stdout).unwrap().trim(), public);

    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/anchor-base.onnx");
    write(
        &dir.join("edge.toml"),
        &format!(
            "robot_id = \"{ROBOT}\"\n[perception]\nmodel = \"{model}\"\n[zenoh]\nlisten = [\"tcp/127.0.0.1:{port}\"]\n\
             [deploy]\ntrusted_station_keys = [\"{public}\"]\n"
        ),
    );
    let mut edge = Proc(
        Command::new(edge_binary())
            .args(["run", "--config"])
            .arg(dir.join("edge.toml"))
            .args(["--duration-s", "240", "--auto-task", "--report"])
            .arg(dir.join("edge.json"))
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let mut recorder = Proc(
        Command::new(env!("CARGO_BIN_EXE_agile-station"))
            .args(["serve", "--config"])
            .arg(&cfg)
            .args(["--duration-s", "240"])
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    );
    wait_for_version(&cfg, ROBOT, "anchor-base-5", 60);

    let (onnx, m) = base();
    let models = dir.join("models");
    std::fs::create_dir_all(&models).unwrap();
    refused(
        &cfg,
        &model_file(&models, "corrupt-1", &onnx[..onnx.len() / 2], &m),
        "load",
    );
    refused(
        &cfg,
        &model_file(&models, "shape-1", &probe_graph(4, 1.0), &m),
        "shape",
    );
    refused(
        &cfg,
        &model_file(&models, "nan-1", &probe_graph(2, f32::NAN), &m),
        "self_test",
    );
    let good = model_file(&models, "anchor-base-5b", &onnx, &m);
    refused(&stranger, &good, "signature");

    // Three deploy/rollback pairs: six swaps.
    for round in 0..3 {
        let o = station(
            &[
                "deploy",
                "--model",
                good.to_str().unwrap(),
                "--robot",
                ROBOT,
            ],
            &cfg,
        );
        assert!(o.status.success(), "round {round}: {}", text(&o));
        assert!(text(&o).contains("accepted"), "{}", text(&o));
        if round == 0 {
            wait_for_version(&cfg, ROBOT, "anchor-base-5b", 10);
        }
        let o = station(&["rollback", "--robot", ROBOT], &cfg);
        assert!(o.status.success(), "round {round}: {}", text(&o));
        assert!(
            text(&o).contains("rolled back to anchor-base-5 "),
            "{}",
            text(&o)
        );
    }
    // A version adapted on five shots of a held-out part deploys like any other.
    let part = did127(DID127_SEED)
        .unwrap()
        .into_iter()
        .find(|p| p.split == Split::HeldOut)
        .unwrap();
    let labels = shots::write_simulated(&dir.join("shots"), &part.part, 5, 3).unwrap();
    let o = station(
        &[
            "adapt",
            "--base",
            "anchor-base-5b",
            "--shots",
            labels.to_str().unwrap(),
            "--out",
            "part-a-1",
            "--epochs",
            "2",
            "--rehearsal",
            "8",
        ],
        &cfg,
    );
    assert!(o.status.success(), "{}", text(&o));
    // Training used both cores; let the loop's windows around the next swap start quiet.
    std::thread::sleep(Duration::from_millis(1500));
    let o = station(&["deploy", "--model", "part-a-1", "--robot", ROBOT], &cfg);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("accepted"), "{}", text(&o));
    wait_for_version(&cfg, ROBOT, "part-a-1", 10);
    let o = station(&["rollback", "--robot", ROBOT], &cfg);
    assert!(
        text(&o).contains("rolled back to anchor-base-5 "),
        "{}",
        text(&o)
    );

    // The registry holds what was pushed, verified.
    let list = text(&station(&["registry", "list"], &cfg));
    assert!(list.contains("anchor-base-5b"), "{list}");
    wait_for_version(&cfg, ROBOT, "anchor-base-5", 10);

    interrupt(&edge);
    assert!(
        wait_exit(&mut edge, 30).success(),
        "the edge stopped cleanly"
    );
    std::thread::sleep(Duration::from_secs(2));
    interrupt(&recorder);
    assert!(wait_exit(&mut recorder, 30).success());

    // The recorded session: the swaps as events, the version in the metrics, and the loop's
    // deadline misses around each swap.
    let file = std::fs::read_dir(&rec)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "mcap"))
        .expect("a session file");
    let bytes = std::fs::read(&file).unwrap();
    let mut swaps = Vec::new();
    let mut metrics: Vec<MetricsMsg> = Vec::new();
    for msg in mcap::MessageStream::new(&bytes).unwrap() {
        let msg = msg.unwrap();
        if msg.channel.topic.ends_with("/event") {
            let e: EventMsg = serde_json::from_slice(&msg.data).unwrap();
            if let EventKind::ModelSwapped { version, previous } = e.event {
                swaps.push((e.header.stamp_ns, version, previous));
            }
        } else if msg.channel.topic.ends_with("/metrics") {
            metrics.push(serde_json::from_slice(&msg.data).unwrap());
        }
    }
    let order: Vec<(&str, &str)> = swaps
        .iter()
        .map(|(_, v, p)| (v.as_str(), p.as_str()))
        .collect();
    let mut want = [
        ("anchor-base-5b", "anchor-base-5"),
        ("anchor-base-5", "anchor-base-5b"),
    ]
    .repeat(3);
    want.extend([("part-a-1", "anchor-base-5"), ("anchor-base-5", "part-a-1")]);
    assert_eq!(order, want);
    assert!(metrics.iter().any(|m| m.model_version == "anchor-base-5b"));
    // Misses (cumulative in metrics) from the window before a swap's load to the one after it.
    let cum_at = |t: u64| {
        metrics
            .iter()
            .filter(|m| m.header.stamp_ns <= t)
            .map(|m| m.control.deadline_misses)
            .max()
            .unwrap_or(0)
    };
    let mut around_swaps = 0;
    for (t, ..) in &swaps {
        around_swaps += cum_at(t + 1_000_000_000) - cum_at(t.saturating_sub(1_000_000_000));
    }
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("edge.json")).unwrap()).unwrap();
    println!(
        "deadline misses within ±1 s of the {} swaps: {around_swaps}; over the whole run: {}",
        swaps.len(),
        report["control"]["deadline_misses"]
    );
    // Deadline misses are a measurement of this machine, not a property to assert here: a shared
    // VM's stalls would make such an assertion flaky. The figure above is what docs/workstation.md
    // reports; that the swap takes no lock the control loop holds is structural (the model lives
    // in the perception thread).
    metrics.sort_by_key(|m| m.header.stamp_ns);
    // The loop closes its statistics window every 50 cycles on its own clock and the link reads
    // the latest one every second on another, so two reads in a row can meet the same window
    // when the loop is stalled across the read (CI saw it, 2026-12-17): the count must grow over
    // every two metrics periods, and never fall.
    assert!(
        metrics
            .windows(2)
            .all(|w| w[1].control.cycles >= w[0].control.cycles)
            && metrics
                .windows(3)
                .all(|w| w[2].control.cycles > w[0].control.cycles),
        "the control loop ran through every two metrics windows, swaps included: {:?}",
        metrics.iter().map(|m| m.control.cycles).collect::<Vec<_>>()
    );
}

#[test]
fn a_deployment_to_a_set_updates_the_cells_up_and_names_the_one_down() {
    let dir = test_dir("deploy-set");
    let (pa, pb) = (free_port(), free_port());
    let cfg = dir.join("station.toml");
    write(
        &cfg,
        &format!(
            "[zenoh]\nconnect = [\"tcp/127.0.0.1:{pa}\", \"tcp/127.0.0.1:{pb}\"]\n\
             [registry]\ndir = \"{}\"\nkey_path = \"{}\"\n",
            dir.join("registry").display(),
            dir.join("station.ed25519").display()
        ),
    );
    let o = station(&["key"], &cfg);
    assert!(o.status.success(), "{}", text(&o));
    let public = String::from_utf8(o.stdout).unwrap().trim().to_string();
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/anchor-base.onnx");
    let edge = |id: &str, port: u16| {
        let toml = dir.join(format!("{id}.toml"));
        write(
            &toml,
            &format!(
                "robot_id = \"{id}\"\n[perception]\nmodel = \"{model}\"\n\
                 [zenoh]\nlisten = [\"tcp/127.0.0.1:{port}\"]\n\
                 [deploy]\ntrusted_station_keys = [\"{public}\"]\n"
            ),
        );
        Proc(
            Command::new(edge_binary())
                .args(["run", "--config"])
                .arg(&toml)
                .args(["--duration-s", "120"])
                .stdout(Stdio::null())
                .spawn()
                .unwrap(),
        )
    };
    let _a = edge("cell-a", pa);
    let _b = edge("cell-b", pb);
    // Both up (each answers status with its model) before the push.
    let end = Instant::now() + Duration::from_secs(60);
    loop {
        let t = text(&station(&["status", "--listen-s", "1.5"], &cfg));
        let up = |id: &str| {
            t.lines()
                .any(|l| l.starts_with(id) && l.contains("anchor-base-5"))
        };
        if up("cell-a") && up("cell-b") {
            break;
        }
        assert!(Instant::now() < end, "the cells never came up:\n{t}");
    }

    let (onnx, m) = base();
    let good = model_file(&dir, "anchor-base-5s", &onnx, &m);
    let o = station(
        &[
            "deploy",
            "--model",
            good.to_str().unwrap(),
            "--robot",
            "cell-a,cell-z,cell-b",
            "--timeout-s",
            "5",
        ],
        &cfg,
    );
    let t = text(&o);
    assert!(
        !o.status.success(),
        "a set with a cell down must fail:\n{t}"
    );
    assert!(t.contains("cell-a: accepted"), "{t}");
    assert!(t.contains("cell-b: accepted"), "{t}");
    assert!(
        t.contains("cell-z: no verdict: no reply on agile/robot/cell-z/model"),
        "{t}"
    );
    assert!(
        t.contains("2 of 3 cells run anchor-base-5s; 1 did not: cell-z"),
        "{t}"
    );
    // The cells up run it now.
    let end = Instant::now() + Duration::from_secs(15);
    loop {
        let t = text(&station(&["status", "--listen-s", "1.5"], &cfg));
        let on = |id: &str| {
            t.lines()
                .any(|l| l.starts_with(id) && l.contains("anchor-base-5s"))
        };
        if on("cell-a") && on("cell-b") {
            break;
        }
        assert!(Instant::now() < end, "the new version never showed:\n{t}");
    }
    // `--all` finds the cells alive itself.
    let next = model_file(&dir, "anchor-base-5t", &onnx, &m);
    let o = station(
        &["deploy", "--model", next.to_str().unwrap(), "--all"],
        &cfg,
    );
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("to cell-a, cell-b"), "{t}");
    assert!(
        t.contains("cell-a: accepted") && t.contains("cell-b: accepted"),
        "{t}"
    );
}
