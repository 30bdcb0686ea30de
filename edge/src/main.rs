//! `agile-edge`: the edge agent. This build carries configuration checking and one-frame
//! perception; the control loop and Zenoh I/O arrive as their issues land.

mod perceive_cmd;

use agile_shared::config::EdgeConfig;
use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

/// Agile-VLA edge agent: perception, anchoring, primitives and the servo loop.
#[derive(Parser)]
#[command(
    name = "agile-edge",
    version,
    after_help = "Example:\n  agile-edge check-config --config configs/edge.toml"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Load and validate an edge configuration, then print it with every default filled in.
    #[command(after_help = "Example:\n  agile-edge check-config --config configs/edge.toml")]
    CheckConfig {
        /// The edge TOML file.
        #[arg(long)]
        config: PathBuf,
    },
    /// Run one RGB-D frame through the anchor model and print the anchor as JSON.
    #[command(
        after_help = "Example:\n  agile-edge perceive --model models/anchor-base.onnx --color out/sim-show/color_back.png --depth out/sim-show/depth_back.png"
    )]
    Perceive(perceive_cmd::Args),
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::CheckConfig { config } => {
            let cfg = EdgeConfig::load(&config)?;
            let text = toml::to_string_pretty(&cfg).context("rendering the effective config")?;
            println!(
                "# {} is valid; effective configuration:\n{text}",
                config.display()
            );
            Ok(())
        }
        Command::Perceive(args) => perceive_cmd::run(&args),
    }
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
