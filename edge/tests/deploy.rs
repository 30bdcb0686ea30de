//! Model hot-swap on the edge, each check on its own: a signed, well-formed model goes in
//! between perception frames and the replaced one comes back for rollback; a model that fails
//! a check (size, signature, trusted key, manifest, interface, sha256, grant, ONNX load,
//! version) is refused with that check's name and the running model keeps running; a push is
//! accepted once, for its robot and model, before it expires.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_edge::agent::TaskEvent;
use agile_edge::deploy::slot::ModelSlot;
use agile_edge::deploy::{Check, Deployer};
use agile_edge::perception::{AnchorModel, Perception, SessionSettings};
use agile_edge::servo::DropOldest;
use agile_shared::config::DeployConfig;
use agile_shared::keyexpr::RobotId;
use agile_shared::manifest::ModelManifest;
use agile_shared::signing::{sha256_hex, to_hex, PublicKey, PushGrant};
use agile_shared::wire::{Header, ModelPushManifest, WireMessage};
use ring::rand::SystemRandom;
use ring::signature::{Ed25519KeyPair, KeyPair};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

fn base() -> (Vec<u8>, ModelManifest) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models");
    let onnx = std::fs::read(dir.join("anchor-base.onnx")).unwrap();
    let m = serde_json::from_slice(&std::fs::read(dir.join("anchor-base.json")).unwrap()).unwrap();
    (onnx, m)
}

fn keypair() -> Ed25519KeyPair {
    let doc = Ed25519KeyPair::generate_pkcs8(&SystemRandom::new()).unwrap();
    Ed25519KeyPair::from_pkcs8(doc.as_ref()).unwrap()
}

fn public(k: &Ed25519KeyPair) -> PublicKey {
    PublicKey::from_hex(&to_hex(k.public_key().as_ref())).unwrap()
}

/// The robot the deployers here serve.
const ROBOT: &str = "cell-test";

fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

/// A push of `m` signed by `k`, with a fresh grant for [`ROBOT`] that `edit` may change
/// (re-signed by `grant_key` after it).
fn push_granted(
    m: &ModelManifest,
    k: &Ed25519KeyPair,
    grant_key: &Ed25519KeyPair,
    edit: impl FnOnce(&mut PushGrant),
) -> ModelPushManifest {
    let json = serde_json::to_string_pretty(m).unwrap();
    let mut nonce = [0u8; 16];
    ring::rand::SecureRandom::fill(&SystemRandom::new(), &mut nonce).unwrap();
    let mut grant = PushGrant {
        robot_id: ROBOT.into(),
        version: m.version.clone(),
        sha256: m.sha256.clone(),
        expires_ns: now_ns() + 60_000_000_000,
        nonce_hex: to_hex(&nonce),
        shadow: false,
    };
    edit(&mut grant);
    let grant_json = serde_json::to_string(&grant).unwrap();
    ModelPushManifest {
        header: Header {
            schema: ModelPushManifest::SCHEMA,
            stamp_ns: 1,
            seq: 0,
        },
        signature_hex: to_hex(k.sign(json.as_bytes()).as_ref()),
        public_key_hex: to_hex(k.public_key().as_ref()),
        manifest_json: json,
        grant_signature_hex: to_hex(grant_key.sign(grant_json.as_bytes()).as_ref()),
        grant_json,
    }
}

fn push(m: &ModelManifest, k: &Ed25519KeyPair) -> ModelPushManifest {
    push_granted(m, k, k, |_| {})
}

/// A perception stream stand-in: applies swaps between "frames" on its own thread, with the
/// real model loaded.
struct Stream {
    slot: Arc<ModelSlot>,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Stream {
    fn start(version: &str, onnx: &[u8]) -> Self {
        let model = AnchorModel::from_bytes(onnx, SessionSettings::default()).unwrap();
        let mut perception = Perception::new(model, agile_sim::scene::cell_camera(), 0.15);
        let slot = Arc::new(ModelSlot::new(version));
        let stop = Arc::new(AtomicBool::new(false));
        let (s, st) = (slot.clone(), stop.clone());
        let thread = std::thread::spawn(move || {
            while !st.load(Ordering::Relaxed) {
                s.apply(&mut perception);
                std::thread::sleep(Duration::from_millis(5));
            }
        });
        Self {
            slot,
            stop,
            thread: Some(thread),
        }
    }
}

impl Drop for Stream {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            t.join().unwrap();
        }
    }
}

fn deployer(
    slot: &Arc<ModelSlot>,
    trusted: Vec<PublicKey>,
) -> (Deployer, Arc<DropOldest<(u64, TaskEvent)>>) {
    let events = Arc::new(DropOldest::new(16));
    let cfg = DeployConfig {
        swap_timeout_ms: 2000,
        ..DeployConfig::default()
    };
    (
        Deployer::new(
            &cfg,
            RobotId::new(ROBOT).unwrap(),
            trusted,
            SessionSettings::default(),
            slot.clone(),
            events.clone(),
        ),
        events,
    )
}

fn next_version(m: &ModelManifest, v: &str) -> ModelManifest {
    let mut n = m.clone();
    n.parent_version = Some(m.version.clone());
    n.version = v.into();
    n
}

#[test]
fn a_signed_model_is_swapped_in_between_frames_and_rolled_back() {
    let (onnx, m) = base();
    let stream = Stream::start(&m.version, &onnx);
    let key = keypair();
    let (d, events) = deployer(&stream.slot, vec![public(&key)]);
    let next = next_version(&m, "anchor-base-next");

    let s = d.deploy(&onnx, &push(&next, &key)).unwrap().live().unwrap();
    assert_eq!(s.version, "anchor-base-next");
    assert_eq!(s.previous, m.version);
    assert_eq!(*stream.slot.running(), "anchor-base-next");
    let (_, e) = events.pop().expect("a ModelSwapped event");
    assert_eq!(
        e,
        TaskEvent::ModelSwapped {
            version: "anchor-base-next".into(),
            previous: m.version.clone()
        }
    );

    let r = d.rollback().unwrap();
    assert_eq!(
        (r.version.as_str(), r.previous.as_str()),
        (m.version.as_str(), "anchor-base-next")
    );
    assert_eq!(*stream.slot.running(), m.version);
    // The rolled-back-from model is kept in turn: rolling back again returns to it.
    assert_eq!(d.rollback().unwrap().version, "anchor-base-next");
}

#[test]
fn each_failed_check_is_named_and_the_running_model_stays() {
    let (onnx, m) = base();
    let stream = Stream::start(&m.version, &onnx);
    let key = keypair();
    let stranger = keypair();
    let (d, _) = deployer(&stream.slot, vec![public(&key)]);
    let next = next_version(&m, "anchor-base-next");
    let good = push(&next, &key);

    let refused = |onnx: &[u8], p: &ModelPushManifest| d.deploy(onnx, p).unwrap_err().check;

    assert_eq!(refused(&[], &good), Check::Size);
    // Signed by a key this robot does not trust.
    assert_eq!(refused(&onnx, &push(&next, &stranger)), Check::Signature);
    // A trusted key, but the manifest was edited after signing.
    let mut tampered = good.clone();
    tampered.manifest_json = tampered
        .manifest_json
        .replace("anchor-base-next", "anchor-base-other");
    assert_eq!(refused(&onnx, &tampered), Check::Signature);
    // A signature that is not hex.
    let mut garbled = good.clone();
    garbled.signature_hex = "zz".repeat(64);
    assert_eq!(refused(&onnx, &garbled), Check::Signature);
    // Signed, but not a manifest.
    let mut not_manifest = good.clone();
    not_manifest.manifest_json = "{\"version\": 3}".into();
    not_manifest.signature_hex = to_hex(key.sign(not_manifest.manifest_json.as_bytes()).as_ref());
    assert_eq!(refused(&onnx, &not_manifest), Check::Manifest);
    // A manifest declaring another output shape.
    let mut wrong_shape = next.clone();
    wrong_shape.outputs[0].shape = vec![-1, 4, 30, 40];
    assert_eq!(refused(&onnx, &push(&wrong_shape, &key)), Check::Shape);
    // Bytes other than the ones the manifest names.
    let mut other = onnx.clone();
    other[onnx.len() / 2] ^= 0xff;
    assert_eq!(refused(&other, &good), Check::Sha256);
    // Truncated bytes whose manifest names them: ONNX Runtime refuses to load them.
    let cut = &onnx[..onnx.len() / 2];
    let mut corrupt = next.clone();
    corrupt.sha256 = sha256_hex(cut);
    assert_eq!(refused(cut, &push(&corrupt, &key)), Check::Load);
    // The version already running.
    assert_eq!(refused(&onnx, &push(&m, &key)), Check::Version);
    // Nothing to roll back to yet.
    assert_eq!(d.rollback().unwrap_err().check, Check::NoPrevious);

    assert_eq!(
        *stream.slot.running(),
        m.version,
        "the base model still runs"
    );
}

#[test]
fn a_push_is_accepted_once_for_its_robot_its_model_and_before_it_expires() {
    let (onnx, m) = base();
    let stream = Stream::start(&m.version, &onnx);
    let key = keypair();
    let stranger = keypair();
    let (d, _) = deployer(&stream.slot, vec![public(&key)]);
    let next = next_version(&m, "anchor-base-next");
    let refused = |p: &ModelPushManifest| {
        let e = d.deploy(&onnx, p).unwrap_err();
        assert_eq!(e.check, Check::Grant, "{e}");
        e.detail
    };

    let why = refused(&push_granted(&next, &key, &key, |g| {
        g.robot_id = "cell-9".into()
    }));
    assert!(why.contains("for robot cell-9, this is cell-test"), "{why}");
    let why = refused(&push_granted(&next, &key, &key, |g| {
        g.version = "x-9".into()
    }));
    assert!(why.contains("the grant is for x-9"), "{why}");
    let why = refused(&push_granted(&next, &key, &key, |g| {
        g.expires_ns = now_ns() - 5_000_000_000
    }));
    assert!(why.contains("expired"), "{why}");
    let why = refused(&push_granted(&next, &key, &key, |g| {
        g.expires_ns = now_ns() + 3_600_000_000_000
    }));
    assert!(why.contains("more than 600 s ahead"), "{why}");
    // The manifest by the trusted key, the grant by another: it must be the same key.
    let why = refused(&push_granted(&next, &key, &stranger, |_| {}));
    assert!(why.contains("does not match"), "{why}");
    let why = refused(&push_granted(&next, &key, &key, |g| {
        g.nonce_hex = "00".into()
    }));
    assert!(why.contains("nonce"), "{why}");
    // An edited grant no longer matches its signature.
    let mut edited = push(&next, &key);
    edited.grant_json = edited.grant_json.replace(ROBOT, "cell-10");
    let why = refused(&edited);
    assert!(why.contains("does not match"), "{why}");

    // None of those went in; the good push does, once.
    assert_eq!(*stream.slot.running(), m.version);
    let good = push(&next, &key);
    d.deploy(&onnx, &good).unwrap();
    d.rollback().unwrap();
    let why = refused(&good);
    assert!(why.contains("replayed"), "{why}");
    assert_eq!(*stream.slot.running(), m.version);
}

#[test]
fn with_no_trusted_key_every_deployment_is_refused() {
    let (onnx, m) = base();
    let stream = Stream::start(&m.version, &onnx);
    let key = keypair();
    let (d, _) = deployer(&stream.slot, Vec::new());
    let e = d
        .deploy(&onnx, &push(&next_version(&m, "x-2"), &key))
        .unwrap_err();
    assert_eq!(e.check, Check::Signature);
    assert!(e.detail.contains("trusted_station_keys"), "{}", e.detail);
}

#[test]
fn a_shadow_push_to_a_deployer_without_a_shadow_setup_is_refused_and_nothing_changes() {
    let (onnx, m) = base();
    let stream = Stream::start(&m.version, &onnx);
    let key = keypair();
    let (d, events) = deployer(&stream.slot, vec![public(&key)]);
    let p = push_granted(&next_version(&m, "x-2"), &key, &key, |g| g.shadow = true);
    let e = d.deploy(&onnx, &p).unwrap_err();
    assert_eq!(e.check, Check::Shadow);
    assert_eq!(*stream.slot.running(), m.version);
    assert!(events.pop().is_none());
    assert_eq!(d.shadowing(), None);
}

#[test]
fn a_stream_that_takes_no_model_times_out_and_keeps_the_old_one() {
    let (onnx, m) = base();
    // A slot nobody applies: the perception stream is not running.
    let slot = Arc::new(ModelSlot::new(m.version.clone()));
    let key = keypair();
    let events = Arc::new(DropOldest::new(4));
    let cfg = DeployConfig {
        swap_timeout_ms: 100,
        ..DeployConfig::default()
    };
    let d = Deployer::new(
        &cfg,
        RobotId::new(ROBOT).unwrap(),
        vec![public(&key)],
        SessionSettings::default(),
        slot.clone(),
        events,
    );
    let e = d
        .deploy(&onnx, &push(&next_version(&m, "x-2"), &key))
        .unwrap_err();
    assert_eq!(e.check, Check::Swap);
    assert_eq!(*slot.running(), m.version);
    // The offer was withdrawn: a later stream does not pick up the refused model.
    let model = AnchorModel::from_bytes(&onnx, SessionSettings::default()).unwrap();
    let mut p = Perception::new(model, agile_sim::scene::cell_camera(), 0.15);
    assert!(!slot.apply(&mut p));
}

/// A deployer, the events it reports on, and (with a shadow setup) the shadow's feed.
type ShadowDeployer = (
    Deployer,
    Arc<DropOldest<(u64, TaskEvent)>>,
    Arc<agile_edge::deploy::shadow::ShadowFeed>,
);

/// A deployer running shadows with `rule`, its feed and task gauge.
fn shadow_deployer(
    slot: &Arc<ModelSlot>,
    trusted: Vec<PublicKey>,
    rule: agile_shared::config::ShadowConfig,
) -> ShadowDeployer {
    let (d, events) = deployer(slot, trusted);
    let feed = Arc::new(agile_edge::deploy::shadow::ShadowFeed::default());
    let d = d.with_shadow(agile_edge::deploy::shadow::ShadowSetup {
        camera: agile_sim::scene::cell_camera(),
        perception: agile_shared::config::PerceptionConfig::default(),
        rule,
        feed: feed.clone(),
        tasks: Arc::new(agile_edge::agent::realtime::TaskGauge::default()),
    });
    (d, events, feed)
}

/// The events until one ends `version`'s shadow (at most `secs`).
fn shadow_end(events: &DropOldest<(u64, TaskEvent)>, version: &str, secs: f64) -> Vec<TaskEvent> {
    let end = std::time::Instant::now() + Duration::from_secs_f64(secs);
    let mut seen = Vec::new();
    while std::time::Instant::now() < end {
        while let Some((_, e)) = events.pop() {
            let done = matches!(&e, TaskEvent::Shadow { version: v, status, .. }
                if v == version && *status != agile_shared::wire::ShadowStatus::Started);
            seen.push(e);
            if done {
                return seen;
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    panic!("no verdict on {version} in {secs} s: {seen:?}");
}

#[test]
fn a_shadow_nobody_records_is_dropped_again_and_again_and_the_live_model_stays() {
    let (onnx, m) = base();
    let stream = Stream::start(&m.version, &onnx);
    let key = keypair();
    let rule = agile_shared::config::ShadowConfig {
        station_grace_s: 0.5,
        ..Default::default()
    };
    let (d, events, feed) = shadow_deployer(&stream.slot, vec![public(&key)], rule);
    for v in ["x-2", "x-3"] {
        let p = push_granted(&next_version(&m, v), &key, &key, |g| g.shadow = true);
        let r = d.deploy(&onnx, &p).unwrap();
        assert_eq!(
            r,
            agile_edge::deploy::Deployed::Shadow {
                version: v.into(),
                live: m.version.clone()
            }
        );
        assert!(feed.active());
        assert_eq!(d.shadowing().as_deref(), Some(v));
        let seen = shadow_end(&events, v, 5.0);
        let Some(TaskEvent::Shadow { status, detail, .. }) = seen.last() else {
            panic!("{seen:?}")
        };
        assert_eq!(
            *status,
            agile_shared::wire::ShadowStatus::Dropped,
            "{detail}"
        );
        assert!(detail.contains("no station has recorded"), "{detail}");
        assert!(!feed.active());
        assert!(!seen
            .iter()
            .any(|e| matches!(e, TaskEvent::ModelSwapped { .. })));
        assert_eq!(*stream.slot.running(), m.version);
    }
}
