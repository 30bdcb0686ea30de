//! Edge and station as separate processes and Zenoh peers on loopback: the station records the
//! edge's session to one MCAP file, closed when the edge's liveliness token goes, holding every
//! message the edge says it published from the first one the station saw, with no gaps.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

mod common;

use common::{edge_binary, free_port, interrupt, terminate, test_dir, wait_exit, write, Proc};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// An edge (publishing for `edge_s` seconds, busy with tasks) and a station recording it, each
/// its own process and Zenoh peer; returns them with the test folder.
fn cell(name: &str, edge_s: u32) -> (Proc, Proc, PathBuf) {
    cell_with(name, edge_s, "", "mode = \"save\"\n")
}

/// [`cell`] with extra `[recorder]` lines and the `[rerun]` section's mode lines.
fn cell_with(
    name: &str,
    edge_s: u32,
    recorder_extra: &str,
    rerun_mode: &str,
) -> (Proc, Proc, PathBuf) {
    let (edge, dir) = edge_with(name, edge_s, recorder_extra, rerun_mode);
    (edge, station(&dir), dir)
}

/// The edge of [`cell_with`], and the folder with the station's config beside it.
fn edge_with(name: &str, edge_s: u32, recorder_extra: &str, rerun_mode: &str) -> (Proc, PathBuf) {
    let dir = test_dir(name);
    let port = free_port();
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/anchor-base.onnx");
    write(
        &dir.join("edge.toml"),
        &format!(
            "robot_id = \"cell-9\"\n[perception]\nmodel = \"{model}\"\n[zenoh]\nlisten = [\"tcp/127.0.0.1:{port}\"]\n"
        ),
    );
    let rec = dir.join("rec");
    write(
        &dir.join("station.toml"),
        &format!(
            "[zenoh]\nconnect = [\"tcp/127.0.0.1:{port}\"]\n[recorder]\ndir = \"{0}\"\nflush_ms = 500\n{recorder_extra}[rerun]\n{rerun_mode}rrd_dir = \"{0}\"\n",
            rec.display()
        ),
    );
    let edge = Proc(
        Command::new(edge_binary())
            .args(["run", "--config"])
            .arg(dir.join("edge.toml"))
            .args([
                "--duration-s",
                &edge_s.to_string(),
                "--auto-task",
                "--report",
            ])
            .arg(dir.join("edge.json"))
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    );
    (edge, dir)
}

/// A station serving `dir`'s `station.toml` for at most 60 s.
fn station(dir: &Path) -> Proc {
    Proc(
        Command::new(env!("CARGO_BIN_EXE_agile-station"))
            .args(["serve", "--config"])
            .arg(dir.join("station.toml"))
            .args(["--duration-s", "60"])
            .stdout(Stdio::piped())
            .spawn()
            .unwrap(),
    )
}

/// `agile-station sessions --dir <dir>/rec`: the listing's line for `file`.
fn listed(dir: &Path, file: &Path) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_agile-station"))
        .args(["sessions", "--dir"])
        .arg(dir.join("rec"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    let name = file.file_name().unwrap().to_string_lossy().to_string();
    text.lines()
        .find(|l| l.contains(&name))
        .unwrap_or_else(|| panic!("{name} not listed: {text}"))
        .to_string()
}

fn sessions(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir.join("rec")) else {
        return Vec::new(); // the station has not made it yet
    };
    entries
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect()
}

#[test]
fn the_station_records_the_edge_session_completely() {
    let (mut edge, mut station, dir) = cell("serve", 10);
    let report = dir.join("edge.json");
    assert!(wait_exit(&mut edge, 60).success(), "the edge ran");
    // The edge's token went with it; give the station a moment to close the file, then stop it
    // as a service manager would: SIGTERM.
    std::thread::sleep(Duration::from_secs(2));
    terminate(&station);
    assert!(
        wait_exit(&mut station, 20).success(),
        "the station stopped cleanly on SIGTERM"
    );

    let sent: serde_json::Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    let files = sessions(&dir);
    assert_eq!(files.len(), 1, "one session: {files:?}");
    let bytes = std::fs::read(&files[0]).unwrap();
    // Per wire topic: how many messages, and the edge's first seq among them.
    let mut seen: BTreeMap<String, (u64, u64)> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let suffix = m.channel.topic.trim_start_matches("/robot/cell-9/");
        let wire = match suffix {
            "state" | "anchor" | "event" | "metrics" => suffix,
            "camera/meta" => "camera/color",
            _ => continue,
        };
        let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
        let seq = v["seq"].as_u64().unwrap();
        let e = seen.entry(wire.to_string()).or_insert((0, seq));
        e.0 += 1;
        e.1 = e.1.min(seq);
    }
    for topic in ["state", "anchor", "camera/color", "event", "metrics"] {
        let published = sent["published"][topic].as_u64().unwrap();
        let (n, first) = seen
            .get(topic)
            .copied()
            .unwrap_or_else(|| panic!("no {topic}"));
        assert!(n > 0, "{topic}");
        assert_eq!(
            n,
            published - first,
            "{topic}: recorded everything from seq {first} on"
        );
    }
    let md = mcap::read::LinearReader::new(&bytes)
        .unwrap()
        .find_map(|r| match r.unwrap() {
            mcap::records::Record::Metadata(m) => Some(m),
            _ => None,
        })
        .expect("the session was closed with its metadata");
    assert_eq!(md.metadata["robot"], "cell-9");
    // The edge said it was going before its token went.
    assert_eq!(md.metadata["end"], "robot_shutdown");
    assert!(
        listed(&dir, &files[0]).contains("closed: robot shut down"),
        "{}",
        listed(&dir, &files[0])
    );
    for (k, v) in &md.metadata {
        if k.starts_with("gaps.") {
            assert_eq!(v, "0", "{k}");
        }
    }
    // The session's Rerun dashboard beside it, readable by Rerun's own tools.
    let rrd = files[0].with_extension("rrd");
    assert!(rrd.is_file(), "{} written", rrd.display());
    common::check_rrd(
        &rrd,
        &[
            "/world/tcp@Transform3D:translation",
            "/world/tcp_trail@LineStrips3D:strips",
            "/world/table@Boxes3D:half_sizes",
            "/world/camera/image@EncodedImage:blob",
            "/world/camera/image@Pinhole:image_from_camera",
            "/world/camera/image/anchor@Points2D:positions",
            "/world/anchor/point@Points3D:positions",
            "/world/anchor/part_axis@LineStrips3D:strips",
            "/plots/joints/q0@Scalars:scalars",
            "/plots/wrench/wrist_torque@Scalars:scalars",
            "/plots/timing/period_error_max_us@Scalars:scalars",
            "/plots/timing/t_inf_ms@Scalars:scalars",
            "/events@TextLog:text",
        ],
    );
    // The same session replayed from the MCAP into the same dashboard.
    let replayed = dir.join("replayed.rrd");
    let out = Command::new(env!("CARGO_BIN_EXE_agile-station"))
        .arg("replay")
        .arg(&files[0])
        .arg("--rrd")
        .arg(&replayed)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{said}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let states = seen["state"].0;
    assert!(
        said.contains(&format!("{states} states")),
        "every recorded state drawn: {said}"
    );
    common::check_rrd(
        &replayed,
        &[
            "/world/tcp@Transform3D:translation",
            "/world/camera/image@EncodedImage:blob",
            "/events@TextLog:text",
        ],
    );
    // A file that is not MCAP is a clear error.
    let out = Command::new(env!("CARGO_BIN_EXE_agile-station"))
        .arg("replay")
        .arg(dir.join("edge.toml"))
        .arg("--rrd")
        .arg(dir.join("x.rrd"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("not a readable MCAP file"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn the_dashboard_streams_live_to_a_rerun_viewer_over_grpc() {
    // Rerun's own receiver (PyPI rerun-sdk): listens for SDK connections, writes what arrives.
    let port = free_port();
    let dir = test_dir("grpc-viewer");
    let live = dir.join("live.rrd");
    let rerun = std::path::Path::new(env!("AGILE_VENV_PYTHON")).with_file_name("rerun");
    let mut viewer = Proc(
        Command::new(&rerun)
            .args(["--port", &port.to_string(), "--save"])
            .arg(&live)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    std::thread::sleep(Duration::from_secs(2));
    let mode = format!("mode = \"grpc\"\ngrpc_url = \"rerun+http://127.0.0.1:{port}/proxy\"\n");
    let (mut edge, mut station, _dir) = cell_with("grpc", 8, "", &mode);
    assert!(wait_exit(&mut edge, 60).success(), "the edge ran");
    std::thread::sleep(Duration::from_secs(2));
    interrupt(&station);
    assert!(wait_exit(&mut station, 20).success());
    std::thread::sleep(Duration::from_secs(1));
    interrupt(&viewer);
    // Rerun's receiver flushes what it has as it goes; how long it takes to exit (10 s was once
    // not enough on this 2-core machine under the test suite's load) is not what is tested.
    if common::exited_within(&mut viewer, 30).is_none() {
        eprintln!("rerun's receiver did not exit within 30 s of SIGINT; reading what it wrote");
    }
    // What reached Rerun's receiver (a stream: no footer to verify).
    common::check_rrd_columns(
        &live,
        &[
            "/world/tcp@Transform3D:translation",
            "/plots/joints/q0@Scalars:scalars",
            "/events@TextLog:text",
        ],
    );
}

#[test]
fn with_task_split_each_task_gets_its_own_file_from_start_to_outcome() {
    let (mut edge, mut station, dir) =
        cell_with("split", 40, "split = \"task\"\n", "mode = \"off\"\n");
    assert!(wait_exit(&mut edge, 90).success(), "the edge ran");
    std::thread::sleep(Duration::from_secs(2));
    interrupt(&station);
    assert!(wait_exit(&mut station, 20).success());
    let mut task_files = 0;
    for f in sessions(&dir) {
        let bytes = std::fs::read(&f).unwrap();
        let mut kinds = Vec::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            if m.channel.topic.ends_with("/event") {
                let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
                kinds.push(v["event"]["kind"].as_str().unwrap_or("?").to_string());
            }
        }
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        if name.contains("-task") {
            task_files += 1;
            assert_eq!(
                kinds.first().map(String::as_str),
                Some("task_started"),
                "{name}: {kinds:?}"
            );
            // The last task may still be running when the edge stops.
            if kinds.iter().any(|k| k == "outcome") {
                assert_eq!(
                    kinds.last().map(String::as_str),
                    Some("outcome"),
                    "{name}: {kinds:?}"
                );
            }
            assert_eq!(
                kinds.iter().filter(|k| *k == "task_started").count(),
                1,
                "{name}"
            );
        } else {
            assert!(
                !kinds.iter().any(|k| k == "task_started"),
                "{name}: {kinds:?}"
            );
        }
    }
    assert!(
        task_files >= 2,
        "at least two tasks ran in 40 s: {task_files}"
    );
}

#[test]
fn a_station_killed_mid_session_leaves_a_file_the_next_station_repairs_and_records_on() {
    use zenoh::Wait;
    let (mut edge, mut station1, dir) = cell("kill", 40);
    // A watcher of the edge's own metrics, beside the stations: the control loop's deadline
    // misses over the fault, whatever the recordings hold.
    let toml = std::fs::read_to_string(dir.join("station.toml")).unwrap();
    let endpoint = toml
        .split('"')
        .find(|t| t.starts_with("tcp/"))
        .unwrap()
        .to_string();
    let mut zc = zenoh::Config::default();
    zc.insert_json5("mode", "\"peer\"").unwrap();
    zc.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]"))
        .unwrap();
    zc.insert_json5("scouting/multicast/enabled", "false")
        .unwrap();
    let watcher = zenoh::open(zc).wait().unwrap();
    let metrics = watcher
        .declare_subscriber("agile/robot/cell-9/metrics")
        .wait()
        .unwrap();
    // Wait until the session file has data, let it record a few seconds, then SIGKILL.
    let end = Instant::now() + Duration::from_secs(30);
    while sessions(&dir).is_empty() {
        assert!(Instant::now() < end, "no session file appeared");
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_secs(4));
    assert!(listed(&dir, &sessions(&dir)[0]).contains("being written"));
    let killed_at = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64;
    station1.0.kill().unwrap();
    let _ = station1.0.wait();
    let files = sessions(&dir);
    assert_eq!(files.len(), 1);
    let cut = files[0].clone();
    let bytes = std::fs::read(&cut).unwrap();
    let mut last = 0u64;
    let mut n = 0u64;
    let stream =
        mcap::MessageStream::new_with_options(&bytes, mcap::read::Options::IgnoreEndMagic.into())
            .unwrap();
    for m in stream {
        let Ok(m) = m else { break };
        n += 1;
        last = last.max(m.log_time);
    }
    assert!(n > 100, "{n} messages readable");
    // flush_ms = 500: what was received more than about a second before the kill is on disk.
    let lost_ms = killed_at.saturating_sub(last) / 1_000_000;
    assert!(
        lost_ms <= 1500,
        "the readable part ends {lost_ms} ms before the kill"
    );
    println!("station SIGKILLed: the file's readable part ends {lost_ms} ms before the kill");
    assert!(
        listed(&dir, &cut).contains("cut short"),
        "{}",
        listed(&dir, &cut)
    );

    // The next station repairs it on start (standard readers open it, every readable message
    // kept) and records the still-running edge into a new file.
    let mut station2 = station(&dir);
    let end = Instant::now() + Duration::from_secs(30);
    let next = loop {
        assert!(Instant::now() < end, "the second station recorded nothing");
        if let Some(f) = sessions(&dir).into_iter().find(|f| *f != cut) {
            break f;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let repaired = agile_station::recorder::inspect::inspect(&cut).unwrap();
    assert!(repaired.complete, "repaired on start");
    assert_eq!(
        repaired.end,
        Some(agile_station::recorder::SessionEnd::Repaired)
    );
    assert_eq!(repaired.messages.values().sum::<u64>(), n);
    assert!(mcap::Summary::read(&std::fs::read(&cut).unwrap())
        .unwrap()
        .is_some());
    assert!(cut.with_extension("mcap.cut").exists());

    // The edge's loop through it all: every 1 s metrics window from the kill to the new file.
    // The new file exists before its first flush (flush_ms = 500), and a file with no readable
    // message yet has no span: wait for its first message.
    let end = Instant::now() + Duration::from_secs(10);
    let resumed_at = loop {
        let first = agile_station::recorder::inspect::inspect(&next)
            .unwrap()
            .span_ns
            .0;
        if first > 0 {
            break first;
        }
        assert!(
            Instant::now() < end,
            "the second station's file stayed empty"
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    let (mut windows, mut misses) = (0u64, 0u64);
    while let Ok(Some(m)) = metrics.try_recv() {
        let v: serde_json::Value = serde_json::from_slice(&m.payload().to_bytes()).unwrap();
        let stamp = v["stamp_ns"].as_u64().unwrap();
        if stamp + 1_000_000_000 >= killed_at && stamp <= resumed_at + 1_000_000_000 {
            windows += 1;
            misses += v["control"]["deadline_misses"].as_u64().unwrap();
        }
    }
    assert!(windows >= 1, "the edge's metrics went on");
    println!(
        "edge control loop from the station's kill to the next recording: {misses} deadline \
         misses over {windows} one-second windows"
    );

    // Then the edge dies (SIGKILL: no shutdown event): its session closes as "robot lost".
    std::thread::sleep(Duration::from_secs(3));
    edge.0.kill().unwrap();
    let _ = edge.0.wait();
    let end = Instant::now() + Duration::from_secs(20);
    let closed = loop {
        let i = agile_station::recorder::inspect::inspect(&next).unwrap();
        if i.complete {
            break i;
        }
        assert!(
            Instant::now() < end,
            "the dead edge's session was not closed"
        );
        std::thread::sleep(Duration::from_millis(200));
    };
    assert_eq!(
        closed.end,
        Some(agile_station::recorder::SessionEnd::RobotLost)
    );
    assert!(listed(&dir, &next).contains("robot lost"));
    terminate(&station2);
    assert!(wait_exit(&mut station2, 20).success());
}

#[test]
fn a_full_disk_stops_the_recorder_with_its_cause_the_edge_runs_on_and_the_file_reads_back() {
    const LIMIT: u64 = 256 * 1024;
    let (mut edge, dir) = edge_with("full", 25, "", "mode = \"off\"\n");
    // The disk "fills" at 256 KiB: a file-size limit (RLIMIT_FSIZE) on the station process
    // makes the write that crosses it fail as a full disk's would (EFBIG here, ENOSPC there).
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_agile-station"));
    cmd.args(["serve", "--config"])
        .arg(dir.join("station.toml"))
        .args(["--duration-s", "60"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    // SAFETY: setrlimit(2) between fork and exec touches only the child's own limits.
    unsafe {
        use std::os::unix::process::CommandExt;
        cmd.pre_exec(|| {
            let lim = libc::rlimit {
                rlim_cur: LIMIT,
                rlim_max: LIMIT,
            };
            if libc::setrlimit(libc::RLIMIT_FSIZE, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    let mut station = Proc(cmd.spawn().unwrap());
    let status = wait_exit(&mut station, 40);
    assert!(!status.success(), "the station stops on the failed write");
    let mut err = String::new();
    std::io::Read::read_to_string(&mut station.0.stderr.take().unwrap(), &mut err).unwrap();
    let files = sessions(&dir);
    assert_eq!(files.len(), 1, "{files:?}");
    let name = files[0].file_name().unwrap().to_string_lossy().to_string();
    // The cause, with the file, in the error chain the operator sees.
    assert!(
        err.contains(&name) && err.contains("File too large"),
        "{err}"
    );
    // The edge did not notice: still running.
    assert!(edge.0.try_wait().unwrap().is_none(), "the edge runs on");
    // What was flushed before the disk filled is readable once repaired.
    assert!(listed(&dir, &files[0]).contains("cut short"));
    let out = Command::new(env!("CARGO_BIN_EXE_agile-station"))
        .args(["sessions", "--repair"])
        .arg(&files[0])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r = agile_station::recorder::inspect::inspect(&files[0]).unwrap();
    let n: u64 = r.messages.values().sum();
    assert!(r.complete && n > 100, "{n} messages recovered");
    println!(
        "disk full at {LIMIT} B: {n} messages recovered; station said: {}",
        err.lines().last().unwrap_or("")
    );
    assert!(
        wait_exit(&mut edge, 40).success(),
        "the edge ended its run cleanly"
    );
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("edge.json")).unwrap()).unwrap();
    // Deadline misses are reported, not asserted: on a shared VM they are the host's
    // (docs/control-timing.md); docs/reliability.md has the figures.
    println!(
        "edge over the run: {} cycles, {} deadline misses",
        report["control"]["cycles"], report["control"]["deadline_misses"]
    );
    assert!(
        report["control"]["cycles"].as_u64().unwrap() > 1000,
        "{report}"
    );
}

#[test]
fn status_lists_the_live_robot_with_its_model_and_loop_metrics() {
    let (_edge, _station, dir) = cell("status", 30);
    let end = Instant::now() + Duration::from_secs(40);
    let text = loop {
        let out = Command::new(env!("CARGO_BIN_EXE_agile-station"))
            .args(["status", "--listen-s", "2.5", "--config"])
            .arg(dir.join("station.toml"))
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8_lossy(&out.stdout).to_string();
        // The edge needs a few seconds to load its model and join.
        if text.contains("anchor-base-5") || Instant::now() > end {
            break text;
        }
    };
    let line = text
        .lines()
        .find(|l| l.starts_with("cell-9"))
        .unwrap_or_else(|| panic!("cell-9 listed:\n{text}"));
    assert!(line.contains("anchor-base-5"), "{line}");
    // Metrics arrive every second: the robot was heard within the listening window.
    let ago: f64 = line
        .split_whitespace()
        .rev()
        .nth(2) // "… 1.0 s ago"
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("a last-seen time: {line}"));
    assert!((0.0..3.0).contains(&ago), "{line}");
}

#[test]
fn capture_saves_full_resolution_colour_and_depth_frames_to_label() {
    let (_edge, _station, dir) = cell("capture", 30);
    let shots = dir.join("shots");
    let end = Instant::now() + Duration::from_secs(40);
    let out = loop {
        let out = Command::new(env!("CARGO_BIN_EXE_agile-station"))
            .args([
                "capture",
                "--robot",
                "cell-9",
                "--count",
                "2",
                "--interval-s",
                "0.3",
            ])
            .arg("--out")
            .arg(&shots)
            .arg("--config")
            .arg(dir.join("station.toml"))
            .output()
            .unwrap();
        // The edge needs a few seconds to load its model and join.
        if out.status.success() || Instant::now() > end {
            break out;
        }
        std::thread::sleep(Duration::from_millis(500));
    };
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for i in 0..2 {
        let color =
            agile_sim::render::RgbImage::load_png(&shots.join(format!("frame-00{i}.png"))).unwrap();
        let depth =
            agile_sim::render::DepthImage::load_png(&shots.join(format!("frame-00{i}.depth.png")))
                .unwrap();
        assert_eq!((color.width, color.height), (640, 480));
        assert_eq!((depth.width, depth.height), (640, 480));
        // A real depth image: the table and something nearer the camera on it.
        let (lo, hi) = depth
            .data
            .iter()
            .filter(|d| **d > 0)
            .fold((u16::MAX, 0), |(lo, hi), d| (lo.min(*d), hi.max(*d)));
        assert!(hi > lo + 5, "depth spans {lo}..{hi}");
    }
    let coco: serde_json::Value =
        serde_json::from_slice(&std::fs::read(shots.join("unlabeled.json")).unwrap()).unwrap();
    assert_eq!(coco["images"].as_array().unwrap().len(), 2);
    assert_eq!(coco["categories"][1]["name"], "back");

    // Nobody there: a clear error, not a hang.
    let out = Command::new(env!("CARGO_BIN_EXE_agile-station"))
        .args(["capture", "--robot", "nobody", "--count", "1"])
        .arg("--out")
        .arg(dir.join("none"))
        .arg("--config")
        .arg(dir.join("station.toml"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("is robot nobody running"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
