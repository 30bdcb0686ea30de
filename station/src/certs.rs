//! The cell's certificate authority: `certs init` makes the CA, `certs issue` a node's
//! certificate signed by it, its common name the node's identity (a robot's `robot_id`, a
//! station's name) — what `[zenoh.access]` lets in. Keys are ECDSA P-256, written 0600 in a 0700
//! folder with `create_new` (nothing is ever overwritten), as the station's signing key is.

use agile_shared::keyexpr::RobotId;
use rcgen::{
    BasicConstraints, CertificateParams, DistinguishedName, DnType, ExtendedKeyUsagePurpose, IsCa,
    Issuer, KeyPair, KeyUsagePurpose, SanType,
};
use std::io::Write;
use std::os::unix::fs::{DirBuilderExt, OpenOptionsExt};
use std::path::{Path, PathBuf};
use time::{Duration, OffsetDateTime};

/// The CA's certificate file in a certs folder.
pub const CA_CERT: &str = "ca.pem";
/// The CA's private key file in a certs folder.
pub const CA_KEY: &str = "ca.key";
/// How long the CA is valid (days).
pub const CA_DAYS: i64 = 3650;

/// Why a certificate could not be made.
#[derive(Debug, thiserror::Error)]
pub enum CertError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The file exists: certificates and keys are never overwritten.
    #[error("{0} exists: remove it first to replace it (a replaced CA invalidates every node's certificate)")]
    Exists(PathBuf),
    /// The CA is missing.
    #[error("no CA in {0}: run `agile-station certs init --dir {0}` first")]
    NoCa(PathBuf),
    /// The name cannot be a node identity.
    #[error("{name:?} cannot name a node: {detail}")]
    Name {
        /// The name given.
        name: String,
        /// Why.
        detail: String,
    },
    /// A subject alternative name is neither an IP address nor a DNS name.
    #[error("--san {0:?} is neither an IP address nor a DNS name")]
    San(String),
    /// rcgen refused (a malformed CA file, a key it cannot use).
    #[error("{what}: {source}")]
    Rcgen {
        /// What was being done.
        what: String,
        /// rcgen's error.
        #[source]
        source: rcgen::Error,
    },
}

/// What kind of node a certificate is for (all of them both listen and connect).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// An edge agent; the name is its `robot_id`.
    Robot,
    /// A station.
    Station,
    /// A read-only viewer.
    Viewer,
    /// An operator: may e-stop any robot, and watch.
    Operator,
    /// A camera node; the name is its camera id.
    Camera,
    /// A zenohd router between a fleet's cells and its station.
    Router,
}

/// The files `issue` wrote.
#[derive(Debug, Clone)]
pub struct Issued {
    /// The certificate (PEM).
    pub cert: PathBuf,
    /// The private key (PEM, 0600).
    pub key: PathBuf,
}

/// Creates the cell's CA in `dir` (`ca.pem`, `ca.key`), named `name`.
pub fn init(dir: &Path, name: &str) -> Result<Issued, CertError> {
    let (cert, key) = (dir.join(CA_CERT), dir.join(CA_KEY));
    for p in [&cert, &key] {
        if p.exists() {
            return Err(CertError::Exists(p.clone()));
        }
    }
    let mut params = CertificateParams::default();
    params.distinguished_name = dn(name);
    params.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    params.key_usages = vec![
        KeyUsagePurpose::KeyCertSign,
        KeyUsagePurpose::CrlSign,
        KeyUsagePurpose::DigitalSignature,
    ];
    (params.not_before, params.not_after) = validity(CA_DAYS);
    let pair = KeyPair::generate().map_err(rc("generating the CA key"))?;
    let ca = params
        .self_signed(&pair)
        .map_err(rc("self-signing the CA"))?;
    make_dir(dir)?;
    write_new(&key, pair.serialize_pem().as_bytes(), 0o600)?;
    write_new(&cert, ca.pem().as_bytes(), 0o644)?;
    Ok(Issued { cert, key })
}

/// Issues `name`'s certificate for `role` from the CA in `dir`, valid `days` and for the host
/// names and addresses in `sans` (besides `name` itself and loopback), into
/// `dir/<name>.pem` and `dir/<name>.key`.
pub fn issue(
    dir: &Path,
    role: Role,
    name: &str,
    sans: &[String],
    days: i64,
) -> Result<Issued, CertError> {
    // Robot and camera ids are key chunks; every name is kept to the same safe alphabet, which
    // also keeps it a file name.
    RobotId::new(name).map_err(|e| CertError::Name {
        name: name.into(),
        detail: e.to_string(),
    })?;
    if !(1..=3650).contains(&days) {
        return Err(CertError::Name {
            name: name.into(),
            detail: format!("--days must be in 1..=3650 (got {days})"),
        });
    }
    let (ca_cert, ca_key) = (dir.join(CA_CERT), dir.join(CA_KEY));
    if !ca_cert.exists() || !ca_key.exists() {
        return Err(CertError::NoCa(dir.to_path_buf()));
    }
    let read = |p: &Path| {
        std::fs::read_to_string(p).map_err(|source| CertError::Io {
            path: p.to_path_buf(),
            source,
        })
    };
    let ca_pair = KeyPair::from_pem(&read(&ca_key)?).map_err(rc("reading the CA key"))?;
    let issuer = Issuer::from_ca_cert_pem(&read(&ca_cert)?, ca_pair)
        .map_err(rc("reading the CA certificate"))?;
    let (cert, key) = (
        dir.join(format!("{name}.pem")),
        dir.join(format!("{name}.key")),
    );
    for p in [&cert, &key] {
        if p.exists() {
            return Err(CertError::Exists(p.clone()));
        }
    }
    let mut params = CertificateParams::default();
    params.distinguished_name = dn(name);
    params.is_ca = IsCa::ExplicitNoCa;
    params.key_usages = vec![KeyUsagePurpose::DigitalSignature];
    params.extended_key_usages = vec![
        ExtendedKeyUsagePurpose::ServerAuth,
        ExtendedKeyUsagePurpose::ClientAuth,
    ];
    params.use_authority_key_identifier_extension = true;
    let mut names = vec![name.to_string(), "localhost".into(), "127.0.0.1".into()];
    names.extend(sans.iter().cloned());
    names.dedup();
    params.subject_alt_names = names.iter().map(|s| san(s)).collect::<Result<_, _>>()?;
    (params.not_before, params.not_after) = validity(days);
    let pair = KeyPair::generate().map_err(rc("generating the node key"))?;
    let signed = params
        .signed_by(&pair, &issuer)
        .map_err(rc("signing the node certificate"))?;
    tracing::info!("issued a {role:?} certificate for {name}");
    write_new(&key, pair.serialize_pem().as_bytes(), 0o600)?;
    write_new(&cert, signed.pem().as_bytes(), 0o644)?;
    Ok(Issued { cert, key })
}

fn dn(name: &str) -> DistinguishedName {
    let mut dn = DistinguishedName::new();
    dn.push(DnType::CommonName, name);
    dn.push(DnType::OrganizationName, "Agile-VLA cell");
    dn
}

fn validity(days: i64) -> (OffsetDateTime, OffsetDateTime) {
    // An hour back: a node whose clock runs a little behind the issuer's still accepts it.
    let now = OffsetDateTime::now_utc();
    (now - Duration::hours(1), now + Duration::days(days))
}

fn san(s: &str) -> Result<SanType, CertError> {
    if let Ok(ip) = s.parse::<std::net::IpAddr>() {
        return Ok(SanType::IpAddress(ip));
    }
    let dns_ok = !s.is_empty()
        && s.len() <= 253
        && s.split('.').all(|l| {
            !l.is_empty()
                && l.len() <= 63
                && l.chars().all(|c| c.is_ascii_alphanumeric() || c == '-')
                && !l.starts_with('-')
                && !l.ends_with('-')
        });
    if !dns_ok {
        return Err(CertError::San(s.into()));
    }
    s.to_string()
        .try_into()
        .map(SanType::DnsName)
        .map_err(|_| CertError::San(s.into()))
}

fn rc(what: &str) -> impl FnOnce(rcgen::Error) -> CertError + '_ {
    move |source| CertError::Rcgen {
        what: what.into(),
        source,
    }
}

fn make_dir(dir: &Path) -> Result<(), CertError> {
    std::fs::DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(dir)
        .map_err(|source| CertError::Io {
            path: dir.to_path_buf(),
            source,
        })
}

fn write_new(path: &Path, bytes: &[u8], mode: u32) -> Result<(), CertError> {
    let io = |source| CertError::Io {
        path: path.to_path_buf(),
        source,
    };
    // create_new: two runs at once must not overwrite each other's key.
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(mode)
        .open(path)
        .map_err(|e| {
            if e.kind() == std::io::ErrorKind::AlreadyExists {
                CertError::Exists(path.to_path_buf())
            } else {
                io(e)
            }
        })?;
    f.write_all(bytes).map_err(io)?;
    f.sync_all().map_err(io)
}
