//! The exported ONNX file is valid ONNX (Python `onnx.checker`) and ONNX Runtime computes what
//! candle computes.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_learn::model::{export, net, onnx_proto};
use agile_vision::anchor::{
    FACE_OUTPUT_NAME, GRID_H, GRID_W, INPUT_H, INPUT_NAME, INPUT_W, IN_CH, OUTPUT_NAME, OUT_CH,
};
use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use rand::{Rng, SeedableRng};
use std::path::{Path, PathBuf};

fn exported(seed: u64) -> (net::AnchorNet, Vec<u8>) {
    exported_as(net::NetConfig::default(), seed)
}

/// The default network with a face head.
fn with_face() -> net::NetConfig {
    net::NetConfig {
        face: Some(net::FaceConfig::default()),
        ..Default::default()
    }
}

fn exported_as(cfg: net::NetConfig, seed: u64) -> (net::AnchorNet, Vec<u8>) {
    let dev = Device::Cpu;
    let vars = VarMap::new();
    net::init_params(&cfg, &vars, seed, &dev).unwrap();
    let anet = net::AnchorNet::new(cfg, VarBuilder::from_varmap(&vars, DType::F32, &dev)).unwrap();
    let model = export::export(&cfg, &vars, &[("agile.version", "test".into())]).unwrap();
    (anet, onnx_proto::encode(&model))
}

fn temp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("agile-{}-{name}", std::process::id()))
}

#[test]
fn exported_model_passes_the_onnx_checker() {
    check_with_onnx(&exported(1).1, "['rgbd'] ['anchor_maps'] 17");
}

#[test]
fn a_model_with_a_face_head_passes_the_onnx_checker() {
    check_with_onnx(
        &exported_as(with_face(), 1).1,
        "['rgbd'] ['anchor_maps', 'face_logits'] 17",
    );
}

#[test]
fn every_shipped_model_passes_the_full_onnx_check() {
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models");
    let mut found = Vec::new();
    for dir in [models.clone(), models.join("no-ring")] {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "onnx") {
                found.push(p);
            }
        }
    }
    assert!(found.len() >= 3, "{found:?}");
    for p in found {
        check_with_onnx(&std::fs::read(&p).unwrap(), "['rgbd']");
    }
}

#[test]
fn a_metadata_key_is_set_once_the_last_value_winning() {
    let cfg = with_face();
    let vars = VarMap::new();
    net::init_params(&cfg, &vars, 1, &Device::Cpu).unwrap();
    let net_json = serde_json::to_string(&cfg).unwrap();
    let model = export::export(
        &cfg,
        &vars,
        &[
            ("agile.version", "a".into()),
            ("agile.net", net_json.clone()),
            ("agile.version", "b".into()),
        ],
    )
    .unwrap();
    let props: Vec<(&str, &str)> = model
        .metadata_props
        .iter()
        .map(|p| (p.key.as_str(), p.value.as_str()))
        .collect();
    assert_eq!(
        props,
        [("agile.net", net_json.as_str()), ("agile.version", "b")]
    );
}

/// Runs `onnx.checker` (full check) on `bytes` and requires `expect` (inputs, outputs, opset)
/// in what it prints.
fn check_with_onnx(bytes: &[u8], expect: &str) {
    let path = temp(&format!("checker-{}.onnx", bytes.len()));
    std::fs::write(&path, bytes).unwrap();
    let python = env!("AGILE_VENV_PYTHON");
    assert!(
        std::path::Path::new(python).exists(),
        "{python} missing: run scripts/setup-venv.sh (make test does)"
    );
    let out = std::process::Command::new(python)
        .args([
            "-c",
            "import onnx, sys; m = onnx.load(sys.argv[1]); onnx.checker.check_model(m, full_check=True); \
             print([i.name for i in m.graph.input], [o.name for o in m.graph.output], m.opset_import[0].version)",
        ])
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "onnx.checker: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains(expect), "{text}");
    std::fs::remove_file(&path).unwrap();
}

/// An ONNX Runtime session on `bytes`, with the library the build points at (one environment
/// per process: ONNX Runtime allows no second).
fn session(bytes: &[u8]) -> ort::session::Session {
    static ENV: std::sync::OnceLock<ort::environment::Environment> = std::sync::OnceLock::new();
    let env = ENV.get_or_init(|| {
        let lib =
            std::env::var("ORT_DYLIB_PATH").expect("ORT_DYLIB_PATH (set by .cargo/config.toml)");
        assert!(
            std::path::Path::new(&lib).is_file(),
            "{lib} missing: run scripts/fetch-onnxruntime.sh (make test does)"
        );
        ort::init_from(&lib)
            .unwrap()
            .with_telemetry(false)
            .build()
            .unwrap()
    });
    ort::session::Session::builder(env)
        .unwrap()
        .commit_from_memory(bytes)
        .unwrap()
}

#[test]
fn onnx_runtime_face_logits_equal_candle_face_logits() {
    let (anet, bytes) = exported_as(with_face(), 5);
    let dev = Device::Cpu;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
    let n = 2 * IN_CH * INPUT_H * INPUT_W;
    let input: Vec<f32> = (0..n).map(|_| rng.gen_range(-2.0f32..2.0)).collect();
    let x = Tensor::from_vec(input.clone(), (2, IN_CH, INPUT_H, INPUT_W), &dev).unwrap();
    let want = anet
        .forward_face(&x)
        .unwrap()
        .expect("a face head")
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    let mut s = session(&bytes);
    let t = ort::value::Tensor::from_array((
        [2i64, IN_CH as i64, INPUT_H as i64, INPUT_W as i64],
        input,
    ))
    .unwrap();
    let outputs = s.run(ort::inputs![INPUT_NAME => t]).unwrap();
    let (shape, got) = outputs[FACE_OUTPUT_NAME]
        .try_extract_tensor::<f32>()
        .unwrap();
    assert_eq!(shape.iter().copied().collect::<Vec<i64>>(), [2, 2]);
    let max_diff = want
        .iter()
        .zip(got)
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    assert!(
        want.iter().any(|v| v.abs() > 1e-3),
        "random logits should not all be ~0: {want:?}"
    );
    assert_ne!(want[0..2], want[2..4], "two inputs, two answers");
    assert!(max_diff <= 1e-4, "max |ORT − candle| = {max_diff}");
}

#[test]
fn onnx_runtime_output_equals_candle_output() {
    let (anet, bytes) = exported(2);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let n = IN_CH * INPUT_H * INPUT_W;
    let input: Vec<f32> = (0..n).map(|_| rng.gen_range(-2.0f32..2.0)).collect();

    let x = Tensor::from_vec(input.clone(), (1, IN_CH, INPUT_H, INPUT_W), &Device::Cpu).unwrap();
    let want = anet
        .forward(&x)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();

    let mut session = session(&bytes);
    let t = ort::value::Tensor::from_array((
        [1i64, IN_CH as i64, INPUT_H as i64, INPUT_W as i64],
        input,
    ))
    .unwrap();
    let outputs = session.run(ort::inputs![INPUT_NAME => t]).unwrap();
    let (shape, got) = outputs[OUTPUT_NAME].try_extract_tensor::<f32>().unwrap();
    assert_eq!(
        shape.iter().copied().collect::<Vec<i64>>(),
        [1, OUT_CH as i64, GRID_H as i64, GRID_W as i64]
    );
    let max_diff = want
        .iter()
        .zip(got)
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    let scale = want.iter().map(|v| v.abs()).fold(0f32, f32::max);
    assert!(
        scale > 0.1,
        "a random network's output should not be ~0 (max |y| = {scale})"
    );
    assert!(max_diff <= 1e-4, "max |ORT − candle| = {max_diff}");
}

#[test]
fn an_exported_model_imports_back_to_the_same_network() {
    use agile_learn::model::import::{import, ImportError};
    let (anet, bytes) = exported(4);
    let imported = import(&bytes, &Device::Cpu).unwrap();
    assert_eq!(imported.net, net::NetConfig::default());
    assert_eq!(imported.version.as_deref(), Some("test"));
    let back = net::AnchorNet::new(
        imported.net,
        VarBuilder::from_varmap(&imported.vars, DType::F32, &Device::Cpu),
    )
    .unwrap();
    let x = Tensor::randn(0f32, 1.0, (1, IN_CH, INPUT_H, INPUT_W), &Device::Cpu).unwrap();
    let a = anet
        .forward(&x)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    let b = back
        .forward(&x)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    assert_eq!(a, b);
    assert!(matches!(
        import(b"junk", &Device::Cpu),
        Err(ImportError::Decode(_))
    ));
    let mut truncated = bytes.clone();
    truncated.truncate(bytes.len() - 100);
    assert!(import(&truncated, &Device::Cpu).is_err());
}

#[test]
fn a_face_head_survives_export_and_import() {
    use agile_learn::model::import::import;
    let dev = Device::Cpu;
    let (anet, bytes) = exported_as(with_face(), 7);
    let imported = import(&bytes, &dev).unwrap();
    assert_eq!(imported.net, with_face());
    let back = net::AnchorNet::new(
        imported.net,
        VarBuilder::from_varmap(&imported.vars, DType::F32, &dev),
    )
    .unwrap();
    assert!(back.has_face_head());
    let x = Tensor::randn(0f32, 1.0, (1, IN_CH, INPUT_H, INPUT_W), &dev).unwrap();
    let logits = |n: &net::AnchorNet| {
        n.forward_face(&x)
            .unwrap()
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()
    };
    assert_eq!(logits(&anet), logits(&back));
    // Re-exported, it is the same file: nothing of the head is lost or renamed on the way.
    let again = export::export(
        &imported.net,
        &imported.vars,
        &[("agile.version", "test".into())],
    )
    .unwrap();
    assert_eq!(onnx_proto::encode(&again), bytes);
}

#[test]
fn a_model_from_before_face_heads_imports_without_one() {
    // `agile.net` as models were written before the face head existed: no `face` key.
    let (_, bytes) = exported(8);
    let mut m = <onnx_proto::ModelProto as prost::Message>::decode(bytes.as_slice()).unwrap();
    for p in &mut m.metadata_props {
        if p.key == "agile.net" {
            p.value = r#"{"widths":[8,16,32],"head":8}"#.into();
        }
    }
    let imported =
        agile_learn::model::import::import(&onnx_proto::encode(&m), &Device::Cpu).unwrap();
    assert_eq!(imported.net.face, None);
}
