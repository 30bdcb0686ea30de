//! Model signing: the station signs a manifest's exact JSON bytes with its ed25519 key; the edge
//! verifies them against the station keys it trusts before it parses or runs anything.
//!
//! The signature covers the manifest bytes as sent, never a re-serialisation: two JSON writers
//! need not agree on float formatting, so "canonical JSON" would be a source of false refusals.
//! The manifest names the model's sha256, so the signature binds the model file as well.

use crate::manifest::ModelManifest;
use ring::signature::{UnparsedPublicKey, ED25519};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// Length of an ed25519 public key (bytes).
pub const PUBLIC_KEY_LEN: usize = 32;
/// Length of an ed25519 signature (bytes).
pub const SIGNATURE_LEN: usize = 64;

/// Why a signed manifest is not trusted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SignatureError {
    /// A hex field is not hex or has the wrong length.
    #[error("{field} is not {len} bytes of hex")]
    BadHex {
        /// Field name.
        field: &'static str,
        /// Expected length in bytes.
        len: usize,
    },
    /// No trusted key is configured, so nothing can be deployed.
    #[error("no trusted station key is configured (deploy.trusted_station_keys is empty)")]
    NoTrustedKeys,
    /// The signing key is not one of the trusted keys.
    #[error("station key {key} is not trusted by this robot")]
    UntrustedKey {
        /// The key, hex.
        key: String,
    },
    /// The signature does not verify.
    #[error("the signature does not match the signed manifest or grant for key {key}")]
    Invalid {
        /// The key, hex.
        key: String,
    },
    /// The signed bytes are not a manifest.
    #[error("the signed manifest does not parse: {0}")]
    Manifest(String),
}

/// An ed25519 public key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct PublicKey(pub [u8; PUBLIC_KEY_LEN]);

impl PublicKey {
    /// Parses 64 hex digits.
    pub fn from_hex(s: &str) -> Result<Self, SignatureError> {
        let bytes = from_hex(s.trim()).filter(|b| b.len() == PUBLIC_KEY_LEN);
        let bytes = bytes.ok_or(SignatureError::BadHex {
            field: "public key",
            len: PUBLIC_KEY_LEN,
        })?;
        let mut k = [0u8; PUBLIC_KEY_LEN];
        k.copy_from_slice(&bytes);
        Ok(Self(k))
    }

    /// Lowercase hex.
    pub fn to_hex(&self) -> String {
        to_hex(&self.0)
    }
}

/// Verifies `signature_hex` by `key_hex` over `manifest_json`, requires the key to be in
/// `trusted`, and parses the manifest.
pub fn verify_manifest(
    manifest_json: &str,
    signature_hex: &str,
    key_hex: &str,
    trusted: &[PublicKey],
) -> Result<ModelManifest, SignatureError> {
    verify_bytes(manifest_json, signature_hex, key_hex, trusted)?;
    serde_json::from_str(manifest_json).map_err(|e| SignatureError::Manifest(e.to_string()))
}

/// One push of one model to one robot, signed by the station apart from the model's manifest:
/// the manifest says what a model is (and stays valid forever); the grant says that this
/// station sends it to this robot now, once. The robot refuses a grant for another robot, for
/// another model, past its expiry, or whose nonce it has already seen.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PushGrant {
    /// The robot the push is for.
    pub robot_id: String,
    /// The model's version (the manifest's).
    pub version: String,
    /// The model's sha256 (the manifest's), lowercase hex.
    pub sha256: String,
    /// After this the push is refused (ns since the Unix epoch).
    pub expires_ns: u64,
    /// 16 random bytes, hex: the same grant is accepted once.
    pub nonce_hex: String,
    /// Run the model in shadow beside the live one (promoted or rolled back by the robot's
    /// `[deploy.shadow]` rule), not in its place. Signed, so nobody on the way turns a shadow
    /// push into a live one.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub shadow: bool,
}

/// Length of a grant's nonce (bytes).
pub const NONCE_LEN: usize = 16;

/// Verifies `signature_hex` by `key_hex` over `grant_json`, requires the key to be in
/// `trusted`, and parses the grant (what it allows is the robot's to check).
pub fn verify_grant(
    grant_json: &str,
    signature_hex: &str,
    key_hex: &str,
    trusted: &[PublicKey],
) -> Result<PushGrant, SignatureError> {
    verify_bytes(grant_json, signature_hex, key_hex, trusted)?;
    let g: PushGrant = serde_json::from_str(grant_json)
        .map_err(|e| SignatureError::Manifest(format!("grant: {e}")))?;
    if from_hex(&g.nonce_hex).is_none_or(|n| n.len() != NONCE_LEN) {
        return Err(SignatureError::BadHex {
            field: "grant nonce",
            len: NONCE_LEN,
        });
    }
    Ok(g)
}

/// Verifies an ed25519 signature by a trusted key over `signed`'s exact bytes.
fn verify_bytes(
    signed: &str,
    signature_hex: &str,
    key_hex: &str,
    trusted: &[PublicKey],
) -> Result<(), SignatureError> {
    if trusted.is_empty() {
        return Err(SignatureError::NoTrustedKeys);
    }
    let key = PublicKey::from_hex(key_hex)?;
    if !trusted.contains(&key) {
        return Err(SignatureError::UntrustedKey { key: key.to_hex() });
    }
    let sig = from_hex(signature_hex.trim())
        .filter(|b| b.len() == SIGNATURE_LEN)
        .ok_or(SignatureError::BadHex {
            field: "signature",
            len: SIGNATURE_LEN,
        })?;
    UnparsedPublicKey::new(&ED25519, key.0)
        .verify(signed.as_bytes(), &sig)
        .map_err(|_| SignatureError::Invalid { key: key.to_hex() })
}

/// sha256 of `bytes`, lowercase hex (the manifest's `sha256`).
pub fn sha256_hex(bytes: &[u8]) -> String {
    to_hex(&Sha256::digest(bytes))
}

/// Lowercase hex of `bytes`.
pub fn to_hex(bytes: &[u8]) -> String {
    use std::fmt::Write;
    bytes
        .iter()
        .fold(String::with_capacity(bytes.len() * 2), |mut s, b| {
            // Writing to a String cannot fail.
            let _ = write!(s, "{b:02x}");
            s
        })
}

/// Parses hex (either case); `None` if it is not an even number of hex digits.
pub fn from_hex(s: &str) -> Option<Vec<u8>> {
    if !s.len().is_multiple_of(2) {
        return None;
    }
    (0..s.len())
        .step_by(2)
        .map(|i| s.get(i..i + 2).and_then(|d| u8::from_str_radix(d, 16).ok()))
        .collect()
}
