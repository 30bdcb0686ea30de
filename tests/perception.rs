//! System test: models exported by the station load in the edge's ONNX Runtime session, and bad
//! models or inputs are clear errors.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_edge::perception::{AnchorModel, ModelError, SessionSettings};
use agile_shared::anchor::{INPUT_H, INPUT_W, IN_CH};
use agile_station::model::{export, net::NetConfig, onnx_proto};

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
    assert_eq!(out.len(), 4 * 60 * 80);
    assert!(out.iter().all(|v| v.is_finite()));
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
