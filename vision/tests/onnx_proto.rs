//! `keep_outputs`: the graph edit that gives the edge the face head alone.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_vision::onnx_proto::*;

fn node(name: &str, inputs: &[&str], outputs: &[&str]) -> NodeProto {
    NodeProto {
        name: name.into(),
        op_type: "Relu".into(),
        input: inputs.iter().map(|s| s.to_string()).collect(),
        output: outputs.iter().map(|s| s.to_string()).collect(),
        ..Default::default()
    }
}

fn value(name: &str) -> ValueInfoProto {
    ValueInfoProto {
        name: name.into(),
        r#type: None,
    }
}

fn weight(name: &str) -> TensorProto {
    TensorProto {
        name: name.into(),
        ..Default::default()
    }
}

/// Two branches from one input: x → a → maps (with weight wa), x → f → face (with weight wf).
fn two_branches() -> ModelProto {
    ModelProto {
        graph: Some(GraphProto {
            node: vec![
                node("a", &["x", "wa"], &["a"]),
                node("f", &["x", "wf"], &["f"]),
                node("maps", &["a"], &["maps"]),
                node("face", &["f"], &["face"]),
            ],
            initializer: vec![weight("wa"), weight("wf")],
            input: vec![value("x")],
            output: vec![value("maps"), value("face")],
            ..Default::default()
        }),
        ..Default::default()
    }
}

#[test]
fn keeping_one_output_keeps_its_branch_and_nothing_of_the_other() {
    let m = two_branches();
    let face = keep_outputs(&m, &["face"]).unwrap();
    let g = face.graph.as_ref().unwrap();
    let names: Vec<&str> = g.node.iter().map(|n| n.name.as_str()).collect();
    assert_eq!(names, ["f", "face"], "topological order kept");
    let weights: Vec<&str> = g.initializer.iter().map(|t| t.name.as_str()).collect();
    assert_eq!(weights, ["wf"]);
    assert_eq!(g.output.len(), 1);
    assert_eq!(g.output[0].name, "face");
    assert_eq!(g.input, m.graph.as_ref().unwrap().input, "the input stays");
    // Both outputs: the model unchanged; it survives an encode/decode round trip.
    assert_eq!(keep_outputs(&m, &["maps", "face"]).unwrap(), m);
    assert_eq!(decode(&encode(&face)).unwrap(), face);
}

#[test]
fn keeping_an_output_the_graph_lacks_is_refused() {
    assert_eq!(keep_outputs(&two_branches(), &["logits"]), None);
    assert_eq!(keep_outputs(&ModelProto::default(), &["face"]), None);
    assert!(decode(&[0xff, 0xff, 0xff]).is_err());
}

#[test]
fn mutated_onnx_bytes_decode_or_fail_and_what_decodes_can_be_pruned() {
    let seed = encode(&two_branches());
    let mut m = agile_shared::mutate::Mutator::new(16);
    let mut decoded = 0;
    for _ in 0..100_000 {
        let bent = m.mutate(&seed);
        if let Ok(model) = decode(&bent) {
            // The pruning the edge applies to a pushed model's graph, on whatever decoded.
            if let Some(pruned) = keep_outputs(&model, &["face"]) {
                assert_eq!(pruned.graph.unwrap().output.len(), 1);
            }
            decoded += 1;
        }
    }
    assert!(decoded > 100, "{decoded} decoded");
}
