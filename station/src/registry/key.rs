//! The station's ed25519 signing key: created on first use as a PKCS#8 file readable by its
//! owner only (0600, in a 0700 folder), and refused if anyone else can read it — as ssh does.

use agile_shared::signing::{to_hex, PublicKey, PUBLIC_KEY_LEN};
use ring::rand::SystemRandom;
use ring::signature::{Ed25519KeyPair, KeyPair};
use std::io::Write;
use std::os::unix::fs::{DirBuilderExt, OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

/// Why the key cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum KeyError {
    /// Reading, creating or checking the file failed.
    #[error("station key {path}: {source}")]
    Io {
        /// The key file.
        path: PathBuf,
        /// OS error.
        #[source]
        source: std::io::Error,
    },
    /// Group or others may read the file.
    #[error(
        "station key {path} has permissions {mode:o}: others could sign models as this station; \
         run `chmod 600 {path}`"
    )]
    Permissions {
        /// The key file.
        path: PathBuf,
        /// Its mode bits.
        mode: u32,
    },
    /// The file is not an ed25519 PKCS#8 key.
    #[error("station key {path} is not an ed25519 PKCS#8 key: {detail}")]
    Format {
        /// The key file.
        path: PathBuf,
        /// ring's reason.
        detail: String,
    },
    /// `~` could not be expanded.
    #[error("cannot expand `~` in {0}: HOME is not set")]
    NoHome(PathBuf),
}

/// The signing key.
pub struct StationKey {
    pair: Ed25519KeyPair,
    path: PathBuf,
}

/// `path` with a leading `~/` replaced by `$HOME/`.
pub fn expand_home(path: &Path) -> Result<PathBuf, KeyError> {
    match path.strip_prefix("~") {
        Ok(rest) => {
            let home = std::env::var_os("HOME")
                .filter(|h| !h.is_empty())
                .ok_or_else(|| KeyError::NoHome(path.to_path_buf()))?;
            Ok(PathBuf::from(home).join(rest))
        }
        Err(_) => Ok(path.to_path_buf()),
    }
}

impl StationKey {
    /// Loads the key at `path` (`~` expanded), creating it if there is none.
    pub fn load_or_create(path: &Path) -> Result<Self, KeyError> {
        let path = expand_home(path)?;
        let io = |source| KeyError::Io {
            path: path.clone(),
            source,
        };
        match std::fs::metadata(&path) {
            Ok(meta) => {
                let mode = meta.permissions().mode() & 0o777;
                if mode & 0o077 != 0 {
                    return Err(KeyError::Permissions { path, mode });
                }
                let bytes = std::fs::read(&path).map_err(io)?;
                Self::from_pkcs8(&bytes, path)
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Self::create(path),
            Err(e) => Err(io(e)),
        }
    }

    fn create(path: PathBuf) -> Result<Self, KeyError> {
        let io = |source| KeyError::Io {
            path: path.clone(),
            source,
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::DirBuilder::new()
                .recursive(true)
                .mode(0o700)
                .create(dir)
                .map_err(io)?;
        }
        let doc =
            Ed25519KeyPair::generate_pkcs8(&SystemRandom::new()).map_err(|e| KeyError::Format {
                path: path.clone(),
                detail: format!("generating: {e}"),
            })?;
        // create_new: two stations starting at once must not overwrite each other's key.
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o600)
            .open(&path)
            .map_err(io)?;
        f.write_all(doc.as_ref()).map_err(io)?;
        f.sync_all().map_err(io)?;
        tracing::info!("created the station signing key {}", path.display());
        Self::from_pkcs8(doc.as_ref(), path)
    }

    fn from_pkcs8(bytes: &[u8], path: PathBuf) -> Result<Self, KeyError> {
        let pair = Ed25519KeyPair::from_pkcs8(bytes).map_err(|e| KeyError::Format {
            path: path.clone(),
            detail: e.to_string(),
        })?;
        Ok(Self { pair, path })
    }

    /// The public key (what robots put in `deploy.trusted_station_keys`).
    pub fn public_key(&self) -> PublicKey {
        let mut k = [0u8; PUBLIC_KEY_LEN];
        k.copy_from_slice(self.pair.public_key().as_ref());
        PublicKey(k)
    }

    /// Signs `msg`; the signature in hex.
    pub fn sign_hex(&self, msg: &[u8]) -> String {
        to_hex(self.pair.sign(msg).as_ref())
    }

    /// The key file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}
