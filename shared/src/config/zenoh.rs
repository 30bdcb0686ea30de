//! The Zenoh section both processes share.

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
    /// Optional json5 file with further Zenoh settings (TLS, ACL), applied before the fields above.
    pub config_file: Option<PathBuf>,
}

impl Default for ZenohConfig {
    fn default() -> Self {
        Self {
            mode: ZenohMode::Peer,
            connect: Vec::new(),
            listen: Vec::new(),
            multicast_scouting: false,
            config_file: None,
        }
    }
}

impl ZenohConfig {
    /// The section as Zenoh json5 settings `(key, value)`, to apply over `config_file`'s (both
    /// processes open their sessions from these).
    pub fn json5_entries(&self) -> Vec<(&'static str, String)> {
        let mode = match self.mode {
            ZenohMode::Peer => "peer",
            ZenohMode::Client => "client",
        };
        let j = |v: serde_json::Value| v.to_string();
        vec![
            ("mode", j(mode.into())),
            ("connect/endpoints", j(self.connect.clone().into())),
            ("listen/endpoints", j(self.listen.clone().into())),
            (
                "scouting/multicast/enabled",
                j(self.multicast_scouting.into()),
            ),
        ]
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
        if self.mode == ZenohMode::Client && self.connect.is_empty() {
            return Err(Invalid::new(
                &format!("{prefix}.connect"),
                "must name at least one router when mode = \"client\"",
            ));
        }
        Ok(())
    }
}
