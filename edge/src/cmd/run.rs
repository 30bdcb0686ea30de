//! `agile-edge run`: the agent on the configured cell in real time, served over Zenoh.

use agile_edge::bringup::Edge;
use agile_edge::net;
use agile_edge::servo::steal;
use agile_edge::servo::timing::epoch_ns;
use agile_shared::config::{BackendKind, EdgeConfig, Override};
use agile_shared::keyexpr::Topic;
use agile_shared::wire::{self, Command, RobotMode, StateMsg};
use anyhow::{bail, Context, Result};
use rand::Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};
use std::time::Duration;
use zenoh::handlers::RingChannel;

/// How long a starting edge listens for a live process holding its robot id.
const CLAIM_WAIT: Duration = Duration::from_secs(1);
/// States kept for `--auto-task`, which only looks at the newest.
const LOCAL_STATES: usize = 16;
/// Events kept for the log between two reads: far more than a task emits in a flush.
const LOCAL_EVENTS: usize = 1024;

/// Arguments of `run`.
#[derive(clap::Args)]
pub struct Args {
    /// The edge TOML file.
    #[arg(long, default_value = "configs/edge.toml")]
    config: PathBuf,
    /// Stop after this many seconds (default: run until Ctrl-C).
    #[arg(long)]
    duration_s: Option<f64>,
    /// Keep the cell busy: whenever the arm is idle, start a task on a random catalog part
    /// (through the agent's own `cmd` queryable, as a station would). For soak runs.
    #[arg(long)]
    auto_task: bool,
    /// With --auto-task on a real cell (which cannot put parts down itself): the name of the
    /// part lying on the table, tasked again whenever the arm is idle.
    #[arg(long, requires = "auto_task")]
    part: Option<String>,
    /// With --auto-task: end the run once this many tasks have ended.
    #[arg(long, requires = "auto_task")]
    max_tasks: Option<u64>,
    /// Write the whole run's control-loop statistics and message counts here as JSON.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Override a config value, validated as in the file (repeatable): `robot_id=cell-2`,
    /// `zenoh.tls.cert=/etc/agile/keys/cell-2.pem` — one config file for many cells.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<Override>,
}

/// The agent on the cell `cfg.backend.kind` names.
fn start(cfg: &EdgeConfig, path: &Path) -> Result<Edge> {
    match cfg.backend.kind {
        #[cfg(feature = "sim")]
        BackendKind::Sim => agile_edge::harness::sim_edge::start(cfg)
            .with_context(|| format!("starting from {}", path.display())),
        #[cfg(not(feature = "sim"))]
        BackendKind::Sim => bail!(
            "{}: backend.kind = \"sim\", but this agile-edge was built without the simulator \
             (cargo feature `sim`)",
            path.display()
        ),
        BackendKind::Real => {
            let rig = agile_edge::drivers::real::rig(cfg)
                .with_context(|| format!("the real cell of {}", path.display()))?;
            let u = &cfg.backend.ur;
            let recovery = agile_edge::drivers::ur::dashboard::UrRecovery::new(
                u.host.clone(),
                u.dashboard_port,
                Duration::from_secs_f64(u.timeout_s),
            );
            agile_edge::bringup::start(cfg, rig, None, Some(Box::new(recovery))).with_context(
                || {
                    format!(
                        "bringing up the cell of {} (UR {}, gripper {:?}, camera {:?} {})",
                        path.display(),
                        cfg.backend.ur.host,
                        cfg.backend.gripper.transport,
                        cfg.backend.camera.kind,
                        cfg.backend.camera.id
                    )
                },
            )
        }
    }
}

/// Runs `agile-edge run`.
pub fn run(a: &Args) -> Result<()> {
    let cfg = EdgeConfig::load_with(&a.config, &a.overrides)?;
    // The report's folder now, not after a ten-minute run.
    if let Some(dir) = a
        .report
        .as_deref()
        .and_then(Path::parent)
        .filter(|d| !d.as_os_str().is_empty())
    {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating the report folder {}", dir.display()))?;
    }
    if cfg.control.lock_memory {
        match agile_edge::servo::timing::lock_memory() {
            Ok(()) => tracing::info!("memory locked (mlockall)"),
            Err(e) => tracing::warn!("running without locked memory: {e}"),
        }
    }
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .thread_name("zenoh-io")
        .enable_all()
        .build()
        .context("starting the tokio runtime")?;
    // Joined before the cell is brought up: a second process claiming a live robot's id is
    // refused before it touches any hardware.
    let robot = cfg
        .robot()
        .map_err(|e| anyhow::anyhow!("{}: {}", e.key, e.message))?;
    let session = rt.block_on(async {
        let session = net::open(&cfg.zenoh, &robot).await?;
        net::session::claim(&session, &robot, CLAIM_WAIT).await?;
        anyhow::Ok(session)
    })?;
    let Edge {
        agent,
        link: settings,
        ..
    } = start(&cfg, &a.config)?;
    let parts = match (&settings.operator, a.auto_task) {
        (Some(op), _) => op.parts(),
        (None, false) => Vec::new(),
        (None, true) => match &a.part {
            Some(p) => vec![p.clone()],
            None => bail!(
                "--auto-task on a cell that cannot put parts down itself needs --part NAME (the \
                 part on the table)"
            ),
        },
    };
    let handle = agent.handle();
    let (end_stalls, stalls_end) = tokio::sync::watch::channel(false);
    let stalls = rt.spawn(watch_stalls(
        agent.handle(),
        cfg.control.cpu_affinity,
        stalls_end,
    ));
    let sent = rt.block_on(async {
        let (stop_tx, stop_rx) = tokio::sync::watch::channel(false);
        let server = {
            let session = session.clone();
            tokio::spawn(async move { net::serve(&session, handle, settings, stop_rx).await })
        };
        // Ctrl-C or SIGTERM ends the run cleanly (its report written), with or without a
        // duration.
        let events = {
            let (session, robot) = (session.clone(), robot.clone());
            tokio::spawn(async move { log_events(&session, &robot).await })
        };
        let stopper = agile_shared::cli::until_stopped(a.duration_s);
        if a.auto_task {
            tokio::select! {
                _ = stopper => {},
                r = auto_tasks(&session, &robot, &parts, cfg.task.goal_xy_m, cfg.backend.sim_seed, a.max_tasks) => r?,
            }
        } else {
            stopper.await;
        }
        events.abort();
        let _ = stop_tx.send(true);
        let sent = server.await.context("the zenoh link task")??;
        if let Err(e) = session.close().await {
            tracing::warn!("closing the zenoh session: {e}");
        }
        anyhow::Ok(sent)
    })?;
    // Before the control thread stops, so that its last window counts.
    let _ = end_stalls.send(true);
    let stalls = rt.block_on(stalls).context("the stall watch task")?;
    let stopped = agent.shutdown();
    let total = stopped.control;
    for e in &stopped.stop_errors {
        eprintln!("warning: {}", agile_shared::error_chain::one_line(e));
    }
    if let Some(t) = &total {
        println!(
            "control loop over the run: {} cycles at {} Hz, period error p50 {:.0} µs, p99 {:.0} µs, \
             max {:.0} µs, {} deadline misses",
            t.cycles,
            t.rate_hz,
            t.period_error_p50_us,
            t.period_error_p99_us,
            t.period_error_max_us,
            t.deadline_misses
        );
    }
    println!(
        "late windows (worst wake-up > {:.0} µs): {} of {}, {} of them with steal on {} \
         (windows with steal: {}; steal over the run {:.0} ms){}",
        steal::LATE_US,
        stalls.late,
        stalls.windows,
        stalls.late_with_steal,
        stalls.cpu,
        stalls.windows_with_steal,
        stalls.steal_ms,
        stalls.steal_lift().map_or(String::new(), |lift| format!(
            "; a late window is {lift:.1}× as likely as any to have steal"
        ))
    );
    println!("published: {sent:?}");
    if let Some(path) = &a.report {
        let json = serde_json::json!({
            "control": total,
            "published": sent,
            "stalls": stalls,
            "steal_lift": stalls.steal_lift(),
        });
        std::fs::write(path, serde_json::to_vec_pretty(&json)?)
            .with_context(|| format!("writing the report {}", path.display()))?;
    }
    Ok(())
}

/// Starts a task on a random part whenever the robot has been idle a second, through its `cmd`
/// queryable — after opening the gripper and homing the arm, as an operator would.
async fn auto_tasks(
    session: &zenoh::Session,
    robot: &agile_shared::keyexpr::RobotId,
    parts: &[String],
    goal_xy_m: [f64; 2],
    seed: u64,
    max_tasks: Option<u64>,
) -> Result<()> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    let mut started = 0u64;
    // Our own session's publisher delivers to this subscriber inside its `put`: a FIFO that
    // fills while we await a reply (or sleep) would block the link's put, and with it the
    // answer we await. Only the newest states matter here.
    let states = session
        .declare_subscriber(robot.key(Topic::State))
        .with(RingChannel::new(LOCAL_STATES))
        .await
        .map_err(|e| anyhow::anyhow!("subscribing to our own state: {e}"))?;
    let mut idle_since: Option<u64> = None;
    let mut homed = false;
    // States stamped before this (ns since the epoch) were queued before our last request.
    let mut fresh_after = 0u64;
    loop {
        let sample = states
            .recv_async()
            .await
            .map_err(|e| anyhow::anyhow!("state subscription ended: {e}"))?;
        let Ok(st) = wire::decode::<StateMsg>(&sample.payload().to_bytes()) else {
            continue;
        };
        if st.header.stamp_ns < fresh_after {
            continue;
        }
        if st.mode != RobotMode::Idle {
            idle_since = None;
            continue;
        }
        // A second of idle lets a released part settle before the next one is loaded.
        let since = *idle_since.get_or_insert(st.header.stamp_ns);
        if st.header.stamp_ns.saturating_sub(since) < 1_000_000_000 {
            continue;
        }
        idle_since = None;
        fresh_after = epoch_ns() + 100_000_000;
        // Idle for a second after the last task: it has ended.
        if max_tasks.is_some_and(|m| started >= m) {
            tracing::info!("auto task: {started} tasks ended");
            return Ok(());
        }
        if !homed {
            // The simulated operator first frees whatever a failed task left in the fingers,
            // then jogs the arm home; the next idle second starts the task.
            let reply = query(session, robot, Command::OpenGripper).await?;
            if !reply.ok {
                tracing::warn!("auto task: open gripper refused: {}", reply.detail);
                continue;
            }
            // The fingers open fully in under a second; what they let go of settles meanwhile.
            tokio::time::sleep(Duration::from_millis(1500)).await;
            let reply = query(session, robot, Command::Home).await?;
            if !reply.ok {
                tracing::warn!("auto task: home refused: {}", reply.detail);
            }
            homed = true;
            fresh_after = epoch_ns() + 100_000_000;
            continue;
        }
        homed = false;
        let part = parts[rng.gen_range(0..parts.len())].clone();
        let command = Command::StartTask {
            part: part.clone(),
            goal_xy_m,
            goal_yaw_rad: 0.0,
            place_face: None,
        };
        let reply = query(session, robot, command).await?;
        tracing::info!("auto task on {part}: {}", reply.detail);
        if reply.ok {
            started += 1;
        }
        fresh_after = epoch_ns() + 100_000_000;
    }
}

/// Logs the agent's task outcomes and faults as they are published, so a run's log says how
/// each task ended and why.
async fn log_events(session: &zenoh::Session, robot: &agile_shared::keyexpr::RobotId) {
    // A ring, not a FIFO, for the reason in `auto_tasks`: a log that falls behind loses lines
    // (counted through `seq`), never the link.
    let Ok(events) = session
        .declare_subscriber(robot.key(Topic::Event))
        .with(RingChannel::new(LOCAL_EVENTS))
        .await
    else {
        tracing::warn!("not subscribed to our own events: outcomes will not be logged");
        return;
    };
    let mut next_seq: Option<u64> = None;
    while let Ok(sample) = events.recv_async().await {
        let Ok(msg) = wire::decode::<wire::EventMsg>(&sample.payload().to_bytes()) else {
            continue;
        };
        if let Some(n) = next_seq.filter(|n| msg.header.seq > *n) {
            tracing::warn!(
                "{} events were not logged (the log fell behind)",
                msg.header.seq - n
            );
        }
        next_seq = Some(msg.header.seq + 1);
        match msg.event {
            wire::EventKind::Outcome {
                task_id,
                outcome,
                duration_s,
            } => tracing::info!("task {task_id}: {outcome} after {duration_s:.1} s"),
            wire::EventKind::Fault { code, detail } => {
                tracing::warn!("fault {code}: {detail}")
            }
            _ => {}
        }
    }
}

/// Sets each control window's worst wake-up beside the steal taken meanwhile, until `end`
/// turns true (docs/control-timing.md). A machine without steal accounting gets an empty report
/// and one warning.
async fn watch_stalls(
    agent: agile_edge::agent::realtime::AgentHandle,
    cpu: Option<usize>,
    mut end: tokio::sync::watch::Receiver<bool>,
) -> steal::StallReport {
    let mut report = steal::StallReport::new(cpu);
    let mut last = match steal::read_ms(cpu) {
        Ok(ms) => ms,
        Err(e) => {
            tracing::warn!("no steal beside the control windows: {e}");
            return report;
        }
    };
    let start = std::time::Instant::now();
    let mut cycles = agent.shared().control.load().cycles;
    // A window closes every second; a 20 ms look keeps steal within one period of its window.
    let mut tick = tokio::time::interval(Duration::from_millis(20));
    loop {
        tokio::select! {
            _ = tick.tick() => {}
            _ = end.changed() => return report,
        }
        let window = agent.shared().control.load();
        if window.cycles == cycles {
            continue;
        }
        cycles = window.cycles;
        let Ok(now) = steal::read_ms(cpu) else {
            continue;
        };
        report.add(steal::Window {
            at_s: start.elapsed().as_secs_f64(),
            max_late_us: window.period_error_max_us,
            steal_ms: now - last,
        });
        last = now;
    }
}

/// One request to the robot's `cmd` queryable, and its reply.
async fn query(
    session: &zenoh::Session,
    robot: &agile_shared::keyexpr::RobotId,
    command: Command,
) -> Result<wire::CmdReply> {
    Ok(net::client::command(session, robot, command, Duration::from_secs(2)).await?)
}
