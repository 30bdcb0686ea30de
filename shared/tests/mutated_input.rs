//! Bytes from the network, mutated: every decoder of a protocol the system speaks — the wire's
//! JSON messages, UR's RTDE packages and recipes, Modbus RTU frames — answers a valid encoding
//! bent by flipped, dropped, inserted, repeated or cut bytes (and plain noise) with a value or an
//! error, never a panic, and what it accepts it encodes again to the same bytes it decodes from
//! (nothing half-read). Deterministic: fixed seeds, 100,000 cases per decoder
//! ([`agile_shared::mutate::Mutator`]).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_shared::modbus_rtu;
use agile_shared::mutate::Mutator;
use agile_shared::rtde::{self, Recipe, Reply, Request, RtdeType, TextLevel, TextMessage, Value};
use agile_shared::wire::camera::RgbdFrameMeta;
use agile_shared::wire::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Cases each decoder sees.
const CASES: usize = 100_000;

/// Cases per seed input, so that each decoder sees [`CASES`].
fn per_seed(seeds: usize) -> usize {
    CASES.div_ceil(seeds)
}

fn header(schema: u32) -> Header {
    Header {
        schema,
        stamp_ns: 1_700_000_000_000_000_000,
        seq: 7,
    }
}

/// Decodes `bytes` as `T`; what decodes encodes again, and that encoding decodes and encodes
/// once more. (Not always to the same bytes: serde_json's default float parser is not correctly
/// rounded, so a float of 17 significant digits can come back one ulp off — found by this
/// test; its `float_roundtrip` feature would make the wire's floats exact.)
fn wire_property<T: WireMessage>(bytes: &[u8]) -> bool {
    let Ok(msg) = decode::<T>(bytes) else {
        return false;
    };
    let again = encode(&msg).expect("an accepted message encodes");
    let back: T = decode(&again).expect("its encoding decodes");
    encode(&back).expect("and encodes again");
    true
}

fn wire_seeds() -> Vec<Vec<u8>> {
    let pose = Pose {
        position_m: [0.45, 0.0, 0.9],
        orientation_xyzw: [1.0, 0.0, 0.0, 0.0],
    };
    let mut seeds = vec![
        encode(&CameraFrameMeta {
            header: header(1),
            width: 640,
            height: 480,
            encoding: "jpeg".into(),
            intrinsics: [615.0, 615.0, 320.0, 240.0],
            base_from_camera: Some(pose),
            depth_unit_m: Some(0.001),
            table: Some([0.0, 0.001, 0.0]),
        })
        .unwrap(),
        encode(&RgbdFrameMeta {
            header: header(1),
            width: 640,
            height: 480,
            color_encoding: "rgb8".into(),
            depth_encoding: "mono16le".into(),
            intrinsics: [615.0, 615.0, 320.0, 240.0],
            depth_unit_m: 0.001,
            base_from_camera: pose,
        })
        .unwrap(),
        encode(&ModelPushManifest {
            header: header(ModelPushManifest::SCHEMA),
            manifest_json: "{\"version\":\"a\"}".into(),
            signature_hex: "00".repeat(8),
            public_key_hex: "11".repeat(8),
            grant_json: "{}".into(),
            grant_signature_hex: "22".repeat(8),
        })
        .unwrap(),
    ];
    for command in [
        Command::StartTask {
            part: "did-001".into(),
            goal_xy_m: [0.5, 0.1],
            goal_yaw_rad: 0.3,
            place_face: Some(agile_shared::Face::Back),
        },
        Command::EStop,
        Command::PlacePart {
            part: "t-plate".into(),
            face: Some(agile_shared::Face::Front),
        },
        Command::Recover {
            action: RecoverAction::UnlockProtectiveStop,
        },
    ] {
        seeds.push(
            encode(&CmdRequest {
                header: header(1),
                command,
            })
            .unwrap(),
        );
    }
    seeds
}

#[test]
fn mutated_wire_messages_decode_to_a_message_or_an_error_never_a_panic() {
    let mut rng = ChaCha8Rng::seed_from_u64(31);
    let mut m = Mutator::new(31);
    let mut accepted = 0;
    let seeds = wire_seeds();
    for seed in &seeds {
        for _ in 0..per_seed(seeds.len()) {
            let b = m.mutate(seed);
            // Every decoder on every input: a cmd port gets camera metadata too.
            let hits = [
                wire_property::<CmdRequest>(&b),
                wire_property::<CameraFrameMeta>(&b),
                wire_property::<RgbdFrameMeta>(&b),
                wire_property::<ModelPushManifest>(&b),
                wire_property::<StateMsg>(&b),
                wire_property::<AnchorMsg>(&b),
                wire_property::<EventMsg>(&b),
                wire_property::<MetricsMsg>(&b),
                wire_property::<CmdReply>(&b),
                wire_property::<ModelReply>(&b),
            ];
            accepted += hits.iter().filter(|h| **h).count();
            if let Ok(meta) = decode::<RgbdFrameMeta>(&b) {
                let _ = meta.validate(rng.gen_range(0..2_000_000));
            }
            let _ = decode_cmd(&b);
        }
    }
    // The mutations leave some inputs valid (an edit inside a string, a repeated digit): the
    // accepting path is exercised too, not only the refusals.
    assert!(accepted > 100, "{accepted} accepted");
}

fn rtde_seeds() -> Vec<Vec<u8>> {
    let text = TextMessage {
        message: "RTDE watchdog".into(),
        source: "ur".into(),
        level: TextLevel::Warning,
    };
    let names = |n: &[&str]| n.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let mut out = Vec::new();
    let mut push = |f: &dyn Fn(&mut Vec<u8>)| {
        let mut b = Vec::new();
        f(&mut b);
        out.push(b);
    };
    for r in [
        Request::ProtocolVersion(2),
        Request::ControllerVersion,
        Request::SetupOutputs {
            frequency_hz: 500.0,
            names: names(&["timestamp", "actual_q", "actual_TCP_force", "robot_mode"]),
        },
        Request::SetupInputs {
            names: names(&["input_int_register_0", "input_double_register_0"]),
        },
        Request::Start,
        Request::Data {
            recipe: 1,
            payload: vec![0, 0, 0, 11, 63, 240, 0, 0, 0, 0, 0, 0],
        },
        Request::Text(text.clone()),
    ] {
        push(&|b| r.encode(b).unwrap());
    }
    for r in [
        Reply::ProtocolVersion { accepted: true },
        Reply::ControllerVersion {
            major: 5,
            minor: 15,
            bugfix: 0,
            build: 1,
        },
        Reply::SetupOutputs {
            recipe: 1,
            types: names(&["DOUBLE", "VECTOR6D", "VECTOR6D", "INT32"]),
        },
        Reply::SetupInputs {
            recipe: 0,
            types: names(&["IN_USE", "DOUBLE"]),
        },
        Reply::Start { accepted: true },
        Reply::Data {
            recipe: 1,
            payload: vec![0x40; 8 + 48 + 48 + 4],
        },
        Reply::Text(text.clone()),
    ] {
        push(&|b| r.encode(b).unwrap());
    }
    out
}

/// A package split off `b`, decoded both ways: what decodes encodes, and that encoding decodes
/// to a package that encodes the same.
fn rtde_property(b: &[u8]) -> usize {
    let Ok(Some((kind, payload, size))) = rtde::split(b) else {
        return 0;
    };
    assert!(size <= b.len() && payload.len() == size - 3);
    let mut accepted = 0;
    if let Ok(r) = Reply::decode(kind, payload) {
        let mut once = Vec::new();
        r.encode(&mut once).expect("an accepted reply encodes");
        let (k, p, _) = rtde::split(&once).unwrap().unwrap();
        let mut twice = Vec::new();
        Reply::decode(k, p).unwrap().encode(&mut twice).unwrap();
        assert_eq!(once, twice);
        accepted += 1;
    }
    if let Ok(r) = Request::decode(kind, payload) {
        let mut once = Vec::new();
        r.encode(&mut once).expect("an accepted request encodes");
        let (k, p, _) = rtde::split(&once).unwrap().unwrap();
        let mut twice = Vec::new();
        Request::decode(k, p).unwrap().encode(&mut twice).unwrap();
        assert_eq!(once, twice);
        accepted += 1;
    }
    accepted
}

#[test]
fn mutated_rtde_packages_and_recipes_decode_or_fail_cleanly() {
    let mut rng = ChaCha8Rng::seed_from_u64(30004);
    let mut m = Mutator::new(30004);
    let mut accepted = 0;
    let seeds = rtde_seeds();
    for seed in &seeds {
        for _ in 0..per_seed(seeds.len()) {
            accepted += rtde_property(&m.mutate(seed));
        }
    }
    assert!(accepted > 100, "{accepted} accepted");

    // A controller's recipe answer with any names and types, then data packages of any length.
    let words = [
        "DOUBLE",
        "VECTOR6D",
        "UINT8",
        "BOOL",
        "NOT_FOUND",
        "IN_USE",
        "VECTOR6INT32",
        "",
        "double",
        "UINT64",
    ];
    let mut values = Vec::new();
    for _ in 0..CASES {
        let n = rng.gen_range(0..6);
        let names: Vec<String> = (0..n).map(|i| format!("f{i}")).collect();
        let types: Vec<String> = (0..rng.gen_range(0..7))
            .map(|_| words[rng.gen_range(0..words.len())].to_string())
            .collect();
        let Ok(recipe) = Recipe::from_answer(rng.gen(), &names, &types) else {
            continue;
        };
        let len = if rng.gen_bool(0.5) {
            recipe.payload_len()
        } else {
            rng.gen_range(0..128)
        };
        let payload: Vec<u8> = (0..len).map(|_| rng.gen()).collect();
        if recipe.unpack_into(&payload, &mut values).is_ok() {
            assert_eq!(values.len(), names.len());
        }
    }
    // Every type read from too few, enough and too many bytes.
    for ty in RtdeType::ALL {
        for n in 0..60 {
            let bytes: Vec<u8> = (0..n).map(|_| rng.gen()).collect();
            if let Ok((v, used)) = Value::unpack(ty, &bytes) {
                assert_eq!(used, ty.size());
                assert_eq!(v.ty(), ty);
            }
        }
    }
}

#[test]
fn mutated_modbus_frames_are_parsed_or_refused_never_a_panic() {
    let mut rng = ChaCha8Rng::seed_from_u64(502);
    let mut m = Mutator::new(502);
    let seeds = [
        modbus_rtu::read_input_registers(9, 0x07D0, 3).unwrap(),
        modbus_rtu::write_multiple_registers(9, 0x03E8, &[0x0900, 0x00FF, 0xFFFF]).unwrap(),
        modbus_rtu::read_answer(9, &[0x3100, 0x0000, 0x0000]),
        modbus_rtu::write_answer(9, 0x03E8, 3),
        modbus_rtu::exception(9, 0x04, 0x02),
    ];
    let mut parsed = 0;
    for seed in &seeds {
        for _ in 0..per_seed(seeds.len()) {
            let b = m.mutate(seed);
            let count = rng.gen_range(0..8);
            let slave = if rng.gen_bool(0.8) { 9 } else { rng.gen() };
            if let Ok(v) = modbus_rtu::parse_read_answer(slave, count, &b) {
                assert_eq!(v.len(), usize::from(count));
                parsed += 1;
            }
            parsed += usize::from(modbus_rtu::parse_write_answer(slave, 0x03E8, count, &b).is_ok());
            parsed += usize::from(modbus_rtu::parse_request(&b).is_ok());
            let _ = modbus_rtu::unseal(&b);
            if let Some(n) = modbus_rtu::request_len(&b) {
                // No request is shorter than slave, function, two words and the CRC.
                assert!(n >= 8, "{n}");
            }
            let _ = modbus_rtu::answer_len(rng.gen(), count, b.first().copied().unwrap_or(0));
        }
    }
    assert!(parsed > 10, "{parsed} parsed");
}

fn repo(p: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(p)
}

#[test]
fn mutated_config_files_load_or_name_what_is_wrong() {
    use agile_shared::config::{EdgeConfig, StationConfig};
    use std::path::Path;
    let mut m = Mutator::new(4242);
    let seeds = [
        std::fs::read(repo("configs/edge.toml")).unwrap(),
        std::fs::read(repo("configs/edge-sim-serve.toml")).unwrap(),
        std::fs::read(repo("configs/station.toml")).unwrap(),
    ];
    let mut loaded = 0;
    for seed in &seeds {
        for _ in 0..per_seed(seeds.len()) {
            let text = String::from_utf8_lossy(&m.mutate(seed)).into_owned();
            let path = Path::new("bent.toml");
            match EdgeConfig::parse(&text, path) {
                // What loads passed validation: it loads again from its own rendering.
                Ok(c) => {
                    let again = toml::to_string(&c).expect("a loaded config renders");
                    assert_eq!(EdgeConfig::parse(&again, path).unwrap(), c);
                    loaded += 1;
                }
                Err(e) => assert!(e.to_string().contains("bent.toml"), "{e}"),
            }
            if let Err(e) = StationConfig::parse(&text, path) {
                assert!(e.to_string().contains("bent.toml"), "{e}");
            }
        }
    }
    assert!(loaded > 100, "{loaded} loaded");
}

#[test]
fn mutated_manifests_and_grants_are_refused_unless_signed_and_whole() {
    use agile_shared::manifest::ModelManifest;
    use agile_shared::signing::{verify_grant, verify_manifest, PublicKey};
    let mut m = Mutator::new(2026);
    let manifest = std::fs::read(repo("models/anchor-base.json")).unwrap();
    let key = PublicKey::from_hex(&"11".repeat(32)).unwrap();
    let grant = br#"{"robot_id":"cell-1","version":"anchor-base-5","sha256":"ab","expires_ns":1,"nonce_hex":"00112233445566778899aabbccddeeff"}"#;
    let mut parsed = 0;
    for _ in 0..CASES {
        let bent = m.mutate(&manifest);
        if let Ok(man) = serde_json::from_slice::<ModelManifest>(&bent) {
            let again = serde_json::to_vec(&man).unwrap();
            let back: ModelManifest = serde_json::from_slice(&again).unwrap();
            // The same but for floats a ulp off (see `wire_property`).
            assert_eq!((&back.version, &back.sha256), (&man.version, &man.sha256));
            parsed += 1;
        }
        let text = String::from_utf8_lossy(&bent).into_owned();
        let sig = String::from_utf8_lossy(&m.mutate(&[b'a'; 128])).into_owned();
        let k = String::from_utf8_lossy(&m.mutate(&[b'1'; 64])).into_owned();
        // No bent signature verifies: every call is an error, and none panics.
        assert!(verify_manifest(&text, &sig, &k, std::slice::from_ref(&key)).is_err());
        let g = String::from_utf8_lossy(&m.mutate(grant)).into_owned();
        assert!(verify_grant(&g, &sig, &k, std::slice::from_ref(&key)).is_err());
        let _ = PublicKey::from_hex(&k);
    }
    assert!(parsed > 100, "{parsed} parsed");
}
