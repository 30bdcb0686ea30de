//! Models for deployment tests: the shipped base, files with their manifest beside them, and
//! probe graphs with the anchor interface (or deliberately not), plus the station CLI.

use agile_learn::model::export::{node, tensor_f32, value_info, IR_VERSION, OPSET};
use agile_learn::model::onnx_proto::{
    self, attribute_type, AttributeProto, GraphProto, ModelProto, OperatorSetIdProto,
};
use agile_shared::manifest::ModelManifest;
use agile_shared::signing::sha256_hex;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

/// Runs `agile-station ARGS --config CONFIG`.
pub fn station(args: &[&str], config: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_agile-station"))
        .args(args)
        .arg("--config")
        .arg(config)
        .output()
        .unwrap()
}

/// Its stdout and stderr.
pub fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// The shipped base model and its manifest.
pub fn base() -> (Vec<u8>, ModelManifest) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models");
    let onnx = std::fs::read(dir.join("anchor-base.onnx")).unwrap();
    let m = serde_json::from_slice(&std::fs::read(dir.join("anchor-base.json")).unwrap()).unwrap();
    (onnx, m)
}

/// Writes `X.onnx` and its manifest `X.json` (the base's, with a new version and sha256).
pub fn model_file(dir: &Path, version: &str, onnx: &[u8], base: &ModelManifest) -> PathBuf {
    let mut m = base.clone();
    m.parent_version = Some(base.version.clone());
    m.version = version.into();
    m.sha256 = sha256_hex(onnx);
    let p = dir.join(format!("{version}.onnx"));
    std::fs::write(&p, onnx).unwrap();
    std::fs::write(p.with_extension("json"), serde_json::to_vec(&m).unwrap()).unwrap();
    p
}

/// `rgbd` max-pooled by `k` (so `[N, 4, 120/k, 160/k]`), times `scale`, as `anchor_maps`.
pub fn probe_graph(k: i64, scale: f32) -> Vec<u8> {
    let ints = |name: &str, v: &[i64]| AttributeProto {
        name: name.into(),
        ints: v.to_vec(),
        r#type: attribute_type::INTS,
        ..AttributeProto::default()
    };
    let graph = GraphProto {
        node: vec![
            node(
                "MaxPool",
                "pool".into(),
                vec!["rgbd".into()],
                "pooled".into(),
                vec![ints("kernel_shape", &[k, k]), ints("strides", &[k, k])],
            ),
            node(
                "Mul",
                "scale".into(),
                vec!["pooled".into(), "s".into()],
                "anchor_maps".into(),
                vec![],
            ),
        ],
        name: "probe".into(),
        initializer: vec![tensor_f32("s", &[1], &[scale])],
        doc_string: String::new(),
        input: vec![value_info("rgbd", &[None, Some(4), Some(120), Some(160)])],
        output: vec![value_info(
            "anchor_maps",
            &[None, Some(4), Some(120 / k), Some(160 / k)],
        )],
    };
    onnx_proto::encode(&ModelProto {
        ir_version: IR_VERSION,
        producer_name: "deploy-test".into(),
        graph: Some(graph),
        opset_import: vec![OperatorSetIdProto {
            domain: String::new(),
            version: OPSET,
        }],
        ..ModelProto::default()
    })
}

/// Waits until `status` lists the robot running `version`.
pub fn wait_for_version(cfg: &Path, robot: &str, version: &str, secs: u64) {
    let end = Instant::now() + Duration::from_secs(secs);
    loop {
        let o = station(&["status", "--listen-s", "1.5"], cfg);
        let t = text(&o);
        if t.lines()
            .any(|l| l.starts_with(robot) && l.contains(version))
        {
            return;
        }
        assert!(
            Instant::now() < end,
            "{robot} never reported {version}:\n{t}"
        );
    }
}
