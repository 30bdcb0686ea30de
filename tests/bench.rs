//! System test: `agile bench` on a small folder of part files, as a user runs it: the tables,
//! the CSV's columns, the plots, a bad part file named and left out, a configuration that
//! fails every episode reported as failures, bad arguments refused, and Ctrl-C keeping what
//! finished.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The columns `episodes.csv` promises (docs/metrics.md), in order.
const COLUMNS: [&str; 33] = [
    "part",
    "set",
    "hard",
    "hard_reasons",
    "face",
    "row",
    "seed",
    "episode",
    "episode_seed",
    "goal_yaw_deg",
    "yaw_judged",
    "outcome",
    "reason",
    "agent",
    "time_s",
    "collided",
    "jerk_rms_m_s3",
    "jerk_peak_m_s3",
    "jitter_rms_mm",
    "jitter_max_mm",
    "jitter_lag_cycles",
    "peak_wrist_torque_nm",
    "flip_wrist_torque_nm",
    "min_manipulability",
    "singularity",
    "t_inf_p50_ms",
    "latency_mean_ms",
    "primitives",
    "flips",
    "frames",
    "deadline_misses",
    "wall_s",
    "rerun",
];

const PLATE: &str = r#"
name = "test-plate"
family = "battery"
outline_mm = [[-30, -20], [30, -20], [30, 20], [-30, 20]]
thickness_mm = 6.0
mass_kg = 0.06
friction_table = 0.5
friction_finger = 0.8
[appearance]
front_rgb = [60, 90, 160]
back_rgb = [40, 40, 45]
side_rgb = [50, 70, 120]
reflectivity = 0.1
[[front_features]]
kind = "label"
shape = "rect"
center_mm = [0, 0]
size_mm = [36, 20]
rgb = [250, 250, 240]
"#;

fn agile() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_agile"));
    c.current_dir(env!("CARGO_MANIFEST_DIR"));
    c
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("agile-bench-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A part folder: the example bracket, a plate, and a file that is not a part.
fn part_folder(root: &Path) -> PathBuf {
    let dir = root.join("parts");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/parts/example-bracket.toml"),
        dir.join("bracket.toml"),
    )
    .unwrap();
    std::fs::write(dir.join("plate.toml"), PLATE).unwrap();
    std::fs::write(dir.join("broken.toml"), "name = 3\n").unwrap();
    dir
}

fn records(out: &Path) -> (Vec<String>, Vec<csv::StringRecord>) {
    let mut r = csv::Reader::from_path(out.join("episodes.csv")).unwrap();
    let header = r.headers().unwrap().iter().map(str::to_string).collect();
    (header, r.records().map(Result::unwrap).collect())
}

fn col(header: &[String], name: &str) -> usize {
    header.iter().position(|h| h == name).unwrap()
}

fn png_size(path: &Path) -> (u32, u32) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "{}", path.display());
    let be = |i: usize| u32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    (be(16), be(20))
}

#[test]
fn bench_writes_tables_csv_and_plots_and_names_the_bad_part_file() {
    let root = scratch("run");
    let parts = part_folder(&root);
    let out = root.join("out");
    let o = agile()
        .args(["bench", "--episodes-per-part", "1"])
        .args([
            "--rows",
            "agile,sync,sync-125ms,direct,choose",
            "--jobs",
            "2",
            "--seed",
            "7",
            "--parts",
        ])
        .arg(&parts)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(
        stderr.contains("broken.toml"),
        "the bad file is named: {stderr}"
    );
    let (header, recs) = records(&out);
    assert_eq!(header, COLUMNS);
    assert_eq!(recs.len(), 10, "2 parts × 1 episode × 5 rows");
    let (row, part, outcome) = (
        col(&header, "row"),
        col(&header, "part"),
        col(&header, "outcome"),
    );
    for r in ["agile", "sync", "sync-125ms", "direct", "choose"] {
        let mut ps: Vec<&str> = recs
            .iter()
            .filter(|x| &x[row] == r)
            .map(|x| &x[part])
            .collect();
        ps.sort_unstable();
        assert_eq!(ps, ["example-bracket", "test-plate"], "row {r}");
    }
    let known = [
        "success",
        "wrong_face",
        "misplaced",
        "slip",
        "drop",
        "collision",
        "torque_overload",
        "singularity",
        "ik_failure",
        "timeout",
    ];
    for x in &recs {
        assert!(known.contains(&&x[outcome]), "{:?}", &x[outcome]);
        let t: f64 = x[col(&header, "time_s")].parse().unwrap();
        assert!(t > 0.0 && t <= 61.0, "time {t}");
        let frames: u64 = x[col(&header, "frames")].parse().unwrap();
        assert!(frames > 0);
        assert_eq!(&x[col(&header, "seed")], "7");
        // Each task asked for a yaw, in [−90°, 90°).
        let yaw: f64 = x[col(&header, "goal_yaw_deg")].parse().unwrap();
        assert!((-90.0..90.0).contains(&yaw), "{yaw}");
        // A part that started back up and ended front up was flipped (nothing else turns a
        // part over): its turn was measured.
        let flip: f64 = x[col(&header, "flip_wrist_torque_nm")].parse().unwrap();
        let flips = &x[col(&header, "flips")];
        if &x[col(&header, "face")] == "back" && &x[outcome] == "success" {
            assert!(flip > 0.0 && !flips.is_empty(), "{:?}", x);
        }
        // Each row flips the way it says; `choose` either way.
        let allowed: &[&str] = match &x[row] {
            "direct" => &["direct_flip"],
            "choose" => &["pivot_flip", "direct_flip"],
            _ => &["pivot_flip"],
        };
        assert!(
            flips
                .split('+')
                .filter(|f| !f.is_empty())
                .all(|f| allowed.contains(&f)),
            "{:?}",
            x
        );
    }
    // The same episode starts the same in every row.
    for p in ["example-bracket", "test-plate"] {
        let seeds: Vec<&str> = recs
            .iter()
            .filter(|x| &x[part] == p)
            .map(|x| &x[col(&header, "episode_seed")])
            .collect();
        assert!(seeds.iter().all(|s| *s == seeds[0]), "{p}: {seeds:?}");
    }
    // Any one episode re-runs alone, the same, from its part, row and seed. A latency profile's
    // row, because its inference latencies are drawn from the seed: the other rows deliver
    // after the T_inf measured on this host, which a loaded host can stretch past a tick.
    let x = recs.iter().find(|x| &x[row] == "sync-125ms").unwrap();
    let again = root.join("again");
    let o = agile()
        .args([
            "bench",
            "--seed",
            "7",
            "--episodes-per-part",
            "1",
            "--episode",
            "0",
        ])
        .args(["--only", &x[part], "--rows", "sync-125ms", "--parts"])
        .arg(&parts)
        .arg("--out")
        .arg(&again)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (_, one) = records(&again);
    assert_eq!(one.len(), 1);
    for c in [
        "episode_seed",
        "face",
        "outcome",
        "reason",
        "time_s",
        "frames",
    ] {
        assert_eq!(one[0][col(&header, c)], x[col(&header, c)], "{c}");
    }
    let md = std::fs::read_to_string(out.join("bench.md")).unwrap();
    for needle in [
        "## Table II",
        "Agile-VLA (async)",
        "Sync (trajectory by the clock)",
        "× Direct flip",
        "Feasibility-aware flip",
        "## RQ3",
        "left out",
        "broken.toml",
    ] {
        assert!(md.contains(needle), "bench.md lacks {needle:?}:\n{md}");
    }
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("bench.json")).unwrap()).unwrap();
    assert_eq!(json["rows"].as_array().unwrap().len(), 5);
    assert_eq!(json["episodes"].as_array().unwrap().len(), 10);
    assert_eq!(json["setup"]["interrupted"], false);
    let agile_n = json["rows"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["row"] == "agile")
        .map(|r| r["all"]["n"].as_u64().unwrap());
    assert_eq!(agile_n, Some(2));
    for png in [
        "success.png",
        "time.png",
        "jerk.png",
        "jitter.png",
        "wrist_torque.png",
        "flip_torque.png",
    ] {
        assert_eq!(png_size(&out.join(png)), (960, 540), "{png}");
    }
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn a_configuration_that_fails_every_episode_is_reported_as_failures_not_a_crash() {
    // The camera's clock 50 ms ahead of the agent's: soft sync rejects every frame, so no
    // primitive starts and each task ends part_not_found (docs/closed-loop.md).
    let root = scratch("fail");
    let parts = part_folder(&root);
    let out = root.join("out");
    let o = agile()
        .args([
            "bench",
            "--episodes-per-part",
            "1",
            "--rows",
            "agile",
            "--any-yaw",
        ])
        .args(["--set", "backend.sim_camera_clock_offset_ms=50", "--parts"])
        .arg(&parts)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (header, recs) = records(&out);
    assert_eq!(recs.len(), 2);
    for x in &recs {
        assert_ne!(&x[col(&header, "outcome")], "success");
        // --any-yaw: no goal yaw asked or judged, and the re-run command keeps it so.
        assert_eq!(&x[col(&header, "goal_yaw_deg")], "NaN");
        assert_eq!(&x[col(&header, "yaw_judged")], "false");
        assert!(x[col(&header, "rerun")].contains("--any-yaw"));
        assert!(
            x[col(&header, "agent")].starts_with("part_not_found"),
            "{:?}",
            &x[col(&header, "agent")]
        );
    }
    let md = std::fs::read_to_string(out.join("bench.md")).unwrap();
    assert!(md.contains("0.0 % (0/2"), "{md}");
    std::fs::remove_dir_all(&root).unwrap();
}

fn refused(args: &[&str], out: &Path) -> String {
    let o = agile()
        .arg("bench")
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(!o.status.success(), "{args:?} was accepted");
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn bad_arguments_are_refused_by_name_before_any_episode_runs() {
    let root = scratch("bad");
    let out = root.join("out");
    let e = refused(&["--rows", "agile,fast"], &out);
    assert!(e.contains("unknown row `fast`"), "{e}");
    let e = refused(&["--set", "primitives.flip_support=sideways"], &out);
    assert!(e.contains("flip_support"), "{e}");
    let e = refused(&["--episodes-per-part", "0"], &out);
    assert!(e.contains("at least 1"), "{e}");
    let e = refused(&["--only", "did-999"], &out);
    assert!(e.contains("did-999"), "{e}");
    let e = refused(&["--parts", "/nonexistent/parts"], &out);
    assert!(e.contains("not did127"), "{e}");
    let e = refused(&["--set", "perception.virtual_latency_jitter_ms=5"], &out);
    assert!(e.contains("virtual_latency_jitter_ms"), "{e}");
    assert!(!out.exists(), "nothing was written for a refused run");
    std::fs::create_dir_all(&out).unwrap();
    let e = refused(&["--parts", "held-out"], &out);
    assert!(e.contains("exists") && e.contains("--force"), "{e}");
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn ctrl_c_mid_run_writes_the_tables_of_what_finished() {
    let root = scratch("sigint");
    let parts = part_folder(&root);
    let out = root.join("out");
    let mut child = agile()
        .args(["bench", "--episodes-per-part", "20", "--rows", "agile"])
        .args(["--jobs", "1", "--parts"])
        .arg(&parts)
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let csv = out.join("episodes.csv");
    let t0 = Instant::now();
    while std::fs::read_to_string(&csv).map_or(0, |s| s.lines().count()) < 2 {
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "no episode finished in 120 s"
        );
        assert!(child.try_wait().unwrap().is_none(), "the bench ended early");
        std::thread::sleep(Duration::from_millis(200));
    }
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let t1 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(
            t1.elapsed() < Duration::from_secs(90),
            "the bench did not stop within 90 s of Ctrl-C"
        );
        std::thread::sleep(Duration::from_millis(200));
    };
    assert!(status.success(), "{status}");
    let (_, recs) = records(&out);
    assert!(
        !recs.is_empty() && recs.len() < 40,
        "{} episodes",
        recs.len()
    );
    let md = std::fs::read_to_string(out.join("bench.md")).unwrap();
    assert!(md.contains("interrupted"), "{md}");
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("bench.json")).unwrap()).unwrap();
    assert_eq!(json["episodes"].as_array().unwrap().len(), recs.len());
    assert_eq!(json["setup"]["interrupted"], true);
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn table_iv_captures_shots_from_the_cell_adapts_deploys_and_runs_every_model_on_the_same_draws() {
    let root = scratch("iv");
    let parts = root.join("parts");
    std::fs::create_dir_all(&parts).unwrap();
    std::fs::write(parts.join("plate.toml"), PLATE).unwrap();
    let out = root.join("out");
    let o = agile()
        .args(["bench", "--table", "iv", "--shots", "2,1", "--jobs", "1"])
        .args(["--episodes-per-part", "1", "--seed", "7", "--parts"])
        .arg(&parts)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");

    // The table: base, N = 1, N = 2, and the paper's row beside it (it has no N = 2).
    let md = std::fs::read_to_string(out.join("table_iv.md")).unwrap();
    assert!(
        md.contains("| | base | N = 1 | N = 2 | paper N = 1 / 2 |"),
        "{md}"
    );
    assert!(md.contains("| 18.4 / — |"), "{md}");
    assert!(md.contains("| test-plate"), "{md}");

    // The capture session: two put-downs, Front then Back, labeled; N = 1 is its first shot.
    let mut r = csv::Reader::from_path(out.join("shots/test-plate/session.csv")).unwrap();
    let h: Vec<String> = r.headers().unwrap().iter().map(str::to_string).collect();
    let session: Vec<csv::StringRecord> = r.records().map(Result::unwrap).collect();
    assert_eq!(session.len(), 2);
    assert_eq!(&session[0][col(&h, "face")], "front");
    assert_eq!(&session[1][col(&h, "face")], "back");
    for s in &session {
        let put_downs: usize = s[col(&h, "put_downs")].parse().unwrap();
        assert!(put_downs >= 1, "{s:?}");
    }
    let coco = |n: &str| -> serde_json::Value {
        serde_json::from_slice(
            &std::fs::read(out.join(format!("shots/test-plate/{n}/labels.json"))).unwrap(),
        )
        .unwrap()
    };
    assert_eq!(coco("n1")["images"].as_array().unwrap().len(), 1);
    assert_eq!(coco("n2")["images"].as_array().unwrap().len(), 2);
    assert_eq!(
        std::fs::read(out.join("shots/test-plate/n1/shot-0.png")).unwrap(),
        std::fs::read(out.join("shots/test-plate/n2/shot-0.png")).unwrap(),
        "the first N shots of one session"
    );

    // Each adapted model deployed with its manifest, the sha256 the manifest declares.
    for n in ["n1", "n2"] {
        let onnx = std::fs::read(out.join(format!("models/test-plate-{n}.onnx"))).unwrap();
        let manifest: serde_json::Value = serde_json::from_slice(
            &std::fs::read(out.join(format!("models/test-plate-{n}.json"))).unwrap(),
        )
        .unwrap();
        use sha2::Digest;
        let sha: String = sha2::Sha256::digest(&onnx)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        assert_eq!(manifest["sha256"].as_str().unwrap(), sha);
        assert_eq!(
            manifest["version"].as_str().unwrap(),
            format!("test-plate-{n}")
        );
    }

    // One line per model; the adapted ones took time to tune, on 50 frames each.
    let mut r = csv::Reader::from_path(out.join("models.csv")).unwrap();
    let h: Vec<String> = r.headers().unwrap().iter().map(str::to_string).collect();
    let rows: Vec<csv::StringRecord> = r.records().map(Result::unwrap).collect();
    let got: Vec<&str> = rows.iter().map(|x| &x[col(&h, "row")]).collect();
    assert_eq!(got, ["base", "n1", "n2"]);
    for x in &rows {
        assert_eq!(&x[col(&h, "frames")], "50");
        let fb: f64 = x[col(&h, "deployed_front_back")].parse().unwrap();
        assert!((0.0..=1.0).contains(&fb));
        let tune: f64 = x[col(&h, "tune_s")].parse().unwrap();
        assert_eq!(tune > 0.0, &x[col(&h, "row")] != "base", "{x:?}");
    }

    // The closed loop: every model on the same draw, each line saying how to re-run it.
    let (header, eps) = records(&out);
    assert_eq!(header, COLUMNS);
    assert_eq!(eps.len(), 3);
    let seeds: Vec<&str> = eps
        .iter()
        .map(|x| &x[col(&header, "episode_seed")])
        .collect();
    assert!(seeds.iter().all(|s| *s == seeds[0]), "{seeds:?}");
    let mut rows: Vec<&str> = eps.iter().map(|x| &x[col(&header, "row")]).collect();
    rows.sort_unstable();
    assert_eq!(rows, ["base", "n1", "n2"]);
    for x in &eps {
        assert!(
            x[col(&header, "rerun")].contains("--table iv --parts"),
            "{x:?}"
        );
    }
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("table_iv.json")).unwrap()).unwrap();
    assert_eq!(json["models"].as_array().unwrap().len(), 3);
    assert_eq!(png_size(&out.join("table_iv.png")), (960, 540));
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn table_iv_refuses_table_ii_rows_bad_shot_counts_and_a_broken_part_file() {
    let root = scratch("iv-bad");
    let out = root.join("out");
    let e = refused(&["--table", "iv", "--rows", "agile"], &out);
    assert!(e.contains("--rows is Table II's"), "{e}");
    let e = refused(&["--table", "iv", "--shots", "5,0"], &out);
    assert!(e.contains("--shots 0") && e.contains("1..=50"), "{e}");
    let e = refused(&["--table", "v"], &out);
    assert!(e.contains("--table"), "{e}");
    // As the running cell does, a broken file among good ones stops it, named.
    let parts = part_folder(&root);
    let e = refused(&["--table", "iv", "--parts", parts.to_str().unwrap()], &out);
    assert!(e.contains("broken.toml"), "{e}");
    assert!(!out.exists(), "nothing was written for a refused run");
    std::fs::remove_dir_all(&root).unwrap();
}
