//! The Zenoh section both processes share.

use super::access::{AccessConfig, Node, TlsConfig};
use super::Invalid;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Zenoh session mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ZenohMode {
    /// Peer-to-peer (a cell without a router).
    #[default]
    Peer,
    /// Client of a zenohd router (fleets).
    Client,
}

/// `[zenoh]`: how to join the network.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ZenohConfig {
    /// Peer or client.
    pub mode: ZenohMode,
    /// Endpoints to connect to, e.g. `tcp/127.0.0.1:7447`.
    pub connect: Vec<String>,
    /// Endpoints to listen on.
    pub listen: Vec<String>,
    /// Multicast scouting; off by default so nothing leaves the configured endpoints.
    pub multicast_scouting: bool,
    /// How long opening the session waits for the `connect` endpoints (s); absent: Zenoh's
    /// default (a client tries its routers once). A client started beside its router (a
    /// compose stack) waits here instead of failing while the router comes up.
    pub connect_timeout_s: Option<f64>,
    /// Optional json5 file with further Zenoh settings, applied before the fields above.
    pub config_file: Option<PathBuf>,
    /// Mutual TLS on `tls/` endpoints (`agile-station certs` makes the files).
    pub tls: Option<TlsConfig>,
    /// Who may do what across this node's links (needs `tls`: identities are certificate
    /// common names). Absent: everything is allowed, as on a development loopback.
    pub access: Option<AccessConfig>,
}

impl Default for ZenohConfig {
    fn default() -> Self {
        Self {
            mode: ZenohMode::Peer,
            connect: Vec::new(),
            listen: Vec::new(),
            multicast_scouting: false,
            connect_timeout_s: None,
            config_file: None,
            tls: None,
            access: None,
        }
    }
}

impl ZenohConfig {
    /// The section as Zenoh json5 settings `(key, value)` for `node`, to apply over
    /// `config_file`'s (both processes open their sessions from these).
    pub fn json5_entries(&self, node: Node<'_>) -> Vec<(&'static str, String)> {
        let mode = match self.mode {
            ZenohMode::Peer => "peer",
            ZenohMode::Client => "client",
        };
        let j = |v: serde_json::Value| v.to_string();
        let mut out = vec![
            ("mode", j(mode.into())),
            ("connect/endpoints", j(self.connect.clone().into())),
            ("listen/endpoints", j(self.listen.clone().into())),
            (
                "scouting/multicast/enabled",
                j(self.multicast_scouting.into()),
            ),
        ];
        if let Some(s) = self.connect_timeout_s {
            out.push((
                "connect/timeout_ms",
                j(((s * 1000.0).round() as i64).into()),
            ));
        }
        if let Some(tls) = &self.tls {
            out.extend(tls.json5_entries());
        }
        if let Some(access) = &self.access {
            out.push(("access_control", access.access_control(node).to_string()));
        }
        out
    }

    /// What a person deploying this should hear about, though it is allowed: a plain `tcp/`
    /// (or `udp/`) endpoint listening beyond loopback, readable and commandable by anyone on
    /// that network unless `access` is set (then it is refused all traffic, having no
    /// certificate).
    pub fn warnings(&self) -> Vec<String> {
        let mut out = Vec::new();
        for ep in &self.listen {
            let Some((proto, addr)) = ep.split_once('/') else {
                continue;
            };
            if !matches!(proto, "tcp" | "udp" | "ws") {
                continue;
            }
            let host = addr.rsplit_once(':').map_or(addr, |(h, _)| h);
            let host = host.trim_start_matches('[').trim_end_matches(']');
            let loopback = host == "localhost"
                || host
                    .parse::<std::net::IpAddr>()
                    .is_ok_and(|ip| ip.is_loopback());
            if !loopback {
                out.push(format!(
                    "zenoh listens on {ep}: plain {proto} beyond loopback, without TLS or access \
                     control for that endpoint; set [zenoh.tls] and [zenoh.access] and listen on \
                     tls/ (docs/securing-a-cell.md)"
                ));
            }
        }
        out
    }

    pub(crate) fn validate(&self, prefix: &str) -> Result<(), Invalid> {
        for (name, list) in [("connect", &self.connect), ("listen", &self.listen)] {
            for (i, ep) in list.iter().enumerate() {
                let ok = ep.split_once('/').is_some_and(|(proto, addr)| {
                    matches!(
                        proto,
                        "tcp" | "udp" | "tls" | "quic" | "ws" | "unixsock-stream"
                    ) && !addr.is_empty()
                });
                if !ok {
                    return Err(Invalid::new(
                        &format!("{prefix}.{name}[{i}]"),
                        format!("must be an endpoint like tcp/127.0.0.1:7447 (got {ep:?})"),
                    ));
                }
            }
        }
        if let Some(access) = &self.access {
            if self.tls.is_none() {
                return Err(Invalid::new(
                    &format!("{prefix}.access"),
                    "needs [zenoh.tls]: identities are the common names of TLS certificates",
                ));
            }
            access.validate(&format!("{prefix}.access"))?;
        }
        if let Some(s) = self.connect_timeout_s {
            if !(0.0..=3600.0).contains(&s) {
                return Err(Invalid::new(
                    &format!("{prefix}.connect_timeout_s"),
                    format!("must be in 0..=3600 s (got {s})"),
                ));
            }
        }
        if self.mode == ZenohMode::Client && self.connect.is_empty() {
            return Err(Invalid::new(
                &format!("{prefix}.connect"),
                "must name at least one router when mode = \"client\"",
            ));
        }
        Ok(())
    }
}
