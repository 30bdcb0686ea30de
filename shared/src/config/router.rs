//! A zenohd router's configuration for a fleet: where it listens, mutual TLS with the cell's
//! CA, and the access-control policy every link is held to. Behind a router each node sees
//! only the router's certificate, so the router is where "only the station commands a cell"
//! holds; the file is generated (`agile-station router-config`) so it names exactly the
//! fleet's cells and stations.

use super::access::{AccessConfig, Node, TlsConfig};
use super::Invalid;
use serde_json::{json, Value};

/// What a fleet's router is.
#[derive(Debug, Clone, PartialEq)]
pub struct RouterSpec {
    /// Endpoints it listens on (`tls/` only: every link is authenticated).
    pub listen: Vec<String>,
    /// Its certificate, key and the cell's CA, as the router process sees the paths.
    pub tls: TlsConfig,
    /// Who may do what through it.
    pub access: AccessConfig,
}

impl RouterSpec {
    /// Refuses a router nobody may command through, or one that would listen unauthenticated.
    pub fn validate(&self) -> Result<(), Invalid> {
        self.access.validate("router")?;
        if self.access.stations.is_empty() {
            return Err(Invalid::new(
                "router.stations",
                "name at least one station: without one no cell can be commanded",
            ));
        }
        if self.listen.is_empty() {
            return Err(Invalid::new("router.listen", "name at least one endpoint"));
        }
        for (i, ep) in self.listen.iter().enumerate() {
            if !ep.starts_with("tls/") {
                return Err(Invalid::new(
                    &format!("router.listen[{i}]"),
                    format!(
                        "`{ep}` is not a tls/ endpoint: the policy names certificates, so an \
                         unauthenticated link would be refused everything anyway"
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The zenohd configuration (JSON, which json5 reads): router mode, no scouting, no
    /// plugins, mutual TLS both ways, default-deny access control.
    pub fn zenohd_config(&self) -> Value {
        let path = |p: &std::path::PathBuf| p.display().to_string();
        json!({
            "mode": "router",
            "listen": { "endpoints": self.listen },
            "scouting": { "multicast": { "enabled": false } },
            "plugins_loading": { "enabled": false },
            "adminspace": { "enabled": false },
            "transport": { "link": { "tls": {
                "root_ca_certificate": path(&self.tls.ca),
                "listen_certificate": path(&self.tls.cert),
                "listen_private_key": path(&self.tls.key),
                "connect_certificate": path(&self.tls.cert),
                "connect_private_key": path(&self.tls.key),
                "enable_mtls": true,
                "verify_name_on_connect": self.tls.verify_name,
            } } },
            "access_control": self.access.access_control(Node::Router),
        })
    }
}
