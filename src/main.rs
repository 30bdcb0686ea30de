//! `agile`: the Agile-VLA entry point for whole-system jobs: the demo (station + simulated edge
//! on loopback, a batch of tasks, MCAP + .rrd, a summary), the bench (the paper's tables in
//! virtual time) and the simulator showcase.

mod bench;
mod demo;
mod sim_serve;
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
    /// Bring up a station and a simulated edge as Zenoh peers on loopback, run a batch of
    /// rectification tasks (both primitives), record MCAP + .rrd, and print a summary.
    #[command(
        after_help = "Examples:\n  agile demo\n  agile demo --episodes 6 --out out/demo --rerun-grpc rerun+http://127.0.0.1:9876/proxy\n  agile demo --part-file configs/parts/example-bracket.toml --episodes 2"
    )]
    Demo(demo::Args),
    /// The paper's evaluation: every part of a set × K episodes × each row (the system,
    /// its synchronous ablation, latency profiles, the centre anchor), judged; writes
    /// bench.md, bench.json, episodes.csv and plots. `--table iv`: few-shot adaptation on
    /// shots captured from the simulated cell (table_iv.md, models.csv, episodes.csv).
    #[command(after_help = "Examples:
  agile bench --out out/bench
  agile bench --parts held-out --episodes-per-part 2 --rows agile,sync,sync-125ms,center --out out/b
  agile bench --parts my-parts/ --episodes-per-part 3 --jobs 2 --out out/mine
  agile bench --only did-042 --episode 3 --seed 20261221 --rows sync --out out/one
  agile bench --table iv --parts configs/parts/real --episodes-per-part 3 --out out/table-iv
  agile bench --table iv --only airtag --shots 5 --episodes-per-part 1 --out out/iv-one")]
    Bench(bench::Args),
    /// Render a DID-127-sim part front and back up, with ground-truth anchors drawn, and report
    /// what the contact model says of flipping it.
    #[command(after_help = "Example:\n  agile sim-show --part 3 --out out/sim-show --randomize")]
    SimShow(sim_show::Args),
    /// Serve the simulated cell on the real protocols as its own process: a UR5e controller
    /// (RTDE, script ports, dashboard), the 2F-85 (URCap socket, Modbus RTU) and the RGB-D
    /// camera over Zenoh, for an edge with backend.kind = "real".
    #[command(after_help = "Examples:
  agile sim-serve --seed 7 --camera-listen tcp/127.0.0.1:7460
                        (then: agile-edge run --config configs/edge-sim-serve.toml)
  agile sim-serve --part-file configs/parts/example-bracket.toml --seed 3")]
    SimServe(sim_serve::Args),
}

fn main() -> ExitCode {
    agile_shared::cli::init_tracing();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Demo(args) => demo::run(&args),
        Command::Bench(args) => bench::run(&args),
        Command::SimShow(args) => sim_show::run(&args),
        Command::SimServe(args) => sim_serve::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", agile_shared::error_chain::one_line(e.as_ref()));
            ExitCode::FAILURE
        }
    }
}
