//! System test: models exported by the station load in the edge's ONNX Runtime session, and bad
//! models or inputs are clear errors.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_edge::perception::{AnchorModel, ModelError, SessionSettings};
use agile_learn::model::{export, net::NetConfig, onnx_proto};
use agile_vision::anchor::{INPUT_H, INPUT_W, IN_CH};

fn model_bytes(edit: impl FnOnce(&mut onnx_proto::ModelProto)) -> Vec<u8> {
    let mut m = export::export_initialized(&NetConfig::default(), 5).unwrap();
    edit(&mut m);
    onnx_proto::encode(&m)
}

#[test]
fn a_station_model_loads_self_tests_and_runs() {
    let mut m = AnchorModel::from_bytes(&model_bytes(|_| {}), SessionSettings::default()).unwrap();
    m.self_test().unwrap();
    let out = m.run(&vec![0.5; IN_CH * INPUT_H * INPUT_W]).unwrap();
    assert_eq!(out.maps.len(), 4 * 60 * 80);
    assert!(out.maps.iter().all(|v| v.is_finite()));
    assert!(!m.has_face_head());
    assert!(!m.face_head_pruned());
    assert_eq!(out.face_logits, None);
}

fn face_model_bytes(edit: impl FnOnce(&mut onnx_proto::ModelProto)) -> Vec<u8> {
    let cfg = NetConfig {
        face: Some(agile_learn::model::net::FaceConfig::default()),
        ..Default::default()
    };
    let mut m = export::export_initialized(&cfg, 5).unwrap();
    edit(&mut m);
    onnx_proto::encode(&m)
}

#[test]
fn a_model_with_a_face_head_gives_its_logits() {
    let mut m =
        AnchorModel::from_bytes(&face_model_bytes(|_| {}), SessionSettings::default()).unwrap();
    assert!(m.has_face_head());
    let grey = m.run(&vec![0.0; IN_CH * INPUT_H * INPUT_W]).unwrap();
    let bright = m.run(&vec![1.5; IN_CH * INPUT_H * INPUT_W]).unwrap();
    let (g, b) = (grey.face_logits.unwrap(), bright.face_logits.unwrap());
    assert!(g.iter().chain(&b).all(|v| v.is_finite()));
    assert_ne!(g, b, "the logits depend on the image");
    m.self_test().unwrap();
}

#[test]
fn mirrored_views_average_the_face_logits_and_keep_the_frames_own_maps() {
    use agile_vision::anchor::mirror_input;
    let mut m =
        AnchorModel::from_bytes(&face_model_bytes(|_| {}), SessionSettings::default()).unwrap();
    assert!(
        m.face_head_pruned(),
        "the views run on the face head's own graph"
    );
    // An image that is not symmetric, so each mirror is a different input.
    let n = IN_CH * INPUT_H * INPUT_W;
    let image: Vec<f32> = (0..n)
        .map(|i| ((i * 7919) % 1000) as f32 / 400.0 - 1.2)
        .collect();
    let alone = m.run(&image).unwrap();
    let one = m.run_views(&image, 1).unwrap();
    assert_eq!(one, alone, "one view is the frame alone");
    let each: Vec<[f32; 2]> = [(false, false), (true, true), (true, false), (false, true)]
        .iter()
        .map(|&(fx, fy)| {
            m.run(&mirror_input(&image, fx, fy))
                .unwrap()
                .face_logits
                .unwrap()
        })
        .collect();
    assert_ne!(each[0], each[1], "the mirror is another input to the head");
    for views in [2usize, 4] {
        let out = m.run_views(&image, views).unwrap();
        assert_eq!(out.maps, alone.maps, "the maps are the frame's own");
        let got = out.face_logits.unwrap();
        for k in 0..2 {
            let want = each[..views].iter().map(|l| l[k]).sum::<f32>() / views as f32;
            assert!(
                (got[k] - want).abs() < 1e-5,
                "{views} views, logit {k}: {} vs mean {want}",
                got[k]
            );
        }
    }
    // Asking for more views than there are mirrors asks for all four.
    assert_eq!(
        m.run_views(&image, 9).unwrap(),
        m.run_views(&image, 4).unwrap()
    );
    // A model without a face head gives its maps, whatever is asked.
    let mut plain =
        AnchorModel::from_bytes(&model_bytes(|_| {}), SessionSettings::default()).unwrap();
    assert_eq!(
        plain.run_views(&image, 4).unwrap(),
        plain.run(&image).unwrap()
    );
}

#[test]
fn a_face_output_of_another_name_or_shape_is_refused() {
    let renamed = face_model_bytes(|m| {
        let g = m.graph.as_mut().unwrap();
        g.output[1].name = "face".into();
        let last = g.node.len() - 1;
        g.node[last].output[0] = "face".into();
    });
    let err = AnchorModel::from_bytes(&renamed, SessionSettings::default())
        .err()
        .unwrap();
    assert!(
        err.to_string()
            .contains("or it and `face_logits`, found [\"anchor_maps\", \"face\"]"),
        "{err}"
    );
    // Three logits: widen the dense layer so the graph itself stays valid.
    let three = face_model_bytes(|m| {
        let g = m.graph.as_mut().unwrap();
        for t in &mut g.initializer {
            if t.name == "face_fc.weight" {
                let row = t.raw_data.len() / 2;
                let first = t.raw_data[..row].to_vec();
                t.raw_data.extend_from_slice(&first);
                t.dims[0] = 3;
            }
            if t.name == "face_fc.bias" {
                t.raw_data.extend_from_slice(&0f32.to_le_bytes());
                t.dims[0] = 3;
            }
        }
        if let Some(onnx_proto::dimension::Value::DimValue(c)) = g.output[1]
            .r#type
            .as_mut()
            .and_then(|t| t.tensor_type.as_mut())
            .and_then(|t| t.shape.as_mut())
            .and_then(|s| s.dim[1].value.as_mut())
        {
            *c = 3;
        }
    });
    let err = AnchorModel::from_bytes(&three, SessionSettings::default())
        .err()
        .unwrap();
    assert!(
        err.to_string()
            .contains("`face_logits` has shape [-1, 3], expected [-1, 2]"),
        "{err}"
    );
}

#[test]
fn corrupt_bytes_are_refused() {
    let err = AnchorModel::from_bytes(b"definitely not onnx", SessionSettings::default())
        .err()
        .unwrap();
    assert!(matches!(err, ModelError::Load(_)), "{err}");
    let mut truncated = model_bytes(|_| {});
    truncated.truncate(truncated.len() / 2);
    let err = AnchorModel::from_bytes(&truncated, SessionSettings::default())
        .err()
        .unwrap();
    assert!(matches!(err, ModelError::Load(_)), "{err}");
}

#[test]
fn a_model_with_another_interface_is_refused_naming_it() {
    let renamed = model_bytes(|m| {
        let g = m.graph.as_mut().unwrap();
        g.input[0].name = "image".into();
        g.node[0].input[0] = "image".into();
    });
    let err = AnchorModel::from_bytes(&renamed, SessionSettings::default())
        .err()
        .unwrap();
    assert!(
        err.to_string().contains("expected one input named `rgbd`"),
        "{err}"
    );

    // Three input channels: shrink the first convolution to match so the graph itself is valid.
    let three = model_bytes(|m| {
        let g = m.graph.as_mut().unwrap();
        if let Some(onnx_proto::dimension::Value::DimValue(c)) = g.input[0]
            .r#type
            .as_mut()
            .and_then(|t| t.tensor_type.as_mut())
            .and_then(|t| t.shape.as_mut())
            .and_then(|s| s.dim[1].value.as_mut())
        {
            *c = 3;
        }
        let w = g
            .initializer
            .iter_mut()
            .find(|t| t.name == "e1.weight")
            .unwrap();
        let (co, k) = (w.dims[0] as usize, w.dims[2] as usize);
        // Keep input channels 0..3 of each output filter ([co, 4, k, k] f32, little-endian).
        let mut raw = Vec::new();
        for o in 0..co {
            let start = o * 4 * k * k * 4;
            raw.extend_from_slice(&w.raw_data[start..start + 3 * k * k * 4]);
        }
        w.raw_data = raw;
        w.dims[1] = 3;
    });
    let err = AnchorModel::from_bytes(&three, SessionSettings::default())
        .err()
        .unwrap();
    assert!(
        err.to_string().contains("has shape [-1, 3, 120, 160]"),
        "{err}"
    );
}

#[test]
fn nan_input_and_nan_producing_models_are_caught() {
    let mut m = AnchorModel::from_bytes(&model_bytes(|_| {}), SessionSettings::default()).unwrap();
    let mut input = vec![0.0; IN_CH * INPUT_H * INPUT_W];
    input[17] = f32::NAN;
    assert!(matches!(m.run(&input), Err(ModelError::NonFiniteInput)));
    assert!(matches!(
        m.run(&input[..10]),
        Err(ModelError::InputLength { .. })
    ));
    m.self_test().unwrap(); // still usable after bad input

    let poisoned = model_bytes(|m| {
        let g = m.graph.as_mut().unwrap();
        let b = g
            .initializer
            .iter_mut()
            .find(|t| t.name == "out.bias")
            .unwrap();
        b.raw_data[..4].copy_from_slice(&f32::NAN.to_le_bytes());
    });
    let mut bad = AnchorModel::from_bytes(&poisoned, SessionSettings::default()).unwrap();
    assert!(matches!(bad.self_test(), Err(ModelError::NonFiniteOutput)));
}

fn shipped() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/anchor-base.onnx")
}

#[test]
fn the_shipped_model_matches_its_manifest() {
    use sha2::Digest;
    let bytes = std::fs::read(shipped()).unwrap();
    let man: agile_shared::manifest::ModelManifest =
        serde_json::from_slice(&std::fs::read(shipped().with_extension("json")).unwrap()).unwrap();
    let sha: String = sha2::Sha256::digest(&bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    assert_eq!(man.sha256, sha);
    assert!(bytes.len() <= 5 << 20, "model is {} bytes", bytes.len());
    assert_eq!(man.inputs[0].name, "rgbd");
    assert_eq!(man.inputs[0].shape, [-1, 4, 120, 160]);
    assert_eq!(man.outputs[0].name, "anchor_maps");
    assert!(man.training_seed.is_some());
}

#[test]
fn an_empty_table_gives_no_anchor() {
    use rand::SeedableRng;
    let model = AnchorModel::load(&shipped(), SessionSettings::default()).unwrap();
    let mut p =
        agile_edge::perception::Perception::new(model, agile_sim::scene::cell_camera(), 0.15);
    let cat = agile_sim::catalog::did127(agile_sim::catalog::DID127_SEED).unwrap();
    let pose = agile_sim::pose::PartPose {
        x_m: 3.0,
        y_m: 0.0,
        yaw_rad: 0.0,
        face: agile_shared::Face::Front,
    };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    for _ in 0..5 {
        let look = agile_sim::render::Look::randomized(&mut rng);
        let f = agile_sim::scene::cell_renderer().render(&cat[0].part, &pose, &look, &mut rng);
        let out = p.perceive(&f.color.data, &f.depth.data).unwrap();
        assert!(
            out.detection.is_none(),
            "saw {:?} on an empty table",
            out.detection
        );
        assert!(out.rejected.is_some());
    }
}

#[test]
fn malformed_frames_are_errors_and_the_stage_keeps_working() {
    use agile_edge::perception::{Perception, PerceptionError};
    let model = AnchorModel::load(&shipped(), SessionSettings::default()).unwrap();
    let mut p = Perception::new(model, agile_sim::scene::cell_camera(), 0.15);
    let rgb = vec![100u8; 640 * 480 * 3];
    let depth = vec![700u16; 640 * 480];
    assert!(matches!(
        p.perceive(&rgb[..1000], &depth),
        Err(PerceptionError::Frame(_))
    ));
    assert!(matches!(
        p.perceive(&rgb, &vec![0u16; 640 * 480]),
        Err(PerceptionError::Frame(_))
    ));
    assert!(p.perceive(&rgb, &depth).is_ok());
}

#[test]
fn front_anchors_from_the_segmented_centroid_land_nearer_the_truth_than_the_models_pixel() {
    use agile_edge::perception::{FrontAnchor, Perception};
    use rand::{Rng, SeedableRng};
    let cat = agile_sim::catalog::did127(agile_sim::catalog::DID127_SEED).unwrap();
    let parts: Vec<_> = cat
        .iter()
        .filter(|c| c.split == agile_sim::catalog::Split::HeldOut)
        .collect();
    let stage = |front| {
        let model = AnchorModel::load(&shipped(), SessionSettings::default()).unwrap();
        Perception::new(model, agile_sim::scene::cell_camera(), 0.15).with_front_anchor(front)
    };
    let (mut by_model, mut by_centroid) = (stage(FrontAnchor::Model), stage(FrontAnchor::Centroid));
    let renderer = agile_sim::scene::cell_renderer();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
    let (mut model_err, mut centroid_err) = (Vec::new(), Vec::new());
    while model_err.len() < 12 {
        let part = &parts[rng.gen_range(0..parts.len())].part;
        let pose = agile_sim::scene::random_pose(&mut rng, Some(agile_shared::Face::Front));
        let look = agile_sim::render::Look::randomized(&mut rng);
        let f = renderer.render(part, &pose, &look, &mut rng);
        if !f.truth.fully_visible {
            continue;
        }
        let err = |p: &mut Perception| {
            let d = p
                .perceive(&f.color.data, &f.depth.data)
                .unwrap()
                .detection?;
            let t = f.truth.centroid_px;
            (d.class == agile_shared::Face::Front)
                .then(|| (d.anchor_px[0] - t[0]).hypot(d.anchor_px[1] - t[1]))
        };
        if let (Some(m), Some(c)) = (err(&mut by_model), err(&mut by_centroid)) {
            model_err.push(m);
            centroid_err.push(c);
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (m, c) = (median(&mut model_err), median(&mut centroid_err));
    eprintln!("Front anchor error median: model {m:.2} px, centroid {c:.2} px");
    assert!(c < 0.6, "centroid: {centroid_err:?}");
    assert!(c < m, "model {model_err:?} vs centroid {centroid_err:?}");
}

#[test]
fn a_gpu_provider_missing_from_the_runtime_falls_back_to_the_cpu_and_says_so() {
    use agile_edge::perception::provider;
    use agile_shared::config::ExecutionProvider;
    // The PyPI wheel this suite runs on is ONNX Runtime's CPU build: TensorRT and CUDA are
    // named as missing, in the order tried, and the session runs on the CPU.
    let env = agile_edge::perception::runtime::environment().unwrap();
    let bytes = std::fs::read(shipped()).unwrap();
    let settings = SessionSettings {
        provider: ExecutionProvider::Tensorrt,
        tensorrt_cache: Some(std::env::temp_dir().join("agile-trt-cache")),
        ..SessionSettings::default()
    };
    let built = provider::build(env, &bytes, &settings).unwrap();
    assert_eq!(built.runs_on, ExecutionProvider::Cpu);
    assert_eq!(built.fell_back.len(), 2, "{:?}", built.fell_back);
    assert!(
        built.fell_back[0].contains("TensorrtExecutionProvider is not in this ONNX Runtime build"),
        "{:?}",
        built.fell_back
    );
    assert!(
        built.fell_back[1].contains("CUDAExecutionProvider is not in this ONNX Runtime build"),
        "{:?}",
        built.fell_back
    );
    // The model keeps what it runs on, for the log, metrics and `agile-edge perceive`.
    let model = AnchorModel::load(&shipped(), settings).unwrap();
    assert_eq!(model.runs_on(), ExecutionProvider::Cpu);
    let cpu = AnchorModel::load(&shipped(), SessionSettings::default()).unwrap();
    assert_eq!(cpu.runs_on(), ExecutionProvider::Cpu);
}
