//! `agile-station`: the workstation — `serve` (fleet sessions recorded to MCAP), fleet status,
//! the signed model registry and deployment, base-model training, configuration checking.

mod cmd;

use agile_shared::config::StationConfig;
use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

/// Agile-VLA workstation: session recorder, Rerun dashboard, model registry, deployment.
#[derive(Parser)]
#[command(
    name = "agile-station",
    version,
    after_help = "Example:\n  agile-station check-config --config configs/station.toml"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Load and validate a station configuration, then print it with every default filled in.
    #[command(after_help = "Example:\n  agile-station check-config --config configs/station.toml")]
    CheckConfig {
        /// The station TOML file.
        #[arg(long, default_value = "configs/station.toml")]
        config: PathBuf,
    },
    /// Train the base anchor model on DID-127-sim training parts, export ONNX and its manifest.
    #[command(
        after_help = "Examples:\n  agile-station train-base --out models/anchor-base.onnx --frames 6000 --epochs 12\n  agile-station train-base --init models/anchor-base.onnx --face-only --version anchor-base-5 \\\n      --out /tmp/anchor-base-5.onnx --frames 8000 --epochs 6 --batch 32\n  agile-station train-base --exclude-family ring --version no-ring-1 --out /tmp/no-ring.onnx \\\n      --frames 4000 --epochs 10   # a base for which rings are new parts"
    )]
    TrainBase(cmd::train::Args),
    /// Join Zenoh and record every robot's session to MCAP (one file per robot session).
    #[command(
        after_help = "Examples:\n  agile-station serve --config configs/station.toml\n  agile-station serve --config configs/station.toml --duration-s 60"
    )]
    Serve(cmd::serve::Args),
    /// List recorded sessions: robot, duration, message count, gaps, how each ended (closed and
    /// why, being written, cut short); `--repair F` rewrites a cut-short file readable.
    #[command(
        after_help = "Examples:\n  agile-station sessions --config configs/station.toml\n  agile-station sessions --dir recordings\n  agile-station sessions --repair recordings/cell-1-1766290000000.mcap"
    )]
    Sessions(cmd::sessions::Args),
    /// List the robots alive now (liveliness tokens) with model version and loop metrics.
    #[command(after_help = "Example:\n  agile-station status --config configs/station.toml")]
    Status(cmd::status::Args),
    /// Draw a recorded session (MCAP) into the Rerun dashboard, saved as .rrd; or run its frames
    /// through a registry model against what was recorded (replay regression).
    #[command(
        after_help = "Examples:\n  agile-station replay recordings/cell-1-1797000000000.mcap --rrd cell-1.rrd\n  agile-station replay recordings/cell-1-1797000000000.mcap --model part-a-2 --edge-config configs/edge.toml"
    )]
    Replay(cmd::replay::Args),
    /// Print the station's ed25519 public key (creating the key, 0600, on first use).
    #[command(after_help = "Example:\n  agile-station key --config configs/station.toml")]
    Key(cmd::registry::KeyArgs),
    /// The model registry: list entries, sign and add a model file.
    #[command(
        subcommand,
        after_help = "Examples:\n  agile-station registry add models/anchor-base.onnx\n  agile-station registry list"
    )]
    Registry(cmd::registry::RegistryCommand),
    /// Push a signed model to one cell or several; each checks and hot-swaps it, or refuses and
    /// keeps its own, and each verdict is printed. With --shadow the model first runs beside the
    /// live one without acting, and the robot's `[deploy.shadow]` rule promotes or rolls it back.
    #[command(
        after_help = "Examples:\n  agile-station deploy --model anchor-base-5 --robot cell-1\n  agile-station deploy --model models/anchor-base.onnx --robot cell-1,cell-2\n  agile-station deploy --model bracket-1 --all\n  agile-station deploy --model bracket-2 --robot cell-1 --shadow   # promoted or rolled back by the rule"
    )]
    Deploy(cmd::deploy::DeployArgs),
    /// Save full-resolution colour + depth frames from a robot's camera, to label for `adapt`.
    #[command(
        after_help = "Examples:\n  agile-station capture --robot cell-1 --count 5 --out shots/part-a   # move the part between frames\n  agile-station capture --robot sim-1 --count 5 --part t-plate --out shots/t-plate   # a simulated cell puts it down"
    )]
    Capture(cmd::capture::Args),
    /// Serve a page on localhost to label captured shots: click the anchor, `t` toggles
    /// front/back; writes COCO `labels.json` into the folder on every change.
    #[command(
        after_help = "Examples:\n  agile-station label shots/part-a --port 8765\n  agile-station label shots/part-a --model models/anchor-base.onnx   # the model proposes each label"
    )]
    Label(cmd::label::Args),
    /// A new part in one command: capture frames, label them on the page (the base model
    /// proposing), adapt into a signed version, deploy in shadow; each step skipped when
    /// already done.
    #[command(
        after_help = "Examples:\n  agile-station fewshot --robot cell-1 --part bracket-7 --base anchor-base-5   # move the part between frames\n  agile-station fewshot --robot sim-1 --part t-plate --place --no-deploy   # a simulated cell puts it down"
    )]
    Fewshot(cmd::fewshot::Args),
    /// Fine-tune a registry model on a few labeled shots of a new part into a new version.
    #[command(
        after_help = "Example:\n  agile-station adapt --base anchor-base-5 --shots shots/labels.json --out bracket-1"
    )]
    Adapt(cmd::adapt::Args),
    /// The cell's TLS certificates: a CA, and one certificate per robot, station or viewer.
    #[command(
        subcommand,
        after_help = "Examples:\n  agile-station certs init --dir certs\n  agile-station certs issue --dir certs --robot cell-1 --san 10.0.0.21\n  agile-station certs issue --dir certs --station station"
    )]
    Certs(cmd::certs::CertsCommand),
    /// Write the fleet router's zenohd configuration: mutual TLS and the access policy for the
    /// cells, stations, viewers and cameras named.
    #[command(
        after_help = "Example:\n  agile-station router-config --station station --robot cell-1,cell-2 --out docker/config/router.json5"
    )]
    RouterConfig(cmd::router::Args),
    /// Start a task on a robot (the part on its table, a goal) and wait for its outcome.
    #[command(
        after_help = "Examples:\n  agile-station task --robot cell-1 --part did-003\n  agile-station task --robot cell-1 --part bracket --goal 0.45,0.05 --yaw-deg 90 --wait-s 0"
    )]
    Task(cmd::task::Args),
    /// Send a robot an operator's command: stop, e-stop, reset, open the gripper, home, or a
    /// recovery step on its arm controller; prints the robot's answer.
    #[command(
        name = "cmd",
        after_help = "Examples:\n  agile-station cmd --robot cell-1 e-stop\n  agile-station cmd --robot cell-1 recover unlock-protective-stop\n  agile-station cmd --robot cell-1 reset"
    )]
    Cmd(cmd::operate::Args),
    /// Ask a robot to swap the model its last deployment replaced back in.
    #[command(after_help = "Example:\n  agile-station rollback --robot cell-1")]
    Rollback(cmd::deploy::RollbackArgs),
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::CheckConfig { config } => {
            let cfg = StationConfig::load(&config)?;
            let text = toml::to_string_pretty(&cfg).context("rendering the effective config")?;
            println!(
                "# {} is valid; effective configuration:\n{text}",
                config.display()
            );
            Ok(())
        }
        Command::TrainBase(args) => cmd::train::run(&args),
        Command::Serve(args) => cmd::serve::run(&args),
        Command::Sessions(args) => cmd::sessions::run(&args),
        Command::Status(args) => cmd::status::run(&args),
        Command::Key(args) => cmd::registry::key(&args),
        Command::Registry(c) => cmd::registry::run(&c),
        Command::Deploy(args) => cmd::deploy::run_deploy(&args),
        Command::Rollback(args) => cmd::deploy::run_rollback(&args),
        Command::Replay(args) => cmd::replay::run(&args),
        Command::Adapt(args) => cmd::adapt::run(&args),
        Command::Capture(args) => cmd::capture::run(&args),
        Command::Label(args) => cmd::label::run(&args),
        Command::Fewshot(args) => cmd::fewshot::run(&args),
        Command::Certs(c) => cmd::certs::run(&c),
        Command::Task(args) => cmd::task::run(&args),
        Command::Cmd(args) => cmd::operate::run(&args),
        Command::RouterConfig(args) => cmd::router::run(&args),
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
