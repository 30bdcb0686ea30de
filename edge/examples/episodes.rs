//! Closed-loop episodes in virtual time on DID-127-sim parts: the real ONNX model on rendered
//! frames, the agent's two streams, the simulated arm, gripper and contact model, and the
//! judge's verdict per episode.
//!
//! `cargo run -p agile-edge --example episodes -- [EPISODES] [SEED] [sync|async] [SPLIT] [FACE]`
//! (defaults: 20 episodes, seed 1, async, held_out, any face; FACE = front|back forces the face
//! up at the start). Prints one line per episode and a summary; with `EPISODE_EVENTS=1` also
//! every event of failed episodes; `VIRTUAL_LATENCY_MS=100` delivers every inference that late
//! (an emulated slower accelerator, `perception.virtual_latency_ms`); `RIM_ANCHOR=model` takes
//! Back anchors from the model's pixel (`perception.rim_anchor`), `FRONT_ANCHOR=model` Front
//! anchors (`perception.front_anchor`); `MODEL=path.onnx` runs another
//! model than the shipped one; `RECHECK=off` believes a look contradicting a pick-and-place at
//! once (`task.recheck`); `FACE_VIEWS=1` decides Front/Back on the frame alone (default 4 mirrored views)
//! (`perception.face_views`).

use agile_edge::agent::perception_stream::PerceptionStage;
use agile_edge::agent::virtual_time::{run_episode, Episode};
use agile_edge::agent::TaskEvent;
use agile_edge::perception::{AnchorModel, Perception, SessionSettings};
use agile_shared::config::EdgeConfig;
use agile_sim::catalog::{did127, Split, DID127_SEED};
use agile_sim::judge::Outcome;
use agile_sim::render::Look;
use agile_sim::scene::{cell_camera, cell_renderer, random_pose};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::sync::Arc;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let n: usize = args.first().map_or(Ok(20), |s| s.parse())?;
    let seed: u64 = args.get(1).map_or(Ok(1), |s| s.parse())?;
    let sync = args.get(2).is_some_and(|s| s == "sync");
    let split = match args.get(3).map(String::as_str) {
        Some("train") => Split::Train,
        _ => Split::HeldOut,
    };
    let face = match args.get(4).map(String::as_str) {
        Some("front") => Some(agile_shared::Face::Front),
        Some("back") => Some(agile_shared::Face::Back),
        _ => None,
    };
    let show_events = std::env::var_os("EPISODE_EVENTS").is_some();
    let mut cfg = EdgeConfig::default();
    cfg.control.synchronous = sync;
    if let Some(ms) = std::env::var_os("VIRTUAL_LATENCY_MS") {
        let ms: f64 = ms.to_string_lossy().parse()?;
        cfg.perception.virtual_latency_ms = Some(ms);
    }
    if let Some(v) = std::env::var_os("FACE_VIEWS") {
        cfg.perception.face_views = v.to_string_lossy().parse()?;
    }
    if let Some(rim) = std::env::var_os("RIM_ANCHOR") {
        cfg.perception.rim_anchor =
            serde_json::from_value(serde_json::Value::String(rim.to_string_lossy().into()))
                .map_err(|e| anyhow::anyhow!("RIM_ANCHOR must be model, outline or snap: {e}"))?;
    }
    if let Some(front) = std::env::var_os("FRONT_ANCHOR") {
        cfg.perception.front_anchor =
            serde_json::from_value(serde_json::Value::String(front.to_string_lossy().into()))
                .map_err(|e| anyhow::anyhow!("FRONT_ANCHOR must be model or centroid: {e}"))?;
    }
    if std::env::var_os("RECHECK").is_some_and(|v| v == "off") {
        cfg.task.recheck = false;
    }
    if let Some(model) = std::env::var_os("MODEL") {
        cfg.perception.model = model.into();
    }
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
        let p = &parts[rng.gen_range(0..parts.len())];
        let pose = random_pose(&mut rng, face);
        let look = Look::randomized(&mut rng);
        let t0 = std::time::Instant::now();
        let r = run_episode(
            &Episode {
                cfg: &cfg,
                part: &p.part,
                pose,
                look,
                seed: rng.gen(),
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
            if p.is_hard() { "hard" } else { "easy" },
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
            if let Some(p) = r.tcp_path_m.last() {
                let reach = r
                    .tcp_path_m
                    .iter()
                    .map(|p| p[0].hypot(p[1]))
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
