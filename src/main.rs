//! `agile`: the Agile-VLA entry point for whole-system jobs (the simulator showcase today; the
//! demo and the benchmark as they land).

mod sim_show;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Agile-VLA: few-shot industrial pose rectification on the edge.
#[derive(Parser)]
#[command(
    name = "agile",
    version,
    after_help = "Example:\n  agile sim-show --part 3 --out out/sim-show"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a DID-127-sim part front and back up, with ground-truth anchors drawn, and report
    /// what the contact model says of flipping it.
    #[command(after_help = "Example:\n  agile sim-show --part 3 --out out/sim-show --randomize")]
    SimShow(sim_show::Args),
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::SimShow(args) => sim_show::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
