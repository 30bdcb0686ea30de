//! The model registry: one folder per version holding the .onnx file, its manifest as the exact
//! JSON bytes the station signed, and the signature.
//!
//! ```text
//! registry/
//!   anchor-base-1/
//!     model.onnx
//!     manifest.json   the signed bytes (version, parent, sha256, interface, metrics, created)
//!     manifest.sig    {"public_key_hex": …, "signature_hex": …}
//! ```
//! An entry appears whole or not at all: it is written into a hidden temporary folder and
//! renamed into place. Reading an entry verifies its signature and, before a push, the model's
//! sha256, so a file edited in place is caught here rather than on the robot.

pub mod key;

use agile_shared::keyexpr::RobotId;
use agile_shared::manifest::ModelManifest;
use agile_shared::signing::{self, PublicKey};
use agile_shared::wire::{Header, ModelPushManifest, WireMessage};
use agile_vision::CheckAnchorContract;
use key::StationKey;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// File names inside an entry.
const MODEL_FILE: &str = "model.onnx";
const MANIFEST_FILE: &str = "manifest.json";
const SIGNATURE_FILE: &str = "manifest.sig";

/// Why the registry could not do what was asked.
#[derive(Debug, thiserror::Error)]
pub enum RegistryError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// OS error.
        #[source]
        source: std::io::Error,
    },
    /// A version name that cannot be a folder name.
    #[error("version `{0}` must be 1–64 characters of letters, digits, `.`, `_` or `-`, not starting with `.`")]
    BadVersion(String),
    /// No such version.
    #[error("no model `{version}` in the registry {dir} (known: {known})")]
    Unknown {
        /// Asked version.
        version: String,
        /// Registry folder.
        dir: PathBuf,
        /// Versions present.
        known: String,
    },
    /// The version exists with a different model.
    #[error("version `{0}` is already in the registry with a different model; pick a new version")]
    Exists(String),
    /// The manifest is unusable.
    #[error("manifest {path}: {detail}")]
    Manifest {
        /// Manifest file.
        path: PathBuf,
        /// What is wrong.
        detail: String,
    },
    /// The model's bytes do not hash to the manifest's sha256.
    #[error("{path} hashes to {actual}, its manifest says {expected}")]
    Sha256 {
        /// Model file.
        path: PathBuf,
        /// Manifest value.
        expected: String,
        /// Computed value.
        actual: String,
    },
    /// The stored signature does not verify.
    #[error("entry {path}: {source}")]
    Signature {
        /// Entry folder.
        path: PathBuf,
        /// Why.
        #[source]
        source: signing::SignatureError,
    },
    /// A push cannot be granted.
    #[error("granting the push of {version}: {detail}")]
    Grant {
        /// The model version.
        version: String,
        /// Why.
        detail: String,
    },
}

/// How long a push's grant lasts (ns): the robot must receive it within this.
pub const GRANT_NS: u64 = 60_000_000_000;

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> RegistryError + '_ {
    move |source| RegistryError::Io {
        path: path.to_path_buf(),
        source,
    }
}

#[derive(Debug, Serialize, Deserialize)]
struct SignatureFile {
    public_key_hex: String,
    signature_hex: String,
}

/// One registered model.
#[derive(Debug, Clone)]
pub struct Entry {
    /// The parsed manifest.
    pub manifest: ModelManifest,
    /// Its signed bytes.
    pub manifest_json: String,
    /// Signature over `manifest_json`, hex.
    pub signature_hex: String,
    /// The signing key, hex.
    pub public_key_hex: String,
    /// The entry's folder.
    pub dir: PathBuf,
}

impl Entry {
    /// The .onnx file.
    pub fn model_path(&self) -> PathBuf {
        self.dir.join(MODEL_FILE)
    }

    /// The model's bytes, checked against the manifest's sha256.
    pub fn read_model(&self) -> Result<Vec<u8>, RegistryError> {
        let path = self.model_path();
        let bytes = std::fs::read(&path).map_err(io(&path))?;
        let actual = signing::sha256_hex(&bytes);
        if actual != self.manifest.sha256 {
            return Err(RegistryError::Sha256 {
                path,
                expected: self.manifest.sha256.clone(),
                actual,
            });
        }
        Ok(bytes)
    }

    /// The attachment of one deployment query to `robot` at `now_ns` (ns since the epoch):
    /// the signed manifest, and a grant `key` signs for this push alone (this robot, this
    /// model, [`GRANT_NS`] to arrive, a fresh nonce). `key` must be the one that signed the
    /// entry: the robot checks both signatures against the same trusted key.
    pub fn push_manifest(
        &self,
        robot: &RobotId,
        key: &StationKey,
        now_ns: u64,
    ) -> Result<ModelPushManifest, RegistryError> {
        self.push_manifest_as(robot, key, now_ns, false)
    }

    /// [`Entry::push_manifest`], the grant asking for a shadow deployment when `shadow` (the
    /// robot runs the model beside its live one, judged by its `[deploy.shadow]` rule).
    pub fn push_manifest_as(
        &self,
        robot: &RobotId,
        key: &StationKey,
        now_ns: u64,
        shadow: bool,
    ) -> Result<ModelPushManifest, RegistryError> {
        let version = self.manifest.version.clone();
        let grant_err = |detail: String| RegistryError::Grant {
            version: version.clone(),
            detail,
        };
        if key.public_key().to_hex() != self.public_key_hex.to_ascii_lowercase() {
            return Err(grant_err(format!(
                "the entry was signed by key {}, this station's is {}: re-add it with this key",
                self.public_key_hex,
                key.public_key().to_hex()
            )));
        }
        let mut nonce = [0u8; signing::NONCE_LEN];
        ring::rand::SecureRandom::fill(&ring::rand::SystemRandom::new(), &mut nonce)
            .map_err(|_| grant_err("the system's random source failed".into()))?;
        let grant = signing::PushGrant {
            robot_id: robot.to_string(),
            version: version.clone(),
            sha256: self.manifest.sha256.to_ascii_lowercase(),
            expires_ns: now_ns + GRANT_NS,
            nonce_hex: signing::to_hex(&nonce),
            shadow,
        };
        let grant_json =
            serde_json::to_string(&grant).map_err(|e| grant_err(format!("encoding: {e}")))?;
        Ok(ModelPushManifest {
            header: Header {
                schema: ModelPushManifest::SCHEMA,
                stamp_ns: now_ns,
                seq: 0,
            },
            manifest_json: self.manifest_json.clone(),
            signature_hex: self.signature_hex.clone(),
            public_key_hex: self.public_key_hex.clone(),
            grant_signature_hex: key.sign_hex(grant_json.as_bytes()),
            grant_json,
        })
    }
}

/// The entries that read, and the versions that did not with why.
pub type Listing = (Vec<Entry>, Vec<(String, RegistryError)>);

/// A registry folder.
pub struct Registry {
    dir: PathBuf,
}

/// Checks that `v` can name a registry folder.
pub fn check_version(v: &str) -> Result<(), RegistryError> {
    let ok = (1..=64).contains(&v.len())
        && !v.starts_with('.')
        && v.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'));
    if ok {
        Ok(())
    } else {
        Err(RegistryError::BadVersion(v.to_string()))
    }
}

impl Registry {
    /// Opens (creating) the registry at `dir`.
    pub fn open(dir: &Path) -> Result<Self, RegistryError> {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        Ok(Self {
            dir: dir.to_path_buf(),
        })
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Signs `manifest` with `key` and stores it with `onnx`. The manifest's sha256 must be the
    /// model's and it must declare the anchor interface. Adding the same model under the same
    /// version again returns the existing entry.
    pub fn add(
        &self,
        onnx: &[u8],
        manifest: &ModelManifest,
        key: &StationKey,
    ) -> Result<Entry, RegistryError> {
        check_version(&manifest.version)?;
        let origin = self.dir.join(&manifest.version).join(MANIFEST_FILE);
        let bad = |detail: String| RegistryError::Manifest {
            path: origin.clone(),
            detail,
        };
        manifest.check_anchor_contract().map_err(bad)?;
        let actual = signing::sha256_hex(onnx);
        if actual != manifest.sha256 {
            return Err(RegistryError::Sha256 {
                path: PathBuf::from(format!("the model of {}", manifest.version)),
                expected: manifest.sha256.clone(),
                actual,
            });
        }
        let final_dir = self.dir.join(&manifest.version);
        if final_dir.exists() {
            let existing = self.get(&manifest.version)?;
            return if existing.manifest.sha256 == manifest.sha256 {
                Ok(existing)
            } else {
                Err(RegistryError::Exists(manifest.version.clone()))
            };
        }
        let manifest_json =
            serde_json::to_string_pretty(manifest).map_err(|e| bad(format!("serialising: {e}")))?;
        let sig = SignatureFile {
            public_key_hex: key.public_key().to_hex(),
            signature_hex: key.sign_hex(manifest_json.as_bytes()),
        };
        let sig_json =
            serde_json::to_vec_pretty(&sig).map_err(|e| bad(format!("serialising: {e}")))?;
        let tmp = self.dir.join(format!(
            ".{}.partial-{}",
            manifest.version,
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir(&tmp).map_err(io(&tmp))?;
        let written = (|| {
            for (name, bytes) in [
                (MODEL_FILE, onnx),
                (MANIFEST_FILE, manifest_json.as_bytes()),
                (SIGNATURE_FILE, sig_json.as_slice()),
            ] {
                let p = tmp.join(name);
                std::fs::write(&p, bytes).map_err(io(&p))?;
            }
            std::fs::rename(&tmp, &final_dir).map_err(io(&final_dir))
        })();
        if let Err(e) = written {
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(e);
        }
        self.get(&manifest.version)
    }

    /// Adds the model file `onnx_path` with the manifest beside it (`X.onnx` → `X.json`, what
    /// `train-base` writes).
    pub fn import(&self, onnx_path: &Path, key: &StationKey) -> Result<Entry, RegistryError> {
        let onnx = std::fs::read(onnx_path).map_err(io(onnx_path))?;
        let man_path = onnx_path.with_extension("json");
        let text = std::fs::read_to_string(&man_path).map_err(io(&man_path))?;
        let manifest: ModelManifest =
            serde_json::from_str(&text).map_err(|e| RegistryError::Manifest {
                path: man_path.clone(),
                detail: e.to_string(),
            })?;
        self.add(&onnx, &manifest, key)
    }

    /// The entry `version`, its signature verified against the key it names.
    pub fn get(&self, version: &str) -> Result<Entry, RegistryError> {
        check_version(version)?;
        let dir = self.dir.join(version);
        if !dir.is_dir() {
            return Err(RegistryError::Unknown {
                version: version.to_string(),
                dir: self.dir.clone(),
                known: self.versions()?.join(", "),
            });
        }
        let man_path = dir.join(MANIFEST_FILE);
        let manifest_json = std::fs::read_to_string(&man_path).map_err(io(&man_path))?;
        let sig_path = dir.join(SIGNATURE_FILE);
        let sig_text = std::fs::read(&sig_path).map_err(io(&sig_path))?;
        let sig: SignatureFile =
            serde_json::from_slice(&sig_text).map_err(|e| RegistryError::Manifest {
                path: sig_path.clone(),
                detail: e.to_string(),
            })?;
        let signed_by = |source| RegistryError::Signature {
            path: dir.clone(),
            source,
        };
        let key = PublicKey::from_hex(&sig.public_key_hex).map_err(signed_by)?;
        let manifest = signing::verify_manifest(
            &manifest_json,
            &sig.signature_hex,
            &sig.public_key_hex,
            &[key],
        )
        .map_err(signed_by)?;
        if manifest.version != version {
            return Err(RegistryError::Manifest {
                path: man_path,
                detail: format!(
                    "names version `{}` but lives in `{version}`",
                    manifest.version
                ),
            });
        }
        Ok(Entry {
            manifest,
            manifest_json,
            signature_hex: sig.signature_hex,
            public_key_hex: sig.public_key_hex,
            dir,
        })
    }

    /// Version folders present (sorted), partial writes excluded.
    pub fn versions(&self) -> Result<Vec<String>, RegistryError> {
        let mut v = Vec::new();
        for e in std::fs::read_dir(&self.dir).map_err(io(&self.dir))? {
            let e = e.map_err(io(&self.dir))?;
            let name = e.file_name().to_string_lossy().into_owned();
            if !name.starts_with('.') && e.path().is_dir() {
                v.push(name);
            }
        }
        v.sort();
        Ok(v)
    }

    /// Every entry, oldest first, with the versions that failed to read and why.
    pub fn list(&self) -> Result<Listing, RegistryError> {
        let mut good = Vec::new();
        let mut bad = Vec::new();
        for v in self.versions()? {
            match self.get(&v) {
                Ok(e) => good.push(e),
                Err(err) => bad.push((v, err)),
            }
        }
        good.sort_by(|a, b| {
            (a.manifest.created_unix_s, &a.manifest.version)
                .cmp(&(b.manifest.created_unix_s, &b.manifest.version))
        });
        Ok((good, bad))
    }

    /// `spec` as an entry: an existing .onnx file is imported (with the manifest beside it),
    /// anything else is a version.
    pub fn resolve(&self, spec: &str, key: &StationKey) -> Result<Entry, RegistryError> {
        let p = Path::new(spec);
        if p.extension().is_some_and(|e| e == "onnx") || p.is_file() {
            self.import(p, key)
        } else {
            self.get(spec)
        }
    }
}
