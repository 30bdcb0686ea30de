//! Model hot-swap: a pushed model is checked — size, station signature, declared interface,
//! sha256, the push's grant (this robot, not expired, never seen), ONNX Runtime load with the graph's interface, a self-test inference with finite
//! outputs — before it goes in between two perception frames. Any failed check leaves the
//! running model untouched and names itself; the replaced model is kept for one rollback.
//!
//! All of it runs on the caller's thread (the Zenoh handler's blocking pool), never on the
//! control or perception threads: they only see [`slot::ModelSlot::apply`].

pub mod slot;

use crate::agent::TaskEvent;
use crate::perception::{AnchorModel, ModelError, SessionSettings};
use crate::servo::timing::{epoch_ns, monotonic_ns};
use crate::servo::DropOldest;
use agile_shared::config::DeployConfig;
use agile_shared::keyexpr::RobotId;
use agile_shared::manifest::ModelManifest;
use agile_shared::signing::{self, PublicKey};
use agile_shared::wire::ModelPushManifest;
use agile_vision::CheckAnchorContract;
use slot::{Loaded, ModelSlot};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The furthest ahead a grant may expire (ns): a station grants a push for about a minute, so
/// a much later expiry is a wrong clock or a grant minted to be replayed.
pub const MAX_GRANT_NS: u64 = 600_000_000_000;

/// The check a deployment failed (its wire name is [`Check::name`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Check {
    /// Payload empty or over `deploy.max_model_mib`.
    Size,
    /// Signature missing, invalid, or by a key this robot does not trust.
    Signature,
    /// The push's grant is for another robot or model, expired, or already used.
    Grant,
    /// The signed manifest does not parse or is missing.
    Manifest,
    /// The manifest or the graph does not declare the anchor interface.
    Shape,
    /// The payload's sha256 is not the manifest's.
    Sha256,
    /// ONNX Runtime refused the bytes.
    Load,
    /// The self-test inference failed or produced NaN/infinity.
    SelfTest,
    /// The version already runs.
    Version,
    /// The perception stream did not take the model in time.
    Swap,
    /// Rollback asked with no previous model kept.
    NoPrevious,
}

impl Check {
    /// Name in replies (`ModelReply::failed_check`).
    pub fn name(self) -> &'static str {
        match self {
            Check::Size => "size",
            Check::Signature => "signature",
            Check::Grant => "grant",
            Check::Manifest => "manifest",
            Check::Shape => "shape",
            Check::Sha256 => "sha256",
            Check::Load => "load",
            Check::SelfTest => "self_test",
            Check::Version => "version",
            Check::Swap => "swap",
            Check::NoPrevious => "no_previous",
        }
    }
}

/// A refused deployment or rollback; the running model is unchanged.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{} check failed: {detail}", check.name())]
pub struct DeployError {
    /// Which check.
    pub check: Check,
    /// What a person needs to act on it.
    pub detail: String,
}

fn refuse(check: Check, detail: impl Into<String>) -> DeployError {
    DeployError {
        check,
        detail: detail.into(),
    }
}

/// A completed swap.
#[derive(Debug, Clone, PartialEq)]
pub struct Swapped {
    /// Version now running.
    pub version: String,
    /// Version it replaced (kept for rollback).
    pub previous: String,
    /// From the push arriving to the stream running the new model (ms).
    pub took_ms: f64,
}

/// Checks pushed models and hands them to the perception stream.
pub struct Deployer {
    slot: Arc<ModelSlot>,
    robot: RobotId,
    trusted: Vec<PublicKey>,
    /// Nonces of the grants accepted, with their expiry (ns since the epoch): a push is
    /// accepted once; entries go when their grant could no longer be accepted anyway.
    seen: Mutex<HashMap<String, u64>>,
    max_bytes: usize,
    settings: SessionSettings,
    swap_timeout: Duration,
    /// The model the last swap replaced; the lock also serialises deployments.
    previous: Mutex<Option<Loaded>>,
    events: Arc<DropOldest<(u64, TaskEvent)>>,
}

impl Deployer {
    /// A deployer for robot `robot`'s stream behind `slot`, trusting `cfg`'s keys (already
    /// validated by the config), loading sessions with `settings`; swaps are reported on
    /// `events`.
    pub fn new(
        cfg: &DeployConfig,
        robot: RobotId,
        trusted: Vec<PublicKey>,
        settings: SessionSettings,
        slot: Arc<ModelSlot>,
        events: Arc<DropOldest<(u64, TaskEvent)>>,
    ) -> Self {
        Self {
            slot,
            robot,
            trusted,
            seen: Mutex::new(HashMap::new()),
            max_bytes: (cfg.max_model_mib * 1024.0 * 1024.0) as usize,
            settings,
            swap_timeout: Duration::from_millis(cfg.swap_timeout_ms),
            previous: Mutex::new(None),
            events,
        }
    }

    /// The version running now.
    pub fn running(&self) -> String {
        self.slot.running().to_string()
    }

    /// Checks `onnx` against the signed `push` and swaps it in.
    pub fn deploy(&self, onnx: &[u8], push: &ModelPushManifest) -> Result<Swapped, DeployError> {
        let t0 = Instant::now();
        let manifest = self.check(onnx, push)?;
        let mut previous = self.previous.lock().unwrap_or_else(|p| p.into_inner());
        if *self.slot.running() == manifest.version {
            return Err(refuse(
                Check::Version,
                format!(
                    "{} already runs; give the new model a new version",
                    manifest.version
                ),
            ));
        }
        let mut model =
            AnchorModel::from_bytes(onnx, self.settings.clone()).map_err(|e| match e {
                ModelError::Interface(d) => refuse(Check::Shape, format!("the graph: {d}")),
                other => refuse(Check::Load, other.to_string()),
            })?;
        model
            .self_test()
            .map_err(|e| refuse(Check::SelfTest, e.to_string()))?;
        let replaced = self
            .swap(Loaded {
                version: Arc::new(manifest.version),
                model,
            })
            .map_err(|(e, _)| e)?;
        Ok(self.swapped(&mut previous, replaced, t0))
    }

    /// Swaps the model the last deployment replaced back in (the current one is kept in turn).
    pub fn rollback(&self) -> Result<Swapped, DeployError> {
        let t0 = Instant::now();
        let mut previous = self.previous.lock().unwrap_or_else(|p| p.into_inner());
        let Some(back) = previous.take() else {
            return Err(refuse(
                Check::NoPrevious,
                format!(
                    "no previous model is kept: {} has run since start",
                    self.slot.running()
                ),
            ));
        };
        match self.swap(back) {
            Ok(replaced) => Ok(self.swapped(&mut previous, replaced, t0)),
            Err((e, back)) => {
                *previous = Some(back);
                Err(e)
            }
        }
    }

    /// Every check that needs no session: size, signature, declared interface, sha256, grant.
    fn check(&self, onnx: &[u8], push: &ModelPushManifest) -> Result<ModelManifest, DeployError> {
        if onnx.is_empty() {
            return Err(refuse(Check::Size, "the payload (the .onnx file) is empty"));
        }
        if onnx.len() > self.max_bytes {
            return Err(refuse(
                Check::Size,
                format!(
                    "{} bytes is over deploy.max_model_mib ({} bytes)",
                    onnx.len(),
                    self.max_bytes
                ),
            ));
        }
        let manifest = signing::verify_manifest(
            &push.manifest_json,
            &push.signature_hex,
            &push.public_key_hex,
            &self.trusted,
        )
        .map_err(|e| match e {
            signing::SignatureError::Manifest(d) => refuse(Check::Manifest, d),
            other => refuse(Check::Signature, other.to_string()),
        })?;
        manifest
            .check_anchor_contract()
            .map_err(|d| refuse(Check::Shape, format!("the manifest: {d}")))?;
        let sha = signing::sha256_hex(onnx);
        if sha != manifest.sha256.to_ascii_lowercase() {
            return Err(refuse(
                Check::Sha256,
                format!(
                    "the payload hashes to {sha}, the signed manifest says {}",
                    manifest.sha256
                ),
            ));
        }
        // Last: a push refused for another reason does not use up its grant.
        self.check_grant(push, &manifest, epoch_ns())?;
        Ok(manifest)
    }

    /// The push's grant: signed by the key that signed the manifest, for this robot and this
    /// model, not expired (nor expiring implausibly far ahead), its nonce not seen before.
    /// `now_ns` is the Unix-epoch clock.
    fn check_grant(
        &self,
        push: &ModelPushManifest,
        manifest: &ModelManifest,
        now_ns: u64,
    ) -> Result<(), DeployError> {
        let g = signing::verify_grant(
            &push.grant_json,
            &push.grant_signature_hex,
            &push.public_key_hex,
            &self.trusted,
        )
        .map_err(|e| refuse(Check::Grant, e.to_string()))?;
        if g.robot_id != self.robot.as_str() {
            return Err(refuse(
                Check::Grant,
                format!(
                    "the push is for robot {}, this is {}",
                    g.robot_id, self.robot
                ),
            ));
        }
        if g.version != manifest.version || !g.sha256.eq_ignore_ascii_case(&manifest.sha256) {
            return Err(refuse(
                Check::Grant,
                format!(
                    "the grant is for {} ({}), the manifest is {} ({})",
                    g.version, g.sha256, manifest.version, manifest.sha256
                ),
            ));
        }
        if now_ns > g.expires_ns {
            return Err(refuse(
                Check::Grant,
                format!(
                    "the push expired {:.1} s ago (a replay, or the station's clock is behind \
                     this robot's)",
                    (now_ns - g.expires_ns) as f64 / 1e9
                ),
            ));
        }
        if g.expires_ns - now_ns > MAX_GRANT_NS {
            return Err(refuse(
                Check::Grant,
                format!(
                    "the push expires {:.0} s from now, more than {} s ahead (is the station's \
                     clock ahead of this robot's?)",
                    (g.expires_ns - now_ns) as f64 / 1e9,
                    MAX_GRANT_NS / 1_000_000_000
                ),
            ));
        }
        let mut seen = self.seen.lock().unwrap_or_else(|p| p.into_inner());
        seen.retain(|_, expires| *expires >= now_ns);
        if seen.contains_key(&g.nonce_hex) {
            return Err(refuse(
                Check::Grant,
                format!(
                    "replayed: the push with nonce {} was already received",
                    g.nonce_hex
                ),
            ));
        }
        seen.insert(g.nonce_hex, g.expires_ns);
        Ok(())
    }

    /// Offers `m` and waits for the stream to take it; returns the model it replaced, or the
    /// error with `m` back when the stream did not take it.
    fn swap(&self, m: Loaded) -> Result<Loaded, (DeployError, Loaded)> {
        if let Err(m) = self.slot.offer(m) {
            // Deployments are serialised, so only a crashed earlier one leaves a model waiting.
            return Err((refuse(Check::Swap, "another model is waiting to go in"), m));
        }
        let deadline = Instant::now() + self.swap_timeout;
        loop {
            if let Some(old) = self.slot.take_replaced() {
                return Ok(old);
            }
            if Instant::now() >= deadline {
                if let Some(m) = self.slot.withdraw() {
                    let ms = self.swap_timeout.as_millis();
                    return Err((
                        refuse(
                            Check::Swap,
                            format!("the perception stream did not take the model within {ms} ms (is it running?)"),
                        ),
                        m,
                    ));
                }
                // Taken just now: the replaced model is on its way.
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    fn swapped(&self, previous: &mut Option<Loaded>, replaced: Loaded, t0: Instant) -> Swapped {
        let s = Swapped {
            version: self.running(),
            previous: replaced.version.to_string(),
            took_ms: t0.elapsed().as_secs_f64() * 1e3,
        };
        tracing::info!(
            "model {} now runs (was {}, kept for rollback; {:.0} ms)",
            s.version,
            s.previous,
            s.took_ms
        );
        self.events.push((
            monotonic_ns(),
            TaskEvent::ModelSwapped {
                version: s.version.clone(),
                previous: s.previous.clone(),
            },
        ));
        // The model replaced before is dropped here, on this thread.
        *previous = Some(replaced);
        s
    }
}
