//! Faults between separate processes on loopback: the link between an edge and its station cut
//! for ten seconds. The edge's control loop and tasks do not wait on the network; telemetry
//! resumes; the recording accounts for every message, recorded or counted lost.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

mod common;

use agile_station::recorder::inspect::inspect;
use agile_station::recorder::SessionEnd;
use common::proxy::Relay;
use common::{edge_binary, free_port, terminate, test_dir, wait_exit, write, Proc};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

fn session_files(rec: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(rec)
        .map(|d| {
            d.map(|e| e.unwrap().path())
                .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
                .collect()
        })
        .unwrap_or_default();
    v.sort(); // names carry the opening time in ms
    v
}

/// `agile-station serve` on `dir`'s `station.toml`, for at most 90 s.
fn serve(dir: &Path) -> Proc {
    Proc(
        Command::new(env!("CARGO_BIN_EXE_agile-station"))
            .args(["serve", "--config"])
            .arg(dir.join("station.toml"))
            .args(["--duration-s", "90"])
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    )
}

/// Per file: (state messages and their `seq`s, task ids started, with their stamps).
struct Read {
    state_seqs: Vec<u64>,
    tasks: Vec<(u64, u64)>,
}

fn read(path: &Path) -> Read {
    let bytes = std::fs::read(path).unwrap();
    let mut r = Read {
        state_seqs: Vec::new(),
        tasks: Vec::new(),
    };
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        match m.channel.topic.rsplit('/').next() {
            Some("state") => r.state_seqs.push(v["seq"].as_u64().unwrap()),
            Some("event") if v["event"]["kind"] == "task_started" => r.tasks.push((
                v["event"]["task_id"].as_u64().unwrap(),
                v["stamp_ns"].as_u64().unwrap(),
            )),
            _ => {}
        }
    }
    r
}

#[test]
fn a_ten_second_partition_leaves_the_edge_alone_and_the_recording_accounts_for_it() {
    let dir = test_dir("partition");
    let (edge_port, relay_port) = (free_port(), free_port());
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/anchor-base.onnx");
    write(
        &dir.join("edge.toml"),
        &format!(
            "robot_id = \"cell-7\"\n[perception]\nmodel = \"{model}\"\n[zenoh]\nlisten = [\"tcp/127.0.0.1:{edge_port}\"]\n"
        ),
    );
    let rec = dir.join("rec");
    write(
        &dir.join("station.toml"),
        &format!(
            "[zenoh]\nconnect = [\"tcp/127.0.0.1:{relay_port}\"]\n[recorder]\ndir = \"{}\"\nflush_ms = 500\n[rerun]\nmode = \"off\"\n",
            rec.display()
        ),
    );
    // The station reaches the edge only through the relay.
    let relay = Relay::start(relay_port, edge_port);
    let mut edge = Proc(
        Command::new(edge_binary())
            .args(["run", "--config"])
            .arg(dir.join("edge.toml"))
            .args(["--duration-s", "45", "--auto-task", "--report"])
            .arg(dir.join("edge.json"))
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let mut station = serve(&dir);
    // Recording, and a task under way, before the cut.
    let end = Instant::now() + Duration::from_secs(40);
    loop {
        assert!(Instant::now() < end, "nothing recorded before the cut");
        if let Some(f) = session_files(&rec).first() {
            if inspect(f).is_ok_and(|i| i.messages.values().sum::<u64>() > 300) {
                break;
            }
        }
        std::thread::sleep(Duration::from_millis(200));
    }
    std::thread::sleep(Duration::from_secs(3));
    let cut_at = now_ns();
    relay.cut();
    std::thread::sleep(Duration::from_secs(10));
    relay.heal();
    let healed_at = now_ns();
    assert!(
        wait_exit(&mut edge, 60).success(),
        "the edge ran to its end"
    );
    std::thread::sleep(Duration::from_secs(2));
    terminate(&station);
    assert!(wait_exit(&mut station, 20).success());

    let files = session_files(&rec);
    assert!(
        files.len() >= 2,
        "a file before the cut and after: {files:?}"
    );
    let first = inspect(&files[0]).unwrap();
    let last = inspect(files.last().unwrap()).unwrap();
    // The cut looked like a robot lost (no shutdown came); the last file ends as the edge did.
    assert_eq!(first.end, Some(SessionEnd::RobotLost), "{files:?}");
    assert_eq!(last.end, Some(SessionEnd::RobotShutdown));
    // Telemetry resumed after the heal.
    assert!(
        last.span_ns.1 > healed_at + 5_000_000_000,
        "recording went on after the heal"
    );

    // Every state the edge published from the first recorded one is recorded or counted lost.
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("edge.json")).unwrap()).unwrap();
    let published = report["published"]["state"].as_u64().unwrap();
    let reads: Vec<Read> = files.iter().map(|f| read(f)).collect();
    let recorded: u64 = reads.iter().map(|r| r.state_seqs.len() as u64).sum();
    let lost: u64 = files
        .iter()
        .map(|f| inspect(f).unwrap().gaps.get("state").copied().unwrap_or(0))
        .sum();
    let first_seq = reads[0].state_seqs.iter().copied().min().unwrap();
    assert_eq!(
        recorded + lost,
        published - first_seq,
        "recorded {recorded} + counted lost {lost}, published {published} from seq {first_seq}"
    );
    // The ten seconds show as lost states (the rate from the first file).
    let rate = reads[0].state_seqs.len() as f64 / first.duration_s();
    println!(
        "partition 10 s: {lost} states counted lost at {rate:.1} states/s; {} files",
        files.len()
    );
    assert!(
        lost as f64 >= 0.8 * 10.0 * rate,
        "{lost} lost at {rate:.1}/s"
    );

    // The edge went on with its tasks without the station: tasks started during the cut, and
    // after it the recording hears later tasks than before it.
    let tasks: Vec<(u64, u64)> = reads.iter().flat_map(|r| r.tasks.clone()).collect();
    let before = tasks.iter().filter(|t| t.1 < cut_at).map(|t| t.0).max();
    let after = tasks.iter().filter(|t| t.1 > healed_at).map(|t| t.0).max();
    assert!(
        after > before && before.is_some(),
        "tasks before the cut {before:?}, after the heal {after:?}"
    );
    println!(
        "edge over the run: {} cycles, {} deadline misses",
        report["control"]["cycles"], report["control"]["deadline_misses"]
    );
}

/// A Zenoh router on `127.0.0.1:<port>` in this process, as zenohd would run it.
fn router(port: u16) -> zenoh::Session {
    use zenoh::Wait;
    let mut c = zenoh::Config::default();
    for (k, v) in [
        ("mode", "\"router\"".to_string()),
        ("listen/endpoints", format!("[\"tcp/127.0.0.1:{port}\"]")),
        ("scouting/multicast/enabled", "false".to_string()),
    ] {
        c.insert_json5(k, &v).unwrap();
    }
    zenoh::open(c).wait().unwrap()
}

#[test]
fn two_edges_and_the_station_reconnect_to_a_restarted_router_on_their_own() {
    use zenoh::Wait;
    let dir = test_dir("router-restart");
    let port = free_port();
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/anchor-base.onnx");
    let client = format!("mode = \"client\"\nconnect = [\"tcp/127.0.0.1:{port}\"]\n");
    let rec = dir.join("rec");
    write(
        &dir.join("station.toml"),
        &format!(
            "[zenoh]\n{client}[recorder]\ndir = \"{}\"\nflush_ms = 500\n[rerun]\nmode = \"off\"\n",
            rec.display()
        ),
    );
    let r1 = router(port);
    let mut edges = Vec::new();
    for id in ["cell-a", "cell-b"] {
        let cfg = dir.join(format!("{id}.toml"));
        write(
            &cfg,
            &format!("robot_id = \"{id}\"\n[perception]\nmodel = \"{model}\"\n[zenoh]\n{client}"),
        );
        edges.push(Proc(
            Command::new(edge_binary())
                .args(["run", "--config"])
                .arg(&cfg)
                .args(["--duration-s", "50", "--report"])
                .arg(dir.join(format!("{id}.json")))
                .stdout(Stdio::null())
                .spawn()
                .unwrap(),
        ));
    }
    let mut station = serve(&dir);
    // Both cells recorded through the router.
    let files_of = |robot: &str| -> Vec<PathBuf> {
        session_files(&rec)
            .into_iter()
            .filter(|f| {
                f.file_name()
                    .is_some_and(|n| n.to_string_lossy().starts_with(robot))
            })
            .collect()
    };
    let end = Instant::now() + Duration::from_secs(40);
    while files_of("cell-a").is_empty() || files_of("cell-b").is_empty() {
        assert!(
            Instant::now() < end,
            "both cells recorded: {:?}",
            session_files(&rec)
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    std::thread::sleep(Duration::from_secs(3));
    // The router goes away for 5 s and comes back on the same port.
    r1.close().wait().unwrap();
    drop(r1);
    std::thread::sleep(Duration::from_secs(5));
    let back = now_ns();
    let _r2 = router(port);
    // Without anyone's action, both cells are recorded again.
    let end = Instant::now() + Duration::from_secs(40);
    let resumed = |robot: &str| {
        files_of(robot)
            .iter()
            .any(|f| inspect(f).is_ok_and(|i| i.span_ns.1 > back + 2_000_000_000))
    };
    let t0 = Instant::now();
    while !(resumed("cell-a") && resumed("cell-b")) {
        assert!(
            Instant::now() < end,
            "after the router's restart: cell-a {}, cell-b {}",
            resumed("cell-a"),
            resumed("cell-b")
        );
        std::thread::sleep(Duration::from_millis(200));
    }
    println!(
        "router restarted: both cells recorded again within {:.1} s",
        t0.elapsed().as_secs_f64()
    );
    for e in &mut edges {
        assert!(wait_exit(e, 60).success(), "each edge ran to its end");
    }
    std::thread::sleep(Duration::from_secs(2));
    terminate(&station);
    assert!(wait_exit(&mut station, 20).success());
    for robot in ["cell-a", "cell-b"] {
        let files = files_of(robot);
        assert!(files.len() >= 2, "{robot}: {files:?}");
        let last = inspect(files.last().unwrap()).unwrap();
        assert_eq!(last.end, Some(SessionEnd::RobotShutdown), "{robot}");
    }
}

/// The events of a closed session file, as JSON.
fn events(path: &Path) -> Vec<serde_json::Value> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic.ends_with("/event"))
        .map(|m| serde_json::from_slice(&m.data).unwrap())
        .collect()
}

#[test]
fn an_edge_killed_mid_task_reports_that_task_interrupted_when_it_starts_again() {
    let dir = test_dir("edge-restart");
    let port = free_port();
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/anchor-base.onnx");
    let journal = dir.join("state/task.json");
    write(
        &dir.join("edge.toml"),
        &format!(
            "robot_id = \"cell-5\"\n[perception]\nmodel = \"{model}\"\n[task]\njournal = \"{}\"\n[zenoh]\nlisten = [\"tcp/127.0.0.1:{port}\"]\n",
            journal.display()
        ),
    );
    let rec = dir.join("rec");
    write(
        &dir.join("station.toml"),
        &format!(
            "[zenoh]\nconnect = [\"tcp/127.0.0.1:{port}\"]\n[recorder]\ndir = \"{}\"\nflush_ms = 500\n[rerun]\nmode = \"off\"\n",
            rec.display()
        ),
    );
    let edge = |extra: &[&str]| {
        Proc(
            Command::new(edge_binary())
                .args(["run", "--config"])
                .arg(dir.join("edge.toml"))
                .args(extra)
                .stdout(Stdio::null())
                .spawn()
                .unwrap(),
        )
    };
    let mut first = edge(&["--duration-s", "60", "--auto-task"]);
    let mut station = serve(&dir);
    // A task under way: its record is on disk.
    let end = Instant::now() + Duration::from_secs(40);
    while !journal.exists() {
        assert!(Instant::now() < end, "no task started");
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_secs(1));
    let record: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&journal).unwrap()).unwrap();
    let task_id = record["task_id"].as_u64().unwrap();
    first.0.kill().unwrap(); // mid-task, no goodbye
    let _ = first.0.wait();
    std::thread::sleep(Duration::from_secs(2));
    let mut second = edge(&["--duration-s", "12"]);
    assert!(wait_exit(&mut second, 60).success());
    assert!(
        !journal.exists(),
        "the interrupted task was reported and its record removed"
    );
    std::thread::sleep(Duration::from_secs(2));
    terminate(&station);
    assert!(wait_exit(&mut station, 20).success());

    // The station saw the robot go down (lost, not shut down) and come up again.
    let files = session_files(&rec);
    assert_eq!(files.len(), 2, "{files:?}");
    assert_eq!(inspect(&files[0]).unwrap().end, Some(SessionEnd::RobotLost));
    assert_eq!(
        inspect(&files[1]).unwrap().end,
        Some(SessionEnd::RobotShutdown)
    );
    // The restarted edge's first words: the fault, and the task it cut, failed.
    let ev = events(&files[1]);
    let fault = ev
        .iter()
        .position(|e| e["event"]["kind"] == "fault" && e["event"]["code"] == "edge_restart")
        .unwrap_or_else(|| panic!("no edge_restart fault: {ev:?}"));
    let outcome = ev
        .iter()
        .position(|e| {
            e["event"]["kind"] == "outcome"
                && e["event"]["task_id"] == task_id
                && e["event"]["outcome"] == "interrupted"
        })
        .unwrap_or_else(|| panic!("no interrupted outcome for task {task_id}: {ev:?}"));
    assert!(fault < outcome);
    assert_eq!(ev[fault]["level"], "error");
    println!(
        "edge killed mid-task {task_id}: reported interrupted {} s after its start",
        ev[outcome]["event"]["duration_s"]
    );
}

#[test]
fn a_second_publisher_under_a_robots_id_is_flagged_in_its_recording() {
    use zenoh::Wait;
    let dir = test_dir("duplicate");
    let (edge_port, rogue_port) = (free_port(), free_port());
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/anchor-base.onnx");
    write(
        &dir.join("edge.toml"),
        &format!(
            "robot_id = \"cell-3\"\n[perception]\nmodel = \"{model}\"\n[zenoh]\nlisten = [\"tcp/127.0.0.1:{edge_port}\"]\n"
        ),
    );
    let rec = dir.join("rec");
    write(
        &dir.join("station.toml"),
        &format!(
            "[zenoh]\nconnect = [\"tcp/127.0.0.1:{edge_port}\", \"tcp/127.0.0.1:{rogue_port}\"]\n[recorder]\ndir = \"{}\"\nflush_ms = 500\n[rerun]\nmode = \"off\"\n",
            rec.display()
        ),
    );
    // A second publisher claiming cell-3 (what a second edge with a copied config would be,
    // had it got past the edge's own liveliness check): it republishes cell-3's real states
    // with its own sequence (to and from other processes only: hearing itself, it would
    // republish its own).
    let mut c = zenoh::Config::default();
    for (k, v) in [
        ("mode", "\"peer\"".to_string()),
        (
            "listen/endpoints",
            format!("[\"tcp/127.0.0.1:{rogue_port}\"]"),
        ),
        (
            "connect/endpoints",
            format!("[\"tcp/127.0.0.1:{edge_port}\"]"),
        ),
        ("scouting/multicast/enabled", "false".to_string()),
    ] {
        c.insert_json5(k, &v).unwrap();
    }
    let mut edge = Proc(
        Command::new(edge_binary())
            .args(["run", "--config"])
            .arg(dir.join("edge.toml"))
            .args(["--duration-s", "20"])
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let rogue = zenoh::open(c).wait().unwrap();
    let mut station = serve(&dir);
    let heard = rogue
        .declare_subscriber("agile/robot/cell-3/state")
        .allowed_origin(zenoh::sample::Locality::Remote)
        .wait()
        .unwrap();
    let publisher = rogue
        .declare_publisher("agile/robot/cell-3/state")
        .allowed_destination(zenoh::sample::Locality::Remote)
        .wait()
        .unwrap();
    let end = Instant::now() + Duration::from_secs(40);
    while session_files(&rec).is_empty() {
        assert!(Instant::now() < end, "nothing recorded");
        std::thread::sleep(Duration::from_millis(100));
    }
    let mut sent = 0u64;
    while sent < 100 {
        assert!(Instant::now() < end, "the rogue heard no states");
        let Ok(s) = heard.recv_timeout(Duration::from_secs(1)) else {
            continue;
        };
        let Some(s) = s else { continue };
        let mut v: serde_json::Value = serde_json::from_slice(&s.payload().to_bytes()).unwrap();
        v["seq"] = serde_json::json!(sent);
        publisher.put(v.to_string()).wait().unwrap();
        sent += 1;
    }
    drop(publisher);
    rogue.close().wait().unwrap();
    assert!(wait_exit(&mut edge, 40).success());
    std::thread::sleep(Duration::from_secs(2));
    terminate(&station);
    assert!(wait_exit(&mut station, 20).success());
    let files = session_files(&rec);
    assert_eq!(files.len(), 1, "{files:?}");
    let info = inspect(&files[0]).unwrap();
    assert!(info.duplicate_robot_id, "flagged in the metadata");
    let out = Command::new(env!("CARGO_BIN_EXE_agile-station"))
        .args(["sessions", "--dir"])
        .arg(&rec)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("TWO PUBLISHERS AS cell-3"), "{text}");
}
