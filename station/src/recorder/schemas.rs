//! The JSON schemas of the recorded channels: Foxglove's well-known schemas where one fits (so
//! Foxglove Studio shows a 3-D TCP frame, the camera and the event log), and our own for the
//! rest. Ours describe the wire messages' top-level fields; the wire codec is the full contract.

use serde_json::{json, Value};

/// A schema as MCAP stores it.
#[derive(Debug, Clone)]
pub struct ChannelSchema {
    /// Schema name (`foxglove.FrameTransform`, `agile.State`, ...).
    pub name: &'static str,
    /// The JSON Schema document.
    pub schema: Value,
}

fn time() -> Value {
    json!({
        "type": "object",
        "title": "time",
        "properties": {
            "sec": {"type": "integer", "minimum": 0},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999u32}
        }
    })
}

fn vec3() -> Value {
    json!({
        "type": "object",
        "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}
    })
}

/// `foxglove.FrameTransform`: the TCP in the base frame.
pub fn frame_transform() -> ChannelSchema {
    ChannelSchema {
        name: "foxglove.FrameTransform",
        schema: json!({
            "title": "foxglove.FrameTransform",
            "description": "A transform between two reference frames in 3D space",
            "type": "object",
            "properties": {
                "timestamp": time(),
                "parent_frame_id": {"type": "string"},
                "child_frame_id": {"type": "string"},
                "translation": vec3(),
                "rotation": {
                    "type": "object",
                    "properties": {
                        "x": {"type": "number"}, "y": {"type": "number"},
                        "z": {"type": "number"}, "w": {"type": "number"}
                    }
                }
            }
        }),
    }
}

/// `foxglove.CompressedImage`: a JPEG colour frame, base64 in JSON.
pub fn compressed_image() -> ChannelSchema {
    ChannelSchema {
        name: "foxglove.CompressedImage",
        schema: json!({
            "title": "foxglove.CompressedImage",
            "description": "A compressed image",
            "type": "object",
            "properties": {
                "timestamp": time(),
                "frame_id": {"type": "string"},
                "data": {"type": "string", "contentEncoding": "base64"},
                "format": {"type": "string"}
            }
        }),
    }
}

/// `foxglove.CameraCalibration`: the colour camera's pinhole model.
pub fn camera_calibration() -> ChannelSchema {
    let numbers = || json!({"type": "array", "items": {"type": "number"}});
    ChannelSchema {
        name: "foxglove.CameraCalibration",
        schema: json!({
            "title": "foxglove.CameraCalibration",
            "description": "Camera calibration parameters",
            "type": "object",
            "properties": {
                "timestamp": time(),
                "frame_id": {"type": "string"},
                "width": {"type": "integer", "minimum": 0},
                "height": {"type": "integer", "minimum": 0},
                "distortion_model": {"type": "string"},
                "D": numbers(),
                "K": numbers(),
                "R": numbers(),
                "P": numbers()
            }
        }),
    }
}

/// `foxglove.Log`: events as log lines.
pub fn log() -> ChannelSchema {
    ChannelSchema {
        name: "foxglove.Log",
        schema: json!({
            "title": "foxglove.Log",
            "description": "A log message",
            "type": "object",
            "properties": {
                "timestamp": time(),
                "level": {
                    "title": "foxglove.LogLevel",
                    "description": "0 unknown, 1 debug, 2 info, 3 warning, 4 error, 5 fatal",
                    "oneOf": [
                        {"title": "UNKNOWN", "const": 0}, {"title": "DEBUG", "const": 1},
                        {"title": "INFO", "const": 2}, {"title": "WARNING", "const": 3},
                        {"title": "ERROR", "const": 4}, {"title": "FATAL", "const": 5}
                    ]
                },
                "message": {"type": "string"},
                "name": {"type": "string"},
                "file": {"type": "string"},
                "line": {"type": "integer", "minimum": 0}
            }
        }),
    }
}

fn header_props() -> Value {
    json!({
        "schema": {"type": "integer", "description": "wire schema version"},
        "stamp_ns": {"type": "integer", "description": "ns since the Unix epoch"},
        "seq": {"type": "integer", "description": "per-topic sequence number from 0"}
    })
}

fn ours(name: &'static str, description: &str, fields: Value) -> ChannelSchema {
    let mut props = header_props();
    if let (Some(p), Some(f)) = (props.as_object_mut(), fields.as_object()) {
        for (k, v) in f {
            p.insert(k.clone(), v.clone());
        }
    }
    ChannelSchema {
        name,
        schema: json!({
            "title": name,
            "description": description,
            "type": "object",
            "required": ["schema", "stamp_ns", "seq"],
            "properties": props
        }),
    }
}

fn joints() -> Value {
    json!({"type": "array", "items": {"type": "number"}, "minItems": 6, "maxItems": 6})
}

/// `agile.State`: joint state, TCP, wrench, gripper, mode (50 Hz).
pub fn state() -> ChannelSchema {
    ours(
        "agile.State",
        "Robot state: joints (rad, rad/s), commanded joints, TCP pose, wrist wrench (N, N·m), gripper, mode",
        json!({
            "q_rad": joints(),
            "qd_rad_s": joints(),
            "q_cmd_rad": joints(),
            "tcp": {"type": "object", "properties": {
                "position_m": {"type": "array", "items": {"type": "number"}},
                "orientation_xyzw": {"type": "array", "items": {"type": "number"}}
            }},
            "wrench": {"type": "object", "properties": {
                "force_n": {"type": "array", "items": {"type": "number"}},
                "torque_nm": {"type": "array", "items": {"type": "number"}}
            }},
            "gripper": {"type": "object", "properties": {
                "width_mm": {"type": "number"},
                "force_n": {"type": "number"},
                "object_detected": {"type": "boolean"}
            }},
            "mode": {"type": "string", "enum": ["idle", "running", "protective_stop", "emergency_stop"]}
        }),
    )
}

/// `agile.Anchor`: the perception result (10 Hz).
pub fn anchor() -> ChannelSchema {
    ours(
        "agile.Anchor",
        "Anchor detection: class, anchor pixel, world point, tangent, confidence, inference latency, model version",
        json!({
            "detection": {"type": ["object", "null"], "properties": {
                "class": {"type": "string", "enum": ["front", "back"]},
                "anchor_px": {"type": "array", "items": {"type": "number"}},
                "confidence": {"type": "number"},
                "world_point_m": {"type": ["array", "null"], "items": {"type": "number"}},
                "tangent": {"type": ["array", "null"], "items": {"type": "number"}},
                "yaw_rad": {"type": ["number", "null"]}
            }},
            "t_inf_us": {"type": "integer"},
            "model_version": {"type": "string"}
        }),
    )
}

/// `agile.Event`: task, phase, outcome and fault events as the edge sent them.
pub fn event() -> ChannelSchema {
    ours(
        "agile.Event",
        "Task events: started, phase, outcome, fault, model swapped, command accepted, shutdown",
        json!({
            "level": {"type": "string", "enum": ["info", "warn", "error"]},
            "event": {"type": "object", "properties": {"kind": {"type": "string"}}}
        }),
    )
}

/// `agile.Metrics`: loop and perception statistics (1 Hz).
pub fn metrics() -> ChannelSchema {
    ours(
        "agile.Metrics",
        "Control loop period error (µs), deadline misses, perception T_inf (ms), sync rejections, model version",
        json!({
            "control": {"type": "object"},
            "perception": {"type": "object"},
            "model_version": {"type": "string"},
            "uptime_s": {"type": "number"}
        }),
    )
}

/// `agile.Shadow`: a candidate model in shadow beside the live one, frame by frame.
pub fn shadow() -> ChannelSchema {
    ours(
        "agile.Shadow",
        "Shadow deployment: the live and the candidate model's detections of one frame, their agreement (face, anchor px and mm) and the tally the promote rule reads",
        json!({
            "live_version": {"type": "string"},
            "candidate_version": {"type": "string"},
            "live": {"type": ["object", "null"]},
            "candidate": {"type": ["object", "null"]},
            "counted": {"type": "boolean"},
            "face_agrees": {"type": ["boolean", "null"]},
            "anchor_px": {"type": ["number", "null"]},
            "anchor_mm": {"type": ["number", "null"]},
            "candidate_confidence": {"type": "number"},
            "candidate_t_inf_us": {"type": "integer"},
            "tally": {"type": "object"}
        }),
    )
}

/// `agile.DepthFrameMeta`: the depth frames' metadata (a `CameraFrameMeta` with
/// `depth_unit_m`; the 16-bit PNG is on the `foxglove.CompressedImage` channel beside it).
pub fn depth_meta() -> ChannelSchema {
    ours(
        "agile.DepthFrameMeta",
        "Depth frame metadata: size, encoding (png16), intrinsics [fx, fy, cx, cy], metres per depth unit, the camera's pose and the table's plane in the base frame",
        json!({
            "width": {"type": "integer"},
            "height": {"type": "integer"},
            "encoding": {"type": "string"},
            "intrinsics": {"type": "array", "items": {"type": "number"}},
            "depth_unit_m": {"type": "number"},
            "base_from_camera": {"type": ["object", "null"]},
            "table": {"type": ["array", "null"], "items": {"type": "number"}}
        }),
    )
}

/// `agile.CameraFrameMeta`: the colour frames' metadata (the image itself is on the
/// `foxglove.CompressedImage` channel).
pub fn camera_meta() -> ChannelSchema {
    ours(
        "agile.CameraFrameMeta",
        "Colour frame metadata: size, encoding, intrinsics [fx, fy, cx, cy]",
        json!({
            "width": {"type": "integer"},
            "height": {"type": "integer"},
            "encoding": {"type": "string"},
            "intrinsics": {"type": "array", "items": {"type": "number"}}
        }),
    )
}
