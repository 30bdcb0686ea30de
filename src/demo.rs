//! `agile demo`: a station and a simulated edge agent as separate Zenoh peers on loopback TCP
//! (no multicast), a batch of rectification tasks on sample parts with both faces up (so both
//! primitives run), the session recorded to MCAP with its Rerun dashboard as `.rrd`, and a
//! summary table. Infrastructure failures exit non-zero; a failed episode is a result.

use agile_edge::harness::sim_edge;
use agile_edge::net;
use agile_edge::servo::timing::epoch_ns;
use agile_shared::config::{EdgeConfig, RerunMode, StationConfig, ZenohConfig};
use agile_shared::keyexpr::{RobotId, Topic};
use agile_shared::wire::{self, CmdReply, Command, EventKind, EventMsg, MetricsMsg, StateMsg};
use agile_shared::Face;
use agile_sim::catalog::{did127, Split, DID127_SEED};
use anyhow::{bail, Context, Result};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// The yaw every demo task asks for: the part's major axis along the base's x (rad).
const GOAL_YAW_RAD: f64 = 0.0;

/// Arguments of `agile demo`.
#[derive(clap::Args)]
pub struct Args {
    /// Output folder: recordings (MCAP + .rrd) and summary.json.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// Episodes (faces alternate Front, Back, …).
    #[arg(long, default_value_t = 4)]
    episodes: usize,
    /// The anchor model the edge starts with.
    #[arg(long, default_value = "models/anchor-base.onnx")]
    model: PathBuf,
    /// Seed of the part choice and the simulated cell.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Give up on an episode after this long (s).
    #[arg(long, default_value_t = 90.0)]
    episode_timeout_s: f64,
    /// Run the episodes on your own part(s) instead of catalog parts: a part TOML file (or a
    /// glob), repeatable. The simulated cell loads them as `backend.parts`.
    #[arg(long = "part-file")]
    part_files: Vec<String>,
    /// Also stream the dashboard live to a Rerun viewer at this address
    /// (e.g. rerun+http://127.0.0.1:9876/proxy).
    #[arg(long)]
    rerun_grpc: Option<String>,
}

/// One episode's result.
#[derive(Debug, Clone, serde::Serialize)]
struct Episode {
    part: String,
    split: &'static str,
    face: Face,
    primitives: Vec<String>,
    /// What the agent claimed (its outcome event).
    outcome: String,
    /// The judge's verdict on the same episode (the simulated cell's fixed criteria).
    judge: String,
    /// The judge's reason.
    judge_reason: String,
    time_s: f64,
}

fn free_port() -> Result<u16> {
    let l = std::net::TcpListener::bind("127.0.0.1:0").context("finding a free loopback port")?;
    Ok(l.local_addr()?.port())
}

fn peer(listen: Vec<String>, connect: Vec<String>) -> ZenohConfig {
    ZenohConfig {
        listen,
        connect,
        multicast_scouting: false,
        ..ZenohConfig::default()
    }
}

pub fn run(a: &Args) -> Result<()> {
    if a.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let port = free_port()?;
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut edge_cfg = EdgeConfig {
        robot_id: "demo-1".into(),
        zenoh: peer(vec![endpoint.clone()], Vec::new()),
        ..EdgeConfig::default()
    };
    edge_cfg.perception.model = a.model.clone();
    edge_cfg.backend.sim_seed = a.seed;
    edge_cfg.backend.parts = a.part_files.clone();
    // One process holds the station too: its memory need not be pinned.
    edge_cfg.control.lock_memory = false;
    // Depth beside each colour frame, so that the recording replays through another model
    // (`agile-station replay F.mcap --model V`).
    edge_cfg.telemetry.camera_depth = true;
    edge_cfg
        .validate()
        .map_err(|e| anyhow::anyhow!("edge config {}: {}", e.key, e.message))?;
    let recordings = a.out.join("recordings");
    let mut station_cfg = StationConfig {
        zenoh: peer(Vec::new(), vec![endpoint.clone()]),
        ..StationConfig::default()
    };
    station_cfg.recorder.dir = recordings.clone();
    station_cfg.rerun.rrd_dir = recordings.clone();
    station_cfg.rerun.mode = RerunMode::Save;
    if let Some(url) = &a.rerun_grpc {
        station_cfg.rerun.mode = RerunMode::Both;
        station_cfg.rerun.grpc_url = url.clone();
    }
    station_cfg
        .validate()
        .map_err(|e| anyhow::anyhow!("station config {}: {}", e.key, e.message))?;
    let episodes_plan = if a.part_files.is_empty() {
        plan(a.episodes, a.seed)?
    } else {
        user_plan(a.episodes, &a.part_files)?
    };

    let (edge, judge) = sim_edge::start_judged(&edge_cfg).context("starting the simulated edge")?;
    let robot = edge.link.robot.clone();
    let handle = edge.agent.handle();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("starting the tokio runtime")?;
    let t0 = Instant::now();
    let (episodes, metrics, recorded) = rt.block_on(async {
        let edge_session = net::open(&edge_cfg.zenoh, &robot)
            .await
            .context("the edge's zenoh peer")?;
        let (edge_stop, edge_rx) = tokio::sync::watch::channel(false);
        let link = edge.link;
        let edge_task = {
            let s = edge_session.clone();
            tokio::spawn(async move { net::serve(&s, handle, link, edge_rx).await })
        };
        let (station_stop, station_rx) = tokio::sync::watch::channel(false);
        let station_task = {
            let cfg = station_cfg.clone();
            tokio::spawn(async move { agile_station::serve::serve(&cfg, station_rx).await })
        };
        let op = agile_station::serve::zenoh_config(&station_cfg.zenoh)?;
        let op = zenoh::open(op)
            .await
            .map_err(|e| anyhow::anyhow!("the operator's zenoh peer: {e}"))?;
        let run = operate(
            &op,
            &robot,
            &episodes_plan,
            a,
            edge_cfg.task.goal_xy_m,
            &judge,
        )
        .await;
        // Stop the edge first: its token goes, the station closes the session after its grace.
        let _ = edge_stop.send(true);
        let sent = edge_task.await.context("the edge link task")?;
        if let Err(e) = edge_session.close().await {
            tracing::warn!("closing the edge's zenoh session: {e}");
        }
        tokio::time::sleep(Duration::from_millis(1500)).await;
        let _ = station_stop.send(true);
        let recorded = station_task.await.context("the station task")??;
        if let Err(e) = op.close().await {
            tracing::warn!("closing the operator's zenoh session: {e}");
        }
        let sent = sent.context("the edge link")?;
        tracing::info!("edge published {sent:?}");
        let (episodes, metrics) = run?;
        anyhow::Ok((episodes, metrics, recorded))
    })?;
    let stopped = edge.agent.shutdown();
    for e in &stopped.stop_errors {
        tracing::warn!("{}", agile_shared::error_chain::one_line(e));
    }
    let total = stopped.control;

    println!(
        "\n{:<3} {:<8} {:<9} {:<6} {:<24} {:<16} {:<16} {:>7}",
        "#", "part", "split", "face", "primitives", "outcome (agent)", "judge", "time s"
    );
    for (i, e) in episodes.iter().enumerate() {
        println!(
            "{:<3} {:<8} {:<9} {:<6} {:<24} {:<16} {:<16} {:>7.1}",
            i + 1,
            e.part,
            e.split,
            format!("{:?}", e.face),
            e.primitives.join(" → "),
            e.outcome,
            e.judge,
            e.time_s
        );
        if e.judge != "success" {
            println!("    judge: {}", e.judge_reason);
        }
    }
    let ok = episodes.iter().filter(|e| e.judge == "success").count();
    let claimed = episodes.iter().filter(|e| e.outcome == "success").count();
    println!(
        "\n{ok}/{} succeeded by the judge (the agent claimed {claimed}) in {:.0} s of wall time",
        episodes.len(),
        t0.elapsed().as_secs_f64()
    );
    if let Some(t) = &total {
        println!(
            "control loop over the run: {} cycles at {} Hz, period error p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs, {} deadline misses",
            t.cycles, t.rate_hz, t.period_error_p50_us, t.period_error_p99_us, t.period_error_max_us, t.deadline_misses
        );
    }
    if let Some(m) = &metrics {
        println!(
            "perception (last second): T_inf p50 {:.1} ms, p99 {:.1} ms; {} frames, {} sync rejections; model {}",
            m.perception.t_inf_p50_ms,
            m.perception.t_inf_p99_ms,
            m.perception.frames,
            m.perception.sync_rejections,
            m.model_version
        );
    }
    for r in &recorded {
        let n: u64 = r.mcap.messages.values().sum();
        let gaps: u64 = r.mcap.gaps.values().sum();
        println!(
            "recorded {} ({n} messages, {gaps} lost){}",
            r.mcap.path.display(),
            r.rrd
                .as_ref()
                .map_or(String::new(), |p| format!(" and {}", p.display()))
        );
    }
    if recorded.is_empty() {
        bail!("the station recorded no session");
    }
    let summary = serde_json::json!({
        "episodes": episodes,
        "control": total,
        "metrics": metrics,
        "recordings": recorded.iter().map(|r| serde_json::json!({
            "mcap": r.mcap.path,
            "rrd": r.rrd,
            "messages": r.mcap.messages,
            "gaps": r.mcap.gaps,
        })).collect::<Vec<_>>(),
    });
    let path = a.out.join("summary.json");
    std::fs::write(&path, serde_json::to_vec_pretty(&summary)?)
        .with_context(|| format!("writing {}", path.display()))?;
    println!(
        "summary: {}\nopen the dashboard with `rerun <the .rrd>` (pip install rerun-sdk==0.36.3), the MCAP in Foxglove",
        path.display()
    );
    Ok(())
}

/// Easy catalog parts in a seeded order, faces alternating from Front.
fn plan(n: usize, seed: u64) -> Result<Vec<(String, &'static str, Face)>> {
    let mut easy: Vec<_> = did127(DID127_SEED)
        .context("building the DID-127-sim catalog")?
        .into_iter()
        .filter(|p| p.hard.is_empty())
        .collect();
    easy.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(seed));
    Ok((0..n)
        .map(|i| {
            let p = &easy[i % easy.len()];
            let split = match p.split {
                Split::Train => "train",
                Split::HeldOut => "held-out",
            };
            let face = if i % 2 == 0 { Face::Front } else { Face::Back };
            (p.part.name().to_string(), split, face)
        })
        .collect())
}

/// The user's parts in turn, faces alternating from Front.
fn user_plan(n: usize, patterns: &[String]) -> Result<Vec<(String, &'static str, Face)>> {
    let names = agile_sim::part_files::load_beside_catalog(patterns)
        .context("--part-file")?
        .names();
    if names.is_empty() {
        bail!("--part-file {}: no part file matched", patterns.join(", "));
    }
    Ok((0..n)
        .map(|i| {
            let face = if i % 2 == 0 { Face::Front } else { Face::Back };
            (names[i % names.len()].clone(), "user", face)
        })
        .collect())
}

async fn query(op: &zenoh::Session, robot: &RobotId, c: Command) -> Result<CmdReply> {
    Ok(net::client::command(op, robot, c, Duration::from_secs(5)).await?)
}

/// Sends the arm home and waits until it is idle again (at most 60 s).
async fn home(op: &zenoh::Session, robot: &RobotId) -> Result<()> {
    // A ring: a FIFO that filled while the query below awaits its reply would hold up this
    // session's receiving, the reply included (at 500 Hz, 256 states are half a second).
    let states = op
        .declare_subscriber(robot.key(Topic::State))
        .with(zenoh::handlers::RingChannel::new(16))
        .await
        .map_err(|e| anyhow::anyhow!("subscribing: {e}"))?;
    let r = query(op, robot, Command::Home).await?;
    if !r.ok {
        tracing::warn!("home refused: {}", r.detail);
        return Ok(());
    }
    // The request acts within a control period; states stamped after this show its effect.
    let after = epoch_ns() + 200_000_000;
    let idle = tokio::time::timeout(Duration::from_secs(60), async {
        loop {
            let s = states
                .recv_async()
                .await
                .map_err(|e| anyhow::anyhow!("state subscription: {e}"))?;
            let Ok(st) = wire::decode::<StateMsg>(&s.payload().to_bytes()) else {
                continue;
            };
            if st.header.stamp_ns > after && st.mode == agile_shared::wire::RobotMode::Idle {
                return anyhow::Ok(());
            }
        }
    })
    .await;
    match idle {
        Ok(r) => r,
        Err(_) => {
            tracing::warn!("{robot} did not come to rest at home within 60 s");
            Ok(())
        }
    }
}

/// Runs the episodes as an operator at the station would; returns them with the latest metrics.
async fn operate(
    op: &zenoh::Session,
    robot: &RobotId,
    plan: &[(String, &'static str, Face)],
    a: &Args,
    goal_xy_m: [f64; 2],
    judge: &sim_edge::SimJudge,
) -> Result<(Vec<Episode>, Option<MetricsMsg>)> {
    let z = |e: zenoh::Error| anyhow::anyhow!("subscribing: {e}");
    let states = op
        .declare_subscriber(robot.key(Topic::State))
        .await
        .map_err(z)?;
    let events = op
        .declare_subscriber(robot.key(Topic::Event))
        .await
        .map_err(z)?;
    let metrics = op
        .declare_subscriber(robot.key(Topic::Metrics))
        .await
        .map_err(z)?;
    // The edge is up when its state stream reaches us.
    let first = tokio::time::timeout(Duration::from_secs(20), async {
        loop {
            let s = states
                .recv_async()
                .await
                .map_err(|e| anyhow::anyhow!("state subscription: {e}"))?;
            if wire::decode::<StateMsg>(&s.payload().to_bytes()).is_ok() {
                return anyhow::Ok(());
            }
        }
    })
    .await;
    match first {
        Ok(Ok(())) => {}
        _ => bail!("no state from {robot} within 20 s: the edge did not come up"),
    }
    drop(states);
    let mut out = Vec::new();
    let mut last_metrics = None;
    let progress = indicatif::ProgressBar::new(plan.len() as u64);
    progress.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} episodes {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    for (part, split, face) in plan {
        progress.set_message(format!("{part} {face:?} up"));
        // The simulated operator frees whatever a failed task left in the fingers.
        let r = query(op, robot, Command::OpenGripper).await?;
        if !r.ok {
            tracing::warn!("open gripper refused: {}", r.detail);
        }
        tokio::time::sleep(Duration::from_millis(1500)).await;
        // …and jogs the arm home, so every episode starts where the first did.
        home(op, robot).await?;
        while events.try_recv().ok().flatten().is_some() {}
        let r = query(
            op,
            robot,
            Command::StartTask {
                part: part.clone(),
                goal_xy_m,
                goal_yaw_rad: GOAL_YAW_RAD,
                place_face: Some(*face),
            },
        )
        .await?;
        let started = Instant::now();
        if !r.ok {
            bail!("{robot} refused the task on {part}: {}", r.detail);
        }
        let mut ep = Episode {
            part: part.clone(),
            split,
            face: *face,
            primitives: Vec::new(),
            outcome: String::new(),
            judge: String::new(),
            judge_reason: String::new(),
            time_s: 0.0,
        };
        let mut task_id = None;
        let deadline = started + Duration::from_secs_f64(a.episode_timeout_s.max(1.0));
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let next = tokio::time::timeout(left, events.recv_async()).await;
            let Ok(Ok(s)) = next else {
                ep.outcome = "timeout".into();
                ep.time_s = started.elapsed().as_secs_f64();
                let _ = query(op, robot, Command::Stop).await;
                break;
            };
            let Ok(e) = wire::decode::<EventMsg>(&s.payload().to_bytes()) else {
                continue;
            };
            match e.event {
                EventKind::TaskStarted { task_id: id, .. } => task_id = Some(id),
                EventKind::Phase {
                    task_id: id,
                    primitive,
                    phase,
                } if Some(id) == task_id && phase == "start" => ep.primitives.push(primitive),
                EventKind::Outcome {
                    task_id: id,
                    outcome,
                    duration_s,
                } if Some(id) == task_id => {
                    ep.outcome = outcome;
                    ep.time_s = duration_s;
                    break;
                }
                _ => {}
            }
        }
        // The judge reads the world once a released part has settled, as in virtual time.
        tokio::time::sleep(Duration::from_millis(500)).await;
        let v = judge.verdict(goal_xy_m, Some(GOAL_YAW_RAD));
        ep.judge = v.outcome.name().to_string();
        ep.judge_reason = v.reason;
        while let Ok(Some(m)) = metrics.try_recv() {
            if let Ok(m) = wire::decode::<MetricsMsg>(&m.payload().to_bytes()) {
                last_metrics = Some(m);
            }
        }
        // One line per episode, above the bar (or alone where there is no terminal).
        let line = format!(
            "episode {}/{}: {} {:?} up, {} → {} in {:.1} s (judge: {})",
            out.len() + 1,
            plan.len(),
            ep.part,
            ep.face,
            ep.primitives.join(" + "),
            ep.outcome,
            ep.time_s,
            ep.judge
        );
        if progress.is_hidden() {
            eprintln!("{line}");
        } else {
            progress.println(line);
        }
        out.push(ep);
        progress.inc(1);
    }
    progress.finish_and_clear();
    Ok((out, last_metrics))
}
