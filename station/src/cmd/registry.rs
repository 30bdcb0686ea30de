//! `agile-station key` and `agile-station registry …`: the signing key and the model registry.

use agile_shared::config::StationConfig;
use agile_station::registry::key::StationKey;
use agile_station::registry::Registry;
use anyhow::Result;
use std::path::PathBuf;

/// Arguments of `key`.
#[derive(clap::Args)]
pub struct KeyArgs {
    /// The station TOML file (its `[registry] key_path`).
    #[arg(long, default_value = "configs/station.toml")]
    config: PathBuf,
}

/// Prints the station's public key, creating the key on first use.
pub fn key(a: &KeyArgs) -> Result<()> {
    let cfg = StationConfig::load(&a.config)?;
    let key = StationKey::load_or_create(&cfg.registry.key_path)?;
    eprintln!(
        "station key {} — add the public key below to each robot's deploy.trusted_station_keys:",
        key.path().display()
    );
    println!("{}", key.public_key().to_hex());
    Ok(())
}

/// What `registry` does.
#[derive(clap::Subcommand)]
pub enum RegistryCommand {
    /// List the registered models, newest last (entries that fail their checks are named).
    List {
        /// The station TOML file (its `[registry]` section).
        #[arg(long, default_value = "configs/station.toml")]
        config: PathBuf,
    },
    /// Sign and add a model file with the manifest beside it (`X.onnx` + `X.json`).
    Add {
        /// The .onnx file.
        model: PathBuf,
        /// The station TOML file (its `[registry]` section).
        #[arg(long, default_value = "configs/station.toml")]
        config: PathBuf,
    },
}

/// Runs a `registry` subcommand.
pub fn run(c: &RegistryCommand) -> Result<()> {
    match c {
        RegistryCommand::List { config } => {
            let cfg = StationConfig::load(config)?;
            let reg = Registry::open(&cfg.registry.dir)?;
            let (entries, bad) = reg.list()?;
            println!(
                "{:<28} {:<28} {:>17} {:>12}  sha256",
                "version", "parent", "created (UTC)", "val median px"
            );
            for e in &entries {
                let m = &e.manifest;
                println!(
                    "{:<28} {:<28} {:>17} {:>12}  {}",
                    m.version,
                    m.parent_version.as_deref().unwrap_or("-"),
                    agile_station::utc::minutes(m.created_unix_s),
                    m.metrics
                        .get("val_median_px")
                        .map_or("-".into(), |v| format!("{v:.2}")),
                    &m.sha256[..12.min(m.sha256.len())]
                );
            }
            for (v, err) in &bad {
                println!("{v:<28} UNUSABLE: {err}");
            }
            if entries.is_empty() && bad.is_empty() {
                println!("(empty: {})", reg.dir().display());
            }
            Ok(())
        }
        RegistryCommand::Add { model, config } => {
            let cfg = StationConfig::load(config)?;
            let key = StationKey::load_or_create(&cfg.registry.key_path)?;
            let reg = Registry::open(&cfg.registry.dir)?;
            let e = reg.import(model, &key)?;
            println!(
                "registered {} at {} (signed by {})",
                e.manifest.version,
                e.dir.display(),
                e.public_key_hex
            );
            Ok(())
        }
    }
}
