//! System test: `agile demo` brings up a station and a simulated edge as Zenoh peers on
//! loopback, runs episodes with both faces up, and leaves a complete MCAP session, its Rerun
//! dashboard and a summary — exiting zero whatever the episodes' outcomes.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use std::path::Path;
use std::process::Command;

#[test]
fn the_demo_runs_both_primitives_and_records_mcap_and_rrd() {
    let out = std::env::temp_dir().join(format!("agile-demo-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/models/anchor-base.onnx");
    let run = Command::new(env!("CARGO_BIN_EXE_agile"))
        .args([
            "demo",
            "--episodes",
            "2",
            "--episode-timeout-s",
            "60",
            "--model",
            model,
        ])
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(
        stdout.contains("primitives")
            && stdout.contains("outcome")
            && stdout.contains("by the judge"),
        "{stdout}"
    );

    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    let episodes = summary["episodes"].as_array().unwrap();
    assert_eq!(episodes.len(), 2);
    let faces: Vec<&str> = episodes
        .iter()
        .map(|e| e["face"].as_str().unwrap())
        .collect();
    assert_eq!(faces, ["front", "back"]);
    let verdicts = [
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
    for e in episodes {
        assert!(!e["outcome"].as_str().unwrap().is_empty(), "{e}");
        // The judge's verdict beside the agent's claim, never instead of it.
        assert!(verdicts.contains(&e["judge"].as_str().unwrap()), "{e}");
        assert!(!e["judge_reason"].as_str().unwrap().is_empty(), "{e}");
        assert!(!e["primitives"].as_array().unwrap().is_empty(), "{e}");
    }
    assert!(summary["control"]["cycles"].as_u64().unwrap() > 100);

    let recs = summary["recordings"].as_array().unwrap();
    assert_eq!(recs.len(), 1, "one robot session");
    let mcap_path = recs[0]["mcap"].as_str().unwrap();
    let bytes = std::fs::read(mcap_path).unwrap();
    let n = mcap::MessageStream::new(&bytes).unwrap().count();
    assert!(n > 500, "{n} messages recorded");
    for (topic, gaps) in recs[0]["gaps"].as_object().unwrap() {
        assert_eq!(gaps.as_u64(), Some(0), "{topic}");
    }
    let rrd = recs[0]["rrd"].as_str().unwrap();
    let python = env!("AGILE_VENV_PYTHON");
    let rerun = Path::new(python).with_file_name("rerun");
    let verify = Command::new(&rerun)
        .args(["rrd", "verify", rrd])
        .output()
        .unwrap();
    assert!(
        verify.status.success(),
        "{}",
        String::from_utf8_lossy(&verify.stderr)
    );
}
