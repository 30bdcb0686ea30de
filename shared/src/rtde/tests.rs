//! Byte vectors written out from UR's RTDE guide (header: uint16 size including the header,
//! uint8 type; all fields big-endian), not produced by our encoder.

use super::*;

fn frame_request(r: &Request) -> Vec<u8> {
    let mut out = Vec::new();
    r.encode(&mut out).unwrap();
    out
}

fn frame_reply(r: &Reply) -> Vec<u8> {
    let mut out = Vec::new();
    r.encode(&mut out).unwrap();
    out
}

fn decode_request(bytes: &[u8]) -> Request {
    let (kind, payload, used) = split(bytes).unwrap().unwrap();
    assert_eq!(used, bytes.len());
    Request::decode(kind, payload).unwrap()
}

fn decode_reply(bytes: &[u8]) -> Reply {
    let (kind, payload, used) = split(bytes).unwrap().unwrap();
    assert_eq!(used, bytes.len());
    Reply::decode(kind, payload).unwrap()
}

#[test]
fn protocol_version_request_is_uint16_after_the_header() {
    let bytes = [0x00, 0x05, b'V', 0x00, 0x02];
    assert_eq!(frame_request(&Request::ProtocolVersion(2)), bytes);
    assert_eq!(decode_request(&bytes), Request::ProtocolVersion(2));
    let accepted = [0x00, 0x04, b'V', 0x01];
    assert_eq!(
        decode_reply(&accepted),
        Reply::ProtocolVersion { accepted: true }
    );
    assert_eq!(
        decode_reply(&[0x00, 0x04, b'V', 0x00]),
        Reply::ProtocolVersion { accepted: false }
    );
}

#[test]
fn controller_version_reply_is_four_uint32() {
    assert_eq!(
        frame_request(&Request::ControllerVersion),
        [0x00, 0x03, b'v']
    );
    // 5.11.1.108318 (108318 = 0x0001A71E).
    let bytes = [
        0x00, 0x13, b'v', 0, 0, 0, 5, 0, 0, 0, 11, 0, 0, 0, 1, 0x00, 0x01, 0xA7, 0x1E,
    ];
    let v = Reply::ControllerVersion {
        major: 5,
        minor: 11,
        bugfix: 1,
        build: 108_318,
    };
    assert_eq!(decode_reply(&bytes), v);
    assert_eq!(frame_reply(&v), bytes);
}

#[test]
fn setup_outputs_carries_the_frequency_as_a_double_then_the_names() {
    // 125.0 = 0x405F400000000000.
    let mut bytes = vec![0x00, 0x14, b'O', 0x40, 0x5F, 0x40, 0, 0, 0, 0, 0];
    bytes.extend_from_slice(b"timestamp");
    let r = Request::SetupOutputs {
        frequency_hz: 125.0,
        names: vec!["timestamp".into()],
    };
    assert_eq!(frame_request(&r), bytes);
    assert_eq!(decode_request(&bytes), r);

    let mut answer = vec![0x00, 0x0A, b'O', 0x01];
    answer.extend_from_slice(b"DOUBLE");
    assert_eq!(
        decode_reply(&answer),
        Reply::SetupOutputs {
            recipe: 1,
            types: vec!["DOUBLE".into()]
        }
    );
}

#[test]
fn setup_inputs_is_a_comma_separated_list() {
    let mut bytes = vec![0x00, 0x2F, b'I'];
    bytes.extend_from_slice(b"input_int_register_0,input_double_register_0");
    let r = Request::SetupInputs {
        names: vec![
            "input_int_register_0".into(),
            "input_double_register_0".into(),
        ],
    };
    assert_eq!(frame_request(&r), bytes);
    assert_eq!(decode_request(&bytes), r);
    // ur_rtde ends its lists with a comma; a controller reads the same fields.
    let mut trailing = b"input_int_register_0,input_double_register_0,".to_vec();
    trailing.insert(0, 0);
    trailing.insert(0, 0);
    trailing.insert(2, b'I');
    let size = trailing.len() as u16;
    trailing[..2].copy_from_slice(&size.to_be_bytes());
    assert_eq!(decode_request(&trailing), r);
    // An empty name inside the list (found by shared/tests/mutated_input.rs: it decoded, and
    // then could not be encoded) is refused by name.
    assert_eq!(
        Request::decode(b'I', b"input_int_register_0,,input_double_register_0"),
        Err(RtdeError::BadName(String::new()))
    );
}

#[test]
fn start_and_pause_have_no_payload_and_answer_one_byte() {
    assert_eq!(frame_request(&Request::Start), [0x00, 0x03, b'S']);
    assert_eq!(frame_request(&Request::Pause), [0x00, 0x03, b'P']);
    assert_eq!(
        decode_reply(&[0x00, 0x04, b'S', 0x01]),
        Reply::Start { accepted: true }
    );
    assert_eq!(
        decode_reply(&[0x00, 0x04, b'P', 0x01]),
        Reply::Pause { accepted: true }
    );
    // A Start with a payload is not a Start.
    assert!(Request::decode(b'S', &[1]).is_err());
}

#[test]
fn text_message_v2_is_message_source_level() {
    let bytes = [0x00, 0x0A, b'M', 2, b'h', b'i', 2, b'u', b'r', 3];
    let t = TextMessage {
        message: "hi".into(),
        source: "ur".into(),
        level: TextLevel::Info,
    };
    assert_eq!(decode_reply(&bytes), Reply::Text(t.clone()));
    assert_eq!(frame_reply(&Reply::Text(t)), bytes);
    // A level of 4 does not exist.
    let bad = [2, b'h', b'i', 2, b'u', b'r', 4];
    assert_eq!(Reply::decode(b'M', &bad), Err(RtdeError::BadTextLevel(4)));
    // A length running past the payload.
    assert!(Reply::decode(b'M', &[9, b'h']).is_err());
}

#[test]
fn every_type_packs_big_endian() {
    let cases: [(Value, &[u8]); 10] = [
        (Value::Bool(true), &[1]),
        (Value::Uint8(0xAB), &[0xAB]),
        (Value::Uint32(0x0102_0304), &[1, 2, 3, 4]),
        (
            Value::Uint64(0x0102_0304_0506_0708),
            &[1, 2, 3, 4, 5, 6, 7, 8],
        ),
        (Value::Int32(-2), &[0xFF, 0xFF, 0xFF, 0xFE]),
        (Value::Double(1.5), &[0x3F, 0xF8, 0, 0, 0, 0, 0, 0]),
        (
            Value::Vector3d([1.5, -2.0, 0.0]),
            &[
                0x3F, 0xF8, 0, 0, 0, 0, 0, 0, 0xC0, 0x00, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
            ],
        ),
        (
            Value::Vector6d([1.5, 0.0, 0.0, 0.0, 0.0, -2.0]),
            &[
                0x3F, 0xF8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
                0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0xC0, 0x00, 0, 0, 0, 0, 0, 0,
            ],
        ),
        (
            Value::Vector6Int32([-1, 0, 1, 2, 3, 256]),
            &[
                0xFF, 0xFF, 0xFF, 0xFF, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 3, 0, 0, 1, 0,
            ],
        ),
        (
            Value::Vector6Uint32([0xFFFF_FFFF, 0, 1, 2, 3, 256]),
            &[
                0xFF, 0xFF, 0xFF, 0xFF, 0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 3, 0, 0, 1, 0,
            ],
        ),
    ];
    for (v, bytes) in cases {
        let mut out = Vec::new();
        v.pack(&mut out);
        assert_eq!(out, bytes, "{v:?}");
        assert_eq!(v.ty().size(), bytes.len());
        assert_eq!(Value::unpack(v.ty(), bytes).unwrap(), (v, bytes.len()));
        assert_eq!(RtdeType::from_name(v.ty().name()), Some(v.ty()));
    }
}

#[test]
fn a_bool_byte_other_than_zero_or_one_is_refused() {
    assert_eq!(
        Value::unpack(RtdeType::Bool, &[2]),
        Err(RtdeError::BadBool(2))
    );
}

#[test]
fn data_package_unpacks_against_its_recipe() {
    let names = vec!["timestamp".to_string(), "robot_mode".to_string()];
    let types = vec!["DOUBLE".to_string(), "INT32".to_string()];
    let recipe = Recipe::from_answer(1, &names, &types).unwrap();
    let bytes = [
        0x00, 0x10, b'U', 0x01, 0x3F, 0xF8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 7,
    ];
    let Reply::Data {
        recipe: id,
        payload,
    } = decode_reply(&bytes)
    else {
        panic!("not a data package");
    };
    assert_eq!(id, 1);
    let mut values = Vec::new();
    recipe.unpack_into(&payload, &mut values).unwrap();
    assert_eq!(values, [Value::Double(1.5), Value::Int32(7)]);
    // One byte short.
    assert_eq!(
        recipe.unpack_into(&payload[..11], &mut values),
        Err(RtdeError::WrongLength {
            recipe: 1,
            expected: 12,
            got: 11
        })
    );
    // Packing checks the types.
    let err = recipe
        .pack(&[Value::Double(1.0), Value::Double(2.0)], &mut Vec::new())
        .unwrap_err();
    assert!(err.to_string().contains("robot_mode"), "{err}");
}

#[test]
fn not_found_and_in_use_name_the_field() {
    let names = vec!["timestamp".to_string(), "actual_qq".to_string()];
    let err = Recipe::from_answer(1, &names, &["DOUBLE".into(), NOT_FOUND.into()]).unwrap_err();
    assert_eq!(
        err,
        RtdeError::NotFound {
            field: "actual_qq".into()
        }
    );
    assert!(err.to_string().contains("actual_qq"));
    let names = vec!["input_int_register_0".to_string()];
    let err = Recipe::from_answer(0, &names, &[IN_USE.into()]).unwrap_err();
    assert!(err.to_string().contains("`input_int_register_0`"), "{err}");
    assert_eq!(
        Recipe::from_answer(0, &names, &["INT32".into()]),
        Err(RtdeError::Refused)
    );
    assert_eq!(
        Recipe::from_answer(1, &names, &[]),
        Err(RtdeError::CountMismatch {
            asked: 1,
            answered: 0
        })
    );
}

#[test]
fn split_waits_for_whole_packages_and_refuses_a_size_below_the_header() {
    assert_eq!(split(&[0x00]).unwrap(), None);
    assert_eq!(split(&[0x00, 0x05, b'V', 0x00]).unwrap(), None);
    assert_eq!(split(&[0x00, 0x02, b'V']), Err(RtdeError::BadSize(2)));
    let two = [0x00, 0x04, b'S', 0x01, 0x00, 0x04, b'P', 0x01];
    let (kind, payload, used) = split(&two).unwrap().unwrap();
    assert_eq!((kind, payload, used), (b'S', &[1u8][..], 4));
    assert_eq!(split(&two[used..]).unwrap().unwrap().0, b'P');
    assert_eq!(Reply::decode(b'Z', &[]), Err(RtdeError::UnknownType(b'Z')));
}

#[test]
fn field_catalog_knows_registers_only_in_their_ranges() {
    assert_eq!(output_type("actual_q"), Some(RtdeType::Vector6d));
    assert_eq!(output_type("joint_mode"), Some(RtdeType::Vector6Int32));
    assert_eq!(output_type("output_int_register_12"), Some(RtdeType::Int32));
    assert_eq!(
        output_type("input_double_register_47"),
        Some(RtdeType::Double)
    );
    assert_eq!(output_type("output_bit_register_64"), Some(RtdeType::Bool));
    assert_eq!(output_type("output_bit_register_63"), None);
    assert_eq!(output_type("output_double_register_48"), None);
    assert_eq!(output_type("output_int_register_01"), None);
    assert_eq!(output_type("actual_qq"), None);
    assert_eq!(input_type("input_int_register_0"), Some(RtdeType::Int32));
    assert_eq!(input_type("speed_slider_fraction"), Some(RtdeType::Double));
    // Outputs are not inputs.
    assert_eq!(input_type("output_int_register_0"), None);
    assert_eq!(input_type("actual_q"), None);
}

#[test]
fn modes_round_trip_their_codes() {
    for c in -1..=8 {
        assert_eq!(RobotMode::from_code(c).unwrap().code(), c);
    }
    for c in 1..=13 {
        assert_eq!(SafetyMode::from_code(c).unwrap().code(), c);
    }
    for c in 0..=5 {
        assert_eq!(RuntimeState::from_code(c).unwrap().code(), c);
    }
    assert_eq!(RobotMode::Running.code(), 7);
    assert_eq!(SafetyMode::ProtectiveStop.code(), 3);
    assert_eq!(RuntimeState::Playing.code(), 2);
    assert!(SafetyMode::Reduced.allows_motion());
    assert!(!SafetyMode::ProtectiveStop.allows_motion());
    assert_eq!(SafetyMode::ProtectiveStop.status_bits() & (1 << 2), 1 << 2);
}

#[test]
fn field_catalog_knows_every_field_ur_rtde_asks_an_e_series_for() {
    // ur_rtde 1.6's RTDEReceiveInterface default recipe on a 5.11 controller.
    let mut names: Vec<String> = [
        "timestamp",
        "target_q",
        "target_qd",
        "target_qdd",
        "target_current",
        "target_moment",
        "actual_q",
        "actual_qd",
        "actual_current",
        "joint_control_output",
        "actual_TCP_pose",
        "actual_TCP_speed",
        "actual_TCP_force",
        "target_TCP_pose",
        "target_TCP_speed",
        "actual_digital_input_bits",
        "joint_temperatures",
        "actual_execution_time",
        "robot_mode",
        "joint_mode",
        "safety_mode",
        "actual_tool_accelerometer",
        "speed_scaling",
        "target_speed_fraction",
        "actual_momentum",
        "actual_main_voltage",
        "actual_robot_voltage",
        "actual_robot_current",
        "actual_joint_voltage",
        "actual_digital_output_bits",
        "runtime_state",
        "standard_analog_input0",
        "standard_analog_input1",
        "standard_analog_output0",
        "standard_analog_output1",
        "robot_status_bits",
        "safety_status_bits",
        "ft_raw_wrench",
        "payload",
        "payload_cog",
        "payload_inertia",
        "output_int_register_2",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    for i in 12..=19 {
        names.push(format!("output_int_register_{i}"));
        names.push(format!("output_double_register_{i}"));
    }
    let missing: Vec<&String> = names.iter().filter(|n| output_type(n).is_none()).collect();
    assert!(missing.is_empty(), "{missing:?}");
}
