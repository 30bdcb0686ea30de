//! Closed-loop episodes in virtual time on DID-127-sim parts: the real ONNX model on rendered
//! frames, the agent's two streams, the simulated arm, gripper and contact model, and the
//! judge's verdict per episode. Prints one line per episode and a summary (docs/closed-loop.md).

use agile_edge::agent::perception_stream::PerceptionStage;
use agile_edge::agent::TaskEvent;
use agile_edge::harness::virtual_time::{run_episode, Episode};
use agile_edge::perception::{AnchorModel, Perception, SessionSettings};
use agile_shared::config::{EdgeConfig, Override};
use agile_sim::catalog::{did127, Split, DID127_SEED};
use agile_sim::judge::Outcome;
use agile_sim::scene::{cell_camera, cell_renderer, draw_episode};
use anyhow::Context;
use clap::Parser;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

/// Closed-loop episodes in virtual time, judged.
#[derive(Parser)]
#[command(after_help = "Examples:
  cargo run -p agile-edge --example episodes -- --episodes 20 --seed 1 --split held-out
  cargo run -p agile-edge --example episodes -- --mode sync --set perception.virtual_latency_ms=100
  cargo run -p agile-edge --example episodes -- --set task.recheck=false --events")]
struct Args {
    /// How many episodes.
    #[arg(long, default_value_t = 20)]
    episodes: usize,
    /// Seed of the parts, poses, looks and sensor noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// `async`: the two decoupled streams; `sync`: perception inside the control cycle (the
    /// ablation; sets control.synchronous).
    #[arg(long, value_enum, default_value_t = Mode::Async)]
    mode: Mode,
    /// Which DID-127-sim parts.
    #[arg(long, value_enum, default_value_t = SplitArg::HeldOut)]
    split: SplitArg,
    /// Force this face up at the start (default: either, from the seed).
    #[arg(long, value_enum)]
    face: Option<FaceArg>,
    /// An edge config to start from (default: the built-in defaults, which the measurements in
    /// docs/closed-loop.md use).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Override a config value, validated as in the file: `perception.face_views=1`,
    /// `perception.rim_anchor=model`, `perception.front_anchor=model`, `task.recheck=false`,
    /// `perception.virtual_latency_ms=100`, `perception.model=path.onnx`. Repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<Override>,
    /// Print every event of a failed episode, its releases and where the TCP ended.
    #[arg(long)]
    events: bool,
}

#[derive(Clone, Copy, PartialEq, clap::ValueEnum)]
enum Mode {
    Async,
    Sync,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum SplitArg {
    HeldOut,
    Train,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum FaceArg {
    Front,
    Back,
}

fn main() -> anyhow::Result<()> {
    let a = Args::parse();
    let (n, seed, sync) = (a.episodes, a.seed, a.mode == Mode::Sync);
    let split = match a.split {
        SplitArg::HeldOut => Split::HeldOut,
        SplitArg::Train => Split::Train,
    };
    let face = a.face.map(|f| match f {
        FaceArg::Front => agile_shared::Face::Front,
        FaceArg::Back => agile_shared::Face::Back,
    });
    let show_events = a.events;
    let mut overrides = a.overrides.clone();
    overrides.push(format!("control.synchronous={sync}").parse()?);
    let cfg = match &a.config {
        Some(path) => EdgeConfig::load_with(path, &overrides)?,
        None => EdgeConfig::defaults_with(std::path::Path::new("(defaults)"), &overrides)?,
    };
    let model = AnchorModel::load(&cfg.perception.model, SessionSettings::default())?;
    let mut stage = PerceptionStage::new(Perception::configured(
        model,
        cell_camera(),
        &cfg.perception,
    ));
    let renderer = Arc::new(cell_renderer());
    let parts: Vec<_> = did127(DID127_SEED)?
        .into_iter()
        .filter(|p| p.split == split)
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut tally: BTreeMap<String, usize> = BTreeMap::new();
    let mut rechecked: Vec<String> = Vec::new();
    let mut ok_time = Vec::new();
    for i in 0..n {
        let d = draw_episode(&mut rng, &parts, face).context("no parts in the split")?;
        let (p, pose) = (&d, d.pose);
        let t0 = std::time::Instant::now();
        let r = run_episode(
            &Episode {
                cfg: &cfg,
                part: &d.part,
                pose,
                look: d.look.clone(),
                seed: d.seed,
                goal_yaw_rad: None,
            },
            &mut stage,
            &renderer,
        );
        let agent = match &r.agent {
            Some(Ok(())) => "placed".to_string(),
            Some(Err(e)) => e.to_string(),
            None => "running".into(),
        };
        println!(
            "{i:3} {:<8} ({:.3}, {:.3}, {:.2} rad) {:<5} {:<5} {:?}: {} | agent: {agent} | {:.1} s virtual, {} primitives, {} frames, {:.1} s wall",
            p.part.name(),
            pose.x_m,
            pose.y_m,
            pose.yaw_rad,
            if p.hard { "hard" } else { "easy" },
            format!("{:?}", pose.face),
            r.verdict.outcome,
            r.verdict.reason,
            r.log.duration_s,
            r.primitives,
            r.frames,
            t0.elapsed().as_secs_f64()
        );
        if show_events && r.verdict.outcome != Outcome::Success {
            for (t, e) in &r.events {
                println!("      {:7.3} s  {e:?}", *t as f64 / 1e9);
            }
            for rel in &r.log.releases {
                println!(
                    "      {:7.3} s  released at {:.1}° tilt, centre of mass {:+.1} mm past the edge{}",
                    rel.at_s,
                    rel.tilt_rad.to_degrees(),
                    rel.com_past_edge_m * 1000.0,
                    if rel.toppled { ": toppled over" } else { "" }
                );
            }
            if let Some(p) = r.states.last().map(|s| s.tcp_m) {
                let reach = r
                    .states
                    .iter()
                    .map(|s| s.tcp_m[0].hypot(s.tcp_m[1]))
                    .fold(0.0, f64::max);
                println!(
                    "      TCP at the end ({:.3}, {:.3}, {:.3}) m; farthest from the base axis {reach:.3} m",
                    p[0], p[1], p[2]
                );
            }
        }
        if r.events
            .iter()
            .any(|(_, e)| matches!(e, TaskEvent::Rechecking { .. }))
        {
            let won = r.verdict.outcome == Outcome::Success;
            rechecked.push(format!("{i} {} ({:?})", p.part.name(), r.verdict.outcome));
            println!(
                "      rechecked after a contradicting look{}",
                if won { "" } else { ", not won" }
            );
        }
        *tally.entry(format!("{:?}", r.verdict.outcome)).or_default() += 1;
        if r.verdict.outcome == Outcome::Success {
            ok_time.push(r.log.duration_s);
        }
    }
    println!(
        "mode: {}, inference latency: {}",
        if sync { "sync" } else { "async" },
        cfg.perception
            .virtual_latency_ms
            .map_or("measured T_inf".to_string(), |ms| format!(
                "{ms} ms (virtual)"
            ))
    );
    for (k, v) in &tally {
        println!("{k}: {v}/{n}");
    }
    println!(
        "episodes with a recheck (a look contradicting a pick-and-place): {}{}",
        rechecked.len(),
        if rechecked.is_empty() {
            String::new()
        } else {
            format!(": {}", rechecked.join(", "))
        }
    );
    if !ok_time.is_empty() {
        println!(
            "mean time of successful episodes: {:.1} s",
            ok_time.iter().sum::<f64>() / ok_time.len() as f64
        );
    }
    Ok(())
}
