//! `agile-edge`: the edge agent — `run` (the two streams on the configured cell, served over
//! Zenoh), one-frame perception, and configuration checking.

mod cmd;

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
        #[arg(long, default_value = "configs/edge.toml")]
        config: PathBuf,
    },
    /// Run one RGB-D frame through the anchor model and print the anchor as JSON.
    #[command(
        after_help = "Example:\n  agile-edge perceive --model models/anchor-base.onnx --color out/sim-show/color_back.png --depth out/sim-show/depth_back.png"
    )]
    Perceive(cmd::perceive::Args),
    /// Run the agent on the configured cell (`backend.kind`) in real time, publishing over
    /// Zenoh and answering start/stop/e-stop on its `cmd` queryable.
    #[command(
        after_help = "Examples:\n  agile-edge run --config configs/edge.toml\n  agile-edge run --config configs/edge.toml --duration-s 600 --auto-task --report out/soak.json\n  agile-edge run --config /etc/agile/edge.toml --set robot_id=cell-2 --set zenoh.tls.cert=/etc/agile/keys/cell-2.pem"
    )]
    Run(cmd::run::Args),
    /// Exit 0 when this config's robot is alive on the network (its liveliness token answers,
    /// as a station sees it); for container healthchecks.
    #[command(
        after_help = "Examples:\n  agile-edge health --config configs/edge.toml\n  agile-edge health --config /etc/agile/edge.toml --set robot_id=cell-2 --timeout-s 2"
    )]
    Health(cmd::health::Args),
    /// Hand-eye calibration of the cell's camera: the arm shows a checkerboard on its tool
    /// from planned views; prints the camera's pose in the base with residuals, writes a
    /// report, and with `--write` sets `[camera]` (pose, table plane) and `[primitives]
    /// table_z_m` in the config.
    #[command(
        after_help = "Examples:\n  agile-edge calibrate --config configs/edge.toml --out out/calibration.toml\n  agile-edge calibrate --config /etc/agile/edge.toml --square-mm 25 --views 15 --write"
    )]
    Calibrate(cmd::calibrate::Args),
    /// Fine-tune a model's head on a few labeled shots of a new part, here on the edge
    /// (feature `adapt`), writing `X.onnx` + `X.json` for `[perception] model`.
    #[cfg(feature = "adapt")]
    #[command(
        after_help = "Example:\n  agile-edge adapt --base models/anchor-base.onnx --shots shots/part-x/labels.json --out models/part-x.onnx"
    )]
    Adapt(cmd::adapt::Args),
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
        Command::Perceive(args) => cmd::perceive::run(&args),
        Command::Run(args) => cmd::run::run(&args),
        Command::Health(args) => cmd::health::run(&args),
        Command::Calibrate(args) => cmd::calibrate::run(&args),
        #[cfg(feature = "adapt")]
        Command::Adapt(args) => cmd::adapt::run(&args),
    }
}

fn main() -> ExitCode {
    agile_shared::cli::init_tracing();
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", agile_shared::error_chain::one_line(e.as_ref()));
            ExitCode::FAILURE
        }
    }
}
