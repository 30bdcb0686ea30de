//! The model registry and the station key: entries appear whole and signed, a file edited in
//! place is caught on read, versions are unique, and a key others can read is refused.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_shared::manifest::ModelManifest;
use agile_shared::signing::{sha256_hex, verify_manifest, PublicKey};
use agile_station::registry::key::{KeyError, StationKey};
use agile_station::registry::{Registry, RegistryError};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("agile-registry-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn base() -> (Vec<u8>, ModelManifest) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models");
    let onnx = std::fs::read(dir.join("anchor-base.onnx")).unwrap();
    let m = serde_json::from_slice(&std::fs::read(dir.join("anchor-base.json")).unwrap()).unwrap();
    (onnx, m)
}

#[test]
fn an_added_model_is_signed_listed_and_verifies_for_the_edge() {
    let d = tmp("add");
    let key = StationKey::load_or_create(&d.join("keys/station.ed25519")).unwrap();
    let reg = Registry::open(&d.join("reg")).unwrap();
    let (onnx, m) = base();
    let e = reg.add(&onnx, &m, &key).unwrap();
    assert_eq!(e.manifest, m);
    assert_eq!(e.read_model().unwrap(), onnx);
    // What the edge checks: the signed bytes verify against the station's public key.
    let robot = agile_shared::keyexpr::RobotId::new("cell-1").unwrap();
    let push = e.push_manifest(&robot, &key, 1_000).unwrap();
    let got = verify_manifest(
        &push.manifest_json,
        &push.signature_hex,
        &push.public_key_hex,
        &[key.public_key()],
    )
    .unwrap();
    assert_eq!(got.sha256, sha256_hex(&onnx));
    // …and the push's grant: this robot, this model, a minute, a fresh nonce each push.
    let grant = agile_shared::signing::verify_grant(
        &push.grant_json,
        &push.grant_signature_hex,
        &push.public_key_hex,
        &[key.public_key()],
    )
    .unwrap();
    assert_eq!(
        (grant.robot_id.as_str(), grant.version.as_str()),
        ("cell-1", m.version.as_str())
    );
    assert_eq!(grant.sha256, sha256_hex(&onnx));
    assert_eq!(grant.expires_ns, 1_000 + agile_station::registry::GRANT_NS);
    let again = e.push_manifest(&robot, &key, 1_000).unwrap();
    assert_ne!(again.grant_json, push.grant_json, "a nonce is never reused");
    // A station whose key did not sign the entry cannot grant it.
    let other = StationKey::load_or_create(&d.join("keys/other.ed25519")).unwrap();
    assert!(e.push_manifest(&robot, &other, 1_000).is_err());
    // Adding the same model again is a no-op; a different model under the version is refused.
    assert_eq!(
        reg.add(&onnx, &m, &key).unwrap().signature_hex,
        e.signature_hex
    );
    let mut other = onnx.clone();
    other.push(0);
    let mut m2 = m.clone();
    m2.sha256 = sha256_hex(&other);
    assert!(matches!(
        reg.add(&other, &m2, &key),
        Err(RegistryError::Exists(_))
    ));
    let (entries, bad) = reg.list().unwrap();
    assert_eq!(entries.len(), 1);
    assert!(bad.is_empty());
    // No partial folders are left behind.
    let names: Vec<String> = std::fs::read_dir(reg.dir())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, std::slice::from_ref(&m.version));
}

#[test]
fn tampering_and_bad_input_are_refused_with_the_reason() {
    let d = tmp("tamper");
    let key = StationKey::load_or_create(&d.join("k")).unwrap();
    let reg = Registry::open(&d.join("reg")).unwrap();
    let (onnx, m) = base();
    // The manifest's sha256 must be the model's.
    let mut wrong = m.clone();
    wrong.sha256 = "00".repeat(32);
    assert!(matches!(
        reg.add(&onnx, &wrong, &key),
        Err(RegistryError::Sha256 { .. })
    ));
    // Version names become folder names.
    let mut bad_version = m.clone();
    bad_version.version = "../escape".into();
    assert!(matches!(
        reg.add(&onnx, &bad_version, &key),
        Err(RegistryError::BadVersion(_))
    ));
    // The anchor interface is required.
    let mut shape = m.clone();
    shape.version = "shape-1".into();
    shape.inputs[0].shape = vec![-1, 3, 120, 160];
    assert!(matches!(
        reg.add(&onnx, &shape, &key),
        Err(RegistryError::Manifest { .. })
    ));

    let e = reg.add(&onnx, &m, &key).unwrap();
    // The model replaced on disk: caught before a push.
    std::fs::write(e.model_path(), &onnx[..100]).unwrap();
    assert!(matches!(e.read_model(), Err(RegistryError::Sha256 { .. })));
    // The manifest edited on disk: its signature no longer verifies.
    let man = e.dir.join("manifest.json");
    let text = std::fs::read_to_string(&man).unwrap();
    let edited = text.replace(&format!("\"{}\"", m.version), "\"tampered\"");
    assert_ne!(edited, text);
    std::fs::write(&man, edited).unwrap();
    assert!(matches!(
        reg.get(&m.version),
        Err(RegistryError::Signature { .. })
    ));
    let (good, bad) = reg.list().unwrap();
    assert!(good.is_empty());
    assert_eq!(bad.len(), 1, "the broken entry is named, not hidden");
    assert!(matches!(
        reg.get("nope"),
        Err(RegistryError::Unknown { .. })
    ));
}

#[test]
fn the_key_is_created_private_reused_and_refused_when_others_can_read_it() {
    let d = tmp("key");
    let path = d.join("deep/dir/station.ed25519");
    let k1 = StationKey::load_or_create(&path).unwrap();
    let meta = std::fs::metadata(&path).unwrap();
    assert_eq!(meta.permissions().mode() & 0o777, 0o600);
    let dir_mode = std::fs::metadata(path.parent().unwrap())
        .unwrap()
        .permissions()
        .mode();
    assert_eq!(dir_mode & 0o777, 0o700);
    let k2 = StationKey::load_or_create(&path).unwrap();
    assert_eq!(k1.public_key(), k2.public_key());
    assert_eq!(
        PublicKey::from_hex(&k1.public_key().to_hex()).unwrap(),
        k1.public_key()
    );
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
    match StationKey::load_or_create(&path) {
        Err(KeyError::Permissions { mode, .. }) => assert_eq!(mode, 0o644),
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("a world-readable key was used"),
    }
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
    std::fs::write(&path, b"not a key").unwrap();
    assert!(matches!(
        StationKey::load_or_create(&path),
        Err(KeyError::Format { .. })
    ));
}
