//! Model hot-swap: a pushed model is checked — size, station signature, declared interface,
//! sha256, the push's grant (this robot, not expired, never seen), ONNX Runtime load with the graph's interface, a self-test inference with finite
//! outputs — before it goes in between two perception frames. Any failed check leaves the
//! running model untouched and names itself; the replaced model is kept for one rollback.
//!
//! A push whose signed grant asks for a shadow goes through the same checks, then runs beside
//! the live model without acting until `[deploy.shadow]`'s rule promotes or rolls it back
//! ([`shadow`]).
//!
//! All of it runs on the caller's thread (the Zenoh handler's blocking pool) or the shadow's
//! own, never on the control or perception threads: they only see [`slot::ModelSlot::apply`]
//! and, while a shadow runs, [`shadow::ShadowFeed::offer`].

pub mod shadow;
pub mod slot;
pub mod swap;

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
use shadow::{Candidate, Running, ShadowSetup};
use slot::{Loaded, ModelSlot};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use swap::Swapper;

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
    /// A shadow was asked of a robot that cannot run one, or its thread did not start.
    Shadow,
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
            Check::Shadow => "shadow",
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

pub(crate) fn refuse(check: Check, detail: impl Into<String>) -> DeployError {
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

/// What a deployment did.
#[derive(Debug, Clone, PartialEq)]
pub enum Deployed {
    /// The model now runs.
    Live(Swapped),
    /// The model runs in shadow beside `live`, not acting.
    Shadow {
        /// The candidate's version.
        version: String,
        /// The live model's version.
        live: String,
    },
}

impl Deployed {
    /// The swap, for a live deployment.
    pub fn live(self) -> Option<Swapped> {
        match self {
            Deployed::Live(s) => Some(s),
            Deployed::Shadow { .. } => None,
        }
    }
}

/// Checks pushed models and hands them to the perception stream, or to a shadow.
pub struct Deployer {
    swapper: Arc<Swapper>,
    robot: RobotId,
    trusted: Vec<PublicKey>,
    /// Nonces of the grants accepted, with their expiry (ns since the epoch): a push is
    /// accepted once; entries go when their grant could no longer be accepted anyway.
    seen: Mutex<HashMap<String, u64>>,
    max_bytes: usize,
    settings: SessionSettings,
    events: Arc<DropOldest<(u64, TaskEvent)>>,
    /// What a shadow needs; `None`: shadow pushes are refused.
    shadow_setup: Option<ShadowSetup>,
    /// The shadow running, if any.
    shadow: Mutex<Option<Running>>,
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
            swapper: Arc::new(Swapper::new(
                slot,
                Duration::from_millis(cfg.swap_timeout_ms),
                events.clone(),
            )),
            robot,
            trusted,
            seen: Mutex::new(HashMap::new()),
            max_bytes: (cfg.max_model_mib * 1024.0 * 1024.0) as usize,
            settings,
            events,
            shadow_setup: None,
            shadow: Mutex::new(None),
        }
    }

    /// The same deployer running shadow pushes with `setup` (without it they are refused).
    pub fn with_shadow(mut self, setup: ShadowSetup) -> Self {
        self.shadow_setup = Some(setup);
        self
    }

    /// The version running now.
    pub fn running(&self) -> String {
        self.swapper.running().to_string()
    }

    /// The candidate running in shadow now, if any.
    pub fn shadowing(&self) -> Option<String> {
        let s = self.shadow.lock().unwrap_or_else(|p| p.into_inner());
        s.as_ref()
            .filter(|r| !r.finished())
            .map(|r| r.version.clone())
    }

    /// Checks `onnx` against the signed `push` and swaps it in, or (the grant asking for it)
    /// starts it in shadow.
    pub fn deploy(&self, onnx: &[u8], push: &ModelPushManifest) -> Result<Deployed, DeployError> {
        let t0 = Instant::now();
        let (manifest, shadow) = self.check(onnx, push)?;
        if *self.swapper.running() == manifest.version {
            return Err(refuse(
                Check::Version,
                format!(
                    "{} already runs; give the new model a new version",
                    manifest.version
                ),
            ));
        }
        let settings = if shadow {
            // The shadow's session keeps to one thread: it takes what CPU the live stream
            // leaves (promotion loads the model again with the stream's own settings).
            SessionSettings {
                threads: 1,
                ..self.settings.clone()
            }
        } else {
            self.settings.clone()
        };
        let mut model = AnchorModel::from_bytes(onnx, settings).map_err(|e| match e {
            ModelError::Interface(d) => refuse(Check::Shape, format!("the graph: {d}")),
            other => refuse(Check::Load, other.to_string()),
        })?;
        model
            .self_test()
            .map_err(|e| refuse(Check::SelfTest, e.to_string()))?;
        let loaded = Loaded {
            version: Arc::new(manifest.version),
            model,
        };
        if shadow {
            return self.start_shadow(onnx, loaded);
        }
        // The shadow was judged against the model this replaces.
        self.end_shadow(&format!("{} was deployed live", loaded.version));
        self.swapper
            .swap_in(loaded, t0, false)
            .map(Deployed::Live)
            .map_err(|(e, _)| e)
    }

    /// Swaps the model the last deployment replaced back in (the current one is kept in turn).
    pub fn rollback(&self) -> Result<Swapped, DeployError> {
        self.end_shadow("the live model was rolled back");
        self.swapper.rollback()
    }

    /// Drops the running shadow, if any, for `why` (nothing happens to the live model).
    pub fn end_shadow(&self, why: &str) {
        let running = self.shadow.lock().unwrap_or_else(|p| p.into_inner()).take();
        if let Some(r) = running {
            r.end(why);
        }
    }

    fn start_shadow(&self, onnx: &[u8], loaded: Loaded) -> Result<Deployed, DeployError> {
        let Some(setup) = &self.shadow_setup else {
            return Err(refuse(
                Check::Shadow,
                "this robot runs no shadows (its deployer was made without a shadow setup)",
            ));
        };
        let version = loaded.version.to_string();
        let mut slot = self.shadow.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(r) = slot.take() {
            r.end(&format!("replaced by {version}"));
        }
        let live = self.swapper.running();
        let candidate = Candidate {
            onnx: onnx.to_vec(),
            loaded,
            settings: self.settings.clone(),
        };
        let events = self.events.clone();
        let running = shadow::start(
            setup,
            candidate,
            live.clone(),
            self.swapper.clone(),
            events.clone(),
        )
        .map_err(|e| refuse(Check::Shadow, format!("starting its thread: {e}")))?;
        *slot = Some(running);
        let r = &setup.rule;
        tracing::info!(
            "model {version} runs in shadow beside {live}: promoted after {} confident frames if \
             the faces agree on {:.0} % and the anchors within {:.1} px (median)",
            r.frames,
            r.min_face_agreement * 100.0,
            r.max_anchor_median_px
        );
        events.push((
            monotonic_ns(),
            TaskEvent::Shadow {
                version: version.clone(),
                live_version: live.to_string(),
                status: agile_shared::wire::ShadowStatus::Started,
                detail: format!(
                    "{} confident frames{} to judge: face agreement ≥ {:.0} %, anchor median ≤ {:.1} px",
                    r.frames,
                    if r.tasks > 0 {
                        format!(" and {} tasks", r.tasks)
                    } else {
                        String::new()
                    },
                    r.min_face_agreement * 100.0,
                    r.max_anchor_median_px
                ),
            },
        ));
        Ok(Deployed::Shadow {
            version,
            live: live.to_string(),
        })
    }

    /// Every check that needs no session: size, signature, declared interface, sha256, grant;
    /// returns the manifest and whether the grant asks for a shadow.
    fn check(
        &self,
        onnx: &[u8],
        push: &ModelPushManifest,
    ) -> Result<(ModelManifest, bool), DeployError> {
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
        let shadow = self.check_grant(push, &manifest, epoch_ns())?;
        Ok((manifest, shadow))
    }

    /// The push's grant: signed by the key that signed the manifest, for this robot and this
    /// model, not expired (nor expiring implausibly far ahead), its nonce not seen before.
    /// `now_ns` is the Unix-epoch clock. Returns whether it asks for a shadow.
    fn check_grant(
        &self,
        push: &ModelPushManifest,
        manifest: &ModelManifest,
        now_ns: u64,
    ) -> Result<bool, DeployError> {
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
        Ok(g.shadow)
    }
}

impl Drop for Deployer {
    fn drop(&mut self) {
        self.end_shadow("the edge is stopping");
    }
}
