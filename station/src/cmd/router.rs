//! `agile-station router-config`: the fleet router's zenohd configuration, with the access
//! policy for exactly the cells, stations, viewers, operators and cameras named.

use agile_shared::config::{AccessConfig, RouterSpec, TlsConfig};
use anyhow::{Context, Result};
use std::path::PathBuf;

/// Arguments of `router-config`.
#[derive(clap::Args)]
pub struct Args {
    /// Stations (certificate names) that may command any cell; repeat or separate with commas.
    #[arg(long = "station", value_delimiter = ',', required = true)]
    stations: Vec<String>,
    /// Cells (robot ids = certificate names); each speaks only under its own id.
    #[arg(long = "robot", value_delimiter = ',')]
    robots: Vec<String>,
    /// Read-only viewers.
    #[arg(long = "viewer", value_delimiter = ',')]
    viewers: Vec<String>,
    /// Operators: any cell's e-stop, and telemetry; nothing else.
    #[arg(long = "operator", value_delimiter = ',')]
    operators: Vec<String>,
    /// Camera nodes; each publishes only under its own id.
    #[arg(long = "camera", value_delimiter = ',')]
    cameras: Vec<String>,
    /// Endpoints the router listens on.
    #[arg(long, value_delimiter = ',', default_value = "tls/[::]:7447")]
    listen: Vec<String>,
    /// The folder the router finds `ca.pem`, `node.pem` and `node.key` in (its mount).
    #[arg(long, default_value = "/etc/zenoh/certs")]
    cert_dir: PathBuf,
    /// Write here (default: standard output).
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn run(a: &Args) -> Result<()> {
    let spec = RouterSpec {
        listen: a.listen.clone(),
        tls: TlsConfig {
            ca: a.cert_dir.join("ca.pem"),
            cert: a.cert_dir.join("node.pem"),
            key: a.cert_dir.join("node.key"),
            verify_name: true,
        },
        access: AccessConfig {
            stations: a.stations.clone(),
            robots: a.robots.clone(),
            viewers: a.viewers.clone(),
            cameras: a.cameras.clone(),
            operators: a.operators.clone(),
        },
    };
    spec.validate()
        .map_err(|e| anyhow::anyhow!("{}: {}", e.key, e.message))?;
    let body = serde_json::to_string_pretty(&spec.zenohd_config())
        .context("rendering the router configuration")?;
    let mut names = vec![format!("--station {}", a.stations.join(","))];
    if !a.robots.is_empty() {
        names.push(format!("--robot {}", a.robots.join(",")));
    }
    if !a.viewers.is_empty() {
        names.push(format!("--viewer {}", a.viewers.join(",")));
    }
    if !a.operators.is_empty() {
        names.push(format!("--operator {}", a.operators.join(",")));
    }
    if !a.cameras.is_empty() {
        names.push(format!("--camera {}", a.cameras.join(",")));
    }
    let text = format!(
        "// zenohd 1.10 for a fleet: mutual TLS with the cell's CA, default-deny access per\n\
         // certificate name. Generated, do not edit; to add a cell, regenerate:\n\
         //   agile-station router-config {}\n{body}\n",
        names.join(" ")
    );
    match &a.out {
        Some(p) => std::fs::write(p, text).with_context(|| format!("writing {}", p.display()))?,
        None => print!("{text}"),
    }
    Ok(())
}
