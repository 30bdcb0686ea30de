//! System test: a user's own part, end to end. A part file in a temporary folder is loaded by
//! the running simulated cell (`[backend] parts`); `agile-station capture --part` has the cell
//! put it down afresh before each of five frames, taken over Zenoh; the frames are labeled by
//! the label rule (the simulator's truth stands in for the person at the labeling page);
//! `agile-station adapt` makes a signed registry version from them, `deploy` hot-swaps it into
//! the running edge, and `task` runs a task on the part, which the cell's judge then judges.
//!
//! The edge runs in this process (so the judge can read its world); every station step is a
//! separate `agile-station` process talking to it over loopback Zenoh.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

mod common;
use common::{free_port, text};

use agile_edge::harness::sim_edge;
use agile_edge::net;
use agile_shared::config::{EdgeConfig, ZenohConfig};
use agile_shared::Face;
use agile_sim::judge::Outcome;
use agile_sim::render::{DepthImage, Look, RgbImage};
use rand::SeedableRng;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

const ROBOT: &str = "user-1";
/// A 9 V battery from the outside-the-generator catalog, renamed as a user's own part.
const PART: &str = "my-battery";

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

fn station(args: &[&str], cfg: &Path) -> Output {
    Command::new(Path::new(env!("CARGO_BIN_EXE_agile")).with_file_name("agile-station"))
        .args(args)
        .arg("--config")
        .arg(cfg)
        .output()
        .unwrap()
}

/// An edge served over Zenoh from this process, on a runtime of its own.
struct Served {
    rt: tokio::runtime::Runtime,
    session: zenoh::Session,
    stop: tokio::sync::watch::Sender<bool>,
    link: tokio::task::JoinHandle<Result<net::SentCounts, net::NetError>>,
    agent: agile_edge::agent::realtime::Agent,
}

impl Served {
    /// Serves `edge` with the Zenoh settings of `cfg`.
    fn new(cfg: &EdgeConfig, edge: agile_edge::bringup::Edge) -> Self {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .unwrap();
        let robot = edge.link.robot.clone();
        let handle = edge.agent.handle();
        let session = rt.block_on(net::open(&cfg.zenoh, &robot)).unwrap();
        let (stop, stop_rx) = tokio::sync::watch::channel(false);
        let link = {
            let s = session.clone();
            rt.spawn(async move { net::serve(&s, handle, edge.link, stop_rx).await })
        };
        Self {
            rt,
            session,
            stop,
            link,
            agent: edge.agent,
        }
    }

    /// Stops the link, closes the session, shuts the agent down.
    fn shut_down(self) {
        let _ = self.stop.send(true);
        self.rt.block_on(async {
            let _ = self.link.await;
            let _ = self.session.close().await;
        });
        let _stopped = self.agent.shutdown();
    }
}

/// A simulated cell serving the user's part file over loopback Zenoh, and a station config with
/// a registry holding the shipped base.
struct Cell {
    dir: PathBuf,
    cfg: PathBuf,
    base_version: String,
    served: Served,
    judge: sim_edge::SimJudge,
}

fn cell(tag: &str, robot: &str) -> Cell {
    let dir = std::env::temp_dir().join(format!("agile-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let parts = dir.join("parts");
    std::fs::create_dir_all(&parts).unwrap();
    let battery = std::fs::read_to_string(repo("configs/parts/real/battery-9v-6lr61.toml"))
        .unwrap()
        .replace("name = \"battery-9v-6lr61\"", &format!("name = \"{PART}\""));
    std::fs::write(parts.join("battery.toml"), battery).unwrap();

    let port = free_port();
    let cfg = dir.join("station.toml");
    std::fs::write(
        &cfg,
        format!(
            "[zenoh]\nconnect = [\"tcp/127.0.0.1:{port}\"]\n[registry]\ndir = \"{}\"\nkey_path = \"{}\"\n\
             [recorder]\ndir = \"{}\"\n[rerun]\nmode = \"off\"\n",
            dir.join("registry").display(),
            dir.join("keys/station.ed25519").display(),
            dir.join("rec").display()
        ),
    )
    .unwrap();
    let o = station(&["key"], &cfg);
    assert!(o.status.success(), "{}", text(&o));
    let public = String::from_utf8(o.stdout).unwrap().trim().to_string();
    let base = repo("models/anchor-base.onnx");
    let o = station(&["registry", "add", base.to_str().unwrap()], &cfg);
    assert!(o.status.success(), "{}", text(&o));
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(repo("models/anchor-base.json")).unwrap()).unwrap();
    let base_version = manifest["version"].as_str().unwrap().to_string();

    let mut edge_cfg = EdgeConfig {
        robot_id: robot.into(),
        zenoh: ZenohConfig {
            listen: vec![format!("tcp/127.0.0.1:{port}")],
            multicast_scouting: false,
            ..ZenohConfig::default()
        },
        ..EdgeConfig::default()
    };
    edge_cfg.perception.model = base;
    edge_cfg.backend.parts = vec![format!("{}/*.toml", parts.display())];
    edge_cfg.deploy.trusted_station_keys = vec![public];
    edge_cfg.control.lock_memory = false;
    edge_cfg.deploy.shadow.frames = 20;
    edge_cfg.validate().unwrap();
    let (edge, judge) = sim_edge::start_judged(&edge_cfg).unwrap();
    let served = Served::new(&edge_cfg, edge);
    Cell {
        dir,
        cfg,
        base_version,
        served,
        judge,
    }
}

#[test]
fn a_users_part_file_is_captured_labeled_adapted_deployed_and_judged() {
    let Cell {
        dir,
        cfg,
        base_version,
        served,
        judge,
    } = cell("user-part", ROBOT);

    // A part the cell does not know: the refusal lists the user's part beside the catalog.
    let start = Instant::now();
    let refused = loop {
        let o = station(
            &[
                "task", "--robot", ROBOT, "--part", "no-such", "--wait-s", "0",
            ],
            &cfg,
        );
        if text(&o).contains("refused") || start.elapsed() > Duration::from_secs(60) {
            break o;
        }
        std::thread::sleep(Duration::from_millis(500)); // the link is still coming up
    };
    assert!(!refused.status.success());
    assert!(
        text(&refused).contains(&format!("did-000..did-126 and the part files' {PART}")),
        "{}",
        text(&refused)
    );

    // Five shots, both faces, each after the cell put the part down afresh.
    let renderer = agile_sim::scene::cell_renderer();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let mut shots = Vec::new();
    let mut centres = Vec::new();
    for i in 0..5 {
        let face = if i % 2 == 0 { Face::Front } else { Face::Back };
        let out = dir.join(format!("capture-{i}"));
        let o = station(
            &[
                "capture",
                "--robot",
                ROBOT,
                "--count",
                "1",
                "--part",
                PART,
                "--faces",
                if face == Face::Front { "front" } else { "back" },
                "--interval-s",
                "0.3",
                "--out",
                out.to_str().unwrap(),
            ],
            &cfg,
        );
        assert!(o.status.success(), "capture {i}: {}", text(&o));
        // The cell's calibration came with the frames: the simulated cell's camera.
        let cam = agile_learn::fewshot::shots_camera::folder_camera(&out)
            .unwrap()
            .expect("capture writes camera.json");
        let sim = agile_sim::scene::cell_camera();
        assert_eq!(cam.intrinsics, sim.intrinsics);
        assert!(
            (cam.world_from_camera.translation.vector - sim.world_from_camera.translation.vector)
                .norm()
                < 1e-9
        );
        let (part, pose) = judge.part_at_rest().expect("the part rests on the table");
        assert_eq!((part.name(), pose.face), (PART, face));
        centres.push([pose.x_m, pose.y_m]);
        let truth = renderer
            .render(&part, &pose, &Look::default(), &mut rng)
            .truth;
        let color = RgbImage::load_png(&out.join("frame-000.png")).unwrap();
        let depth = DepthImage::load_png(&out.join("frame-000.depth.png")).unwrap();
        shots.push((
            format!("shot-{i}"),
            color,
            depth,
            truth.face,
            truth.anchor_px,
        ));
    }
    // Put down afresh each time: five different places.
    for i in 1..centres.len() {
        let moved = (centres[i][0] - centres[i - 1][0]).hypot(centres[i][1] - centres[i - 1][1]);
        assert!(moved > 1e-3, "shot {i} at the same place as shot {}", i - 1);
    }
    let list: Vec<_> = shots
        .iter()
        .map(|(n, c, d, f, a)| (n.clone(), c, d, *f, *a))
        .collect();
    let labels = agile_learn::fewshot::shots::write(&dir.join("shots"), &list).unwrap();
    // `adapt` reads the shots through the cell's camera, as a folder `capture` wrote would hold.
    std::fs::copy(
        dir.join("capture-0").join("camera.json"),
        dir.join("shots").join("camera.json"),
    )
    .unwrap();

    let o = station(
        &[
            "adapt",
            "--base",
            &base_version,
            "--shots",
            labels.to_str().unwrap(),
            "--out",
            "my-battery-1",
            "--epochs",
            "3",
        ],
        &cfg,
    );
    assert!(o.status.success(), "{}", text(&o));
    let o = station(
        &["deploy", "--model", "my-battery-1", "--robot", ROBOT],
        &cfg,
    );
    assert!(o.status.success(), "{}", text(&o));
    // Hot-swapped: the edge's metrics name the new version.
    let start = Instant::now();
    loop {
        let o = station(&["status", "--listen-s", "1.5"], &cfg);
        if text(&o).contains("my-battery-1") {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "never swapped: {}",
            text(&o)
        );
    }

    // A task on the part as it lies (Front up, the last shot's), then the judge's verdict.
    let o = station(
        &["task", "--robot", ROBOT, "--part", PART, "--wait-s", "120"],
        &cfg,
    );
    let out = text(&o);
    assert!(o.status.success(), "{out}");
    assert!(out.contains(&format!("started on {PART}")), "{out}");
    std::thread::sleep(Duration::from_millis(500)); // a released part settles
    let v = judge.verdict([0.45, 0.0], Some(0.0));
    assert_eq!(
        v.outcome,
        Outcome::Success,
        "judge: {}; agent: {out}",
        v.reason
    );
    assert!(out.contains("ended: success"), "{out}");

    served.shut_down();
    let _ = std::fs::remove_dir_all(&dir);
}

/// One HTTP/1.1 request to the labeling page; status and body.
fn http(addr: &str, method: &str, path: &str, body: &str) -> (u16, String) {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
    write!(
        s,
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )
    .unwrap();
    let mut out = String::new();
    s.read_to_string(&mut out).unwrap();
    let status = out
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    let body = out.split_once("\r\n\r\n").map_or("", |b| b.1).to_string();
    (status, body)
}

#[test]
fn the_fewshot_command_captures_takes_the_browsers_labels_adapts_and_promotes_from_shadow_a_bad_model_is_rolled_back(
) {
    const ROBOT_F: &str = "fewshot-1";
    let Cell {
        dir,
        cfg,
        base_version,
        served,
        judge: _,
    } = cell("fewshot-flow", ROBOT_F);
    let start = Instant::now();
    while !text(&station(&["status", "--listen-s", "1.5"], &cfg)).contains(ROBOT_F) {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the edge never came up"
        );
    }
    // The station records: a shadow's evidence must be, or the robot drops it.
    let exe = Path::new(env!("CARGO_BIN_EXE_agile")).with_file_name("agile-station");
    let _recorder = common::Killed(
        Command::new(&exe)
            .args(["serve", "--duration-s", "900", "--config"])
            .arg(&cfg)
            .stdout(std::process::Stdio::null())
            .spawn()
            .unwrap(),
    );
    let shots = dir.join("shots");
    let args = [
        "fewshot",
        "--robot",
        ROBOT_F,
        "--part",
        PART,
        "--place",
        "--count",
        "3",
        "--interval-s",
        "0.3",
        "--port",
        "0",
        "--dir",
        shots.to_str().unwrap(),
        "--version",
        "my-battery-f1",
        "--base",
        &base_version,
        "--label-timeout-s",
        "180",
        "--epochs",
        "3",
        "--config",
        cfg.to_str().unwrap(),
    ];
    let mut child = common::Killed(
        Command::new(&exe)
            .args(args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::fs::File::create(dir.join("fewshot.log")).unwrap())
            .spawn()
            .unwrap(),
    );
    let mut lines =
        std::io::BufRead::lines(std::io::BufReader::new(child.0.stdout.take().unwrap()));
    let mut said = Vec::new();
    let addr = loop {
        let Some(Ok(line)) = lines.next() else {
            panic!(
                "fewshot ended before the page: {said:?}\n{}",
                std::fs::read_to_string(dir.join("fewshot.log")).unwrap_or_default()
            );
        };
        said.push(line.clone());
        if let Some(url) = line.split_whitespace().find(|w| w.starts_with("http://")) {
            break url
                .trim_start_matches("http://")
                .trim_end_matches('/')
                .to_string();
        }
    };
    // The person at the page, in headless Chromium: where the base model proposes, they agree,
    // and set each face and click each anchor by hand (a slip onto the bare table first).
    let (status, body) = http(&addr, "GET", "/api/shots", "");
    assert_eq!(status, 200, "{body}");
    let state: serde_json::Value = serde_json::from_str(&body).unwrap();
    assert_eq!(state["proposes"], true);
    let files: Vec<String> = state["shots"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["file"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(files.len(), 3);
    let truth: Vec<serde_json::Value> = files
        .iter()
        .map(|f| {
            let (status, body) = http(&addr, "GET", &format!("/api/proposal/{f}"), "");
            assert_eq!(status, 200, "{body}");
            let p: serde_json::Value = serde_json::from_str(&body).unwrap();
            serde_json::json!({"file": f, "face": p["face"], "anchor_px": p["anchor_px"]})
        })
        .collect();
    let truth_path = dir.join("truth.json");
    std::fs::write(&truth_path, serde_json::to_vec(&truth).unwrap()).unwrap();
    let browser = Command::new(env!("AGILE_VENV_PYTHON"))
        .arg(repo("station/tests/browser/label_page.py"))
        .arg(format!("http://{addr}/"))
        .arg(&truth_path)
        .arg(dir.join("page.png"))
        .arg("--label-only")
        .output()
        .unwrap();
    assert!(
        browser.status.success(),
        "browser: {}{}",
        String::from_utf8_lossy(&browser.stdout),
        String::from_utf8_lossy(&browser.stderr)
    );
    for line in lines.by_ref() {
        said.push(line.unwrap());
    }
    let status = child.0.wait().unwrap();
    let log = std::fs::read_to_string(dir.join("fewshot.log")).unwrap_or_default();
    let out = said.join("\n");
    assert!(status.success(), "{out}\n{log}");
    for step in [
        "1/4 capture: 3 frames",
        "3/4 adapt",
        "4/4 deploy: my-battery-f1",
        "in shadow",
        "my-battery-f1 promoted",
        "with the shadow:",
    ] {
        assert!(out.contains(step), "{step}: {out}\n{log}");
    }
    assert!(shots.join("camera.json").exists());

    // A deliberately bad candidate: the same shots with every face label turned over.
    let bad = dir.join("shots-wrong");
    std::fs::create_dir_all(&bad).unwrap();
    for e in std::fs::read_dir(&shots).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, bad.join(p.file_name().unwrap())).unwrap();
    }
    let mut coco: serde_json::Value =
        serde_json::from_slice(&std::fs::read(bad.join("labels.json")).unwrap()).unwrap();
    for a in coco["annotations"].as_array_mut().unwrap() {
        let flipped = 3 - a["category_id"].as_u64().unwrap();
        a["category_id"] = flipped.into();
    }
    std::fs::write(bad.join("labels.json"), coco.to_string()).unwrap();
    let o = station(
        &[
            "adapt",
            "--base",
            &base_version,
            "--shots",
            bad.join("labels.json").to_str().unwrap(),
            "--out",
            "my-battery-wrong",
            "--epochs",
            "3",
        ],
        &cfg,
    );
    assert!(o.status.success(), "{}", text(&o));
    let o = station(
        &[
            "deploy",
            "--model",
            "my-battery-wrong",
            "--robot",
            ROBOT_F,
            "--shadow",
            "--baseline-s",
            "0",
            "--verdict-timeout-s",
            "120",
        ],
        &cfg,
    );
    let t = text(&o);
    assert!(
        !o.status.success(),
        "the wrong-labels model was promoted: {t}"
    );
    assert!(t.contains("my-battery-wrong rolled back"), "{t}");
    assert!(t.contains("my-battery-f1 keeps running"), "{t}");

    // Again: every step is found done.
    let o = Command::new(&exe).args(args).output().unwrap();
    let again = text(&o);
    assert!(o.status.success(), "{again}");
    for done in [
        "1/4 capture: 3 frames already in",
        "2/4 label: all 3 images labeled",
        "3/4 adapt: my-battery-f1 is already in the registry",
        "4/4 deploy: fewshot-1 already runs my-battery-f1",
    ] {
        assert!(again.contains(done), "{done}: {again}");
    }
    served.shut_down();
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_broken_part_file_among_good_ones_stops_the_cell_from_starting_and_names_it() {
    let dir = std::env::temp_dir().join(format!("agile-user-part-bad-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let good = std::fs::read_to_string(repo("configs/parts/real/airtag.toml")).unwrap();
    std::fs::write(dir.join("a-good.toml"), &good).unwrap();
    std::fs::write(
        dir.join("b-bad.toml"),
        good.replace("name = \"airtag\"", "name = \"tag-2\"")
            .replace("mass_kg = 0.011", "mass_kg = 9.0"),
    )
    .unwrap();
    let mut cfg = EdgeConfig::default();
    cfg.perception.model = repo("models/anchor-base.onnx");
    cfg.control.lock_memory = false;
    cfg.backend.parts = vec![format!("{}/*.toml", dir.display())];
    let err = match sim_edge::start(&cfg) {
        Ok(_) => panic!("the cell started without one of its part files"),
        Err(e) => format!("{e}"),
    };
    assert!(
        err.contains("backend.parts") && err.contains("b-bad.toml") && err.contains("mass_kg"),
        "{err}"
    );
    // A glob that matches nothing is no gap: the cell has the catalog and the good file.
    let parts = agile_edge::drivers::sim::cell_parts(&[
        format!("{}/a-*.toml", dir.display()),
        format!("{}/none/*.toml", dir.display()),
    ])
    .unwrap();
    assert_eq!(parts.len(), 128);
    assert_eq!(parts.last().unwrap().name(), "airtag");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_cell_without_an_operator_refuses_to_put_a_part_down() {
    let port = free_port();
    let mut cfg = EdgeConfig {
        robot_id: "no-operator-1".into(),
        zenoh: ZenohConfig {
            listen: vec![format!("tcp/127.0.0.1:{port}")],
            multicast_scouting: false,
            ..ZenohConfig::default()
        },
        ..EdgeConfig::default()
    };
    cfg.perception.model = repo("models/anchor-base.onnx");
    cfg.control.lock_memory = false;
    // The simulated drivers, but nobody to put parts down: as on a real cell.
    let parts = agile_edge::drivers::sim::cell_parts(&[]).unwrap();
    let (rig, _operator) =
        agile_edge::drivers::sim::realtime_cell(cfg.task.home_q_rad, 3, parts).unwrap();
    let edge = agile_edge::bringup::start(&cfg, rig, None, None).unwrap();
    let robot = edge.link.robot.clone();
    let served = Served::new(&cfg, edge);
    let client_cfg = ZenohConfig {
        connect: vec![format!("tcp/127.0.0.1:{port}")],
        multicast_scouting: false,
        ..ZenohConfig::default()
    };
    let reply = served.rt.block_on(async {
        let client = net::open(&client_cfg, &robot).await.unwrap();
        let place = agile_shared::wire::Command::PlacePart {
            part: "did-003".into(),
            face: Some(Face::Back),
        };
        // The link answers once it is up.
        let mut reply = None;
        for _ in 0..40 {
            if let Ok(r) =
                net::client::command(&client, &robot, place.clone(), Duration::from_secs(1)).await
            {
                reply = Some(r);
                break;
            }
            tokio::time::sleep(Duration::from_millis(250)).await;
        }
        let _ = client.close().await;
        reply.expect("the link answered")
    });
    assert!(!reply.ok, "{}", reply.detail);
    assert!(
        reply
            .detail
            .contains("needs a cell that puts parts down itself"),
        "{}",
        reply.detail
    );
    served.shut_down();
}
