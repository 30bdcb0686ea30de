//! `agile-edge`: the edge agent — `run` (the two streams against the simulated cell, served
//! over Zenoh), one-frame perception, and configuration checking.

#[cfg(feature = "adapt")]
mod adapt_cmd;
mod camera_arg;
mod perceive_cmd;
mod run_cmd;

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
    /// Run the agent against the simulated cell in real time, publishing over Zenoh and
    /// answering start/stop/e-stop on its `cmd` queryable.
    #[command(
        after_help = "Examples:\n  agile-edge run --config configs/edge.toml\n  agile-edge run --config configs/edge.toml --duration-s 600 --auto-task --report out/soak.json"
    )]
    Run(run_cmd::Args),
    /// Fine-tune a model's head on a few labeled shots of a new part, here on the edge
    /// (feature `adapt`), writing `X.onnx` + `X.json` for `[perception] model`.
    #[cfg(feature = "adapt")]
    #[command(
        after_help = "Example:\n  agile-edge adapt --base models/anchor-base.onnx --shots shots/part-x/labels.json --out models/part-x.onnx"
    )]
    Adapt(adapt_cmd::Args),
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
        Command::Run(args) => run_cmd::run(&args),
        #[cfg(feature = "adapt")]
        Command::Adapt(args) => adapt_cmd::run(&args),
    }
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,ort=warn,zenoh=warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", agile_shared::error_chain::one_line(e.as_ref()));
            ExitCode::FAILURE
        }
    }
}
