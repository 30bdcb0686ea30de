//! `agile bench`: the paper's evaluation as one command. Every part of a set × K episodes ×
//! each row, in virtual time with the real ONNX model on rendered frames, judged by the fixed
//! criteria; `episodes.csv` (written as episodes finish, so Ctrl-C keeps what finished),
//! `bench.md` (the tables), `bench.json` and PNG plots. Parts run in parallel over `--jobs`
//! worker threads, each with its own perception sessions, sharing one renderer. `--table iv`
//! runs the paper's Table IV instead: few-shot adaptation on parts the generator never drew
//! ([`fewshot`]).

mod episode;
mod fewshot;
mod parts;
mod plots;
mod rows;
mod summary;

use agile_edge::agent::perception_stream::PerceptionStage;
use agile_edge::perception::{AnchorModel, Perception, SessionSettings};
use agile_shared::config::{EdgeConfig, Override};
use agile_sim::scene::{cell_camera, cell_renderer};
use anyhow::{bail, Context};
use episode::{DrawSpec, Record, RowRig, CSV_HEADER};
use rows::Row;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{mpsc, Arc};

/// The bench seed unless `--seed` says otherwise: not a seed the agent was developed on
/// (docs/metrics.md lists those).
pub const DEFAULT_SEED: u64 = 20_261_221;

/// `agile bench`.
#[derive(clap::Args)]
pub struct Args {
    /// Which table: `ii` (success, time, collisions, jerk, jitter per row) or `iv` (few-shot
    /// adaptation: shots captured from the simulated cell, adapted, deployed, measured and run).
    #[arg(long, default_value = "ii")]
    table: Table,
    /// `did127` (all 127 DID-127-sim parts), `held-out`, `train`, or a folder of part TOML
    /// files. Table II: a bad file is named and left out, the rest run; default did127.
    /// Table IV: a bad file stops the bench, as it stops the cell; default configs/parts/real.
    #[arg(long)]
    parts: Option<String>,
    /// Episodes per part (each its own start pose, face and look from the seed).
    #[arg(long, default_value_t = 5)]
    episodes_per_part: usize,
    /// The bench seed: with a part's name and the episode's index it fixes the episode.
    #[arg(long, default_value_t = DEFAULT_SEED)]
    seed: u64,
    /// Table II's rows, comma-separated: agile, sync, sync-nominal, sync-125ms, sync-245ms,
    /// sync-835ms, center, direct, choose (default agile,sync).
    #[arg(long, value_delimiter = ',')]
    rows: Vec<Row>,
    /// Table IV's shot counts, comma-separated: the base is adapted on the first N shots of
    /// each part's capture session, for each N.
    #[arg(long, value_delimiter = ',', default_value = "1,5,10")]
    shots: Vec<usize>,
    /// Worker threads (default: the cores available).
    #[arg(long)]
    jobs: Option<usize>,
    /// Only these parts (comma-separated names): with `--episode`, one episode alone.
    #[arg(long, value_delimiter = ',')]
    only: Vec<String>,
    /// Only this episode index of each part (0-based; `--episodes-per-part` is then not used).
    #[arg(long)]
    episode: Option<usize>,
    /// An edge config to start every row from (default: the built-in defaults).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Override a config value for every row (the row's own values still apply after).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<Override>,
    /// Output folder (refused if it exists, unless --force).
    #[arg(long)]
    out: PathBuf,
    /// Write into an output folder that exists (its bench files are replaced).
    #[arg(long)]
    force: bool,
    /// Accept any yaw: tasks ask for no goal yaw (the bench's runs before goal yaw existed).
    /// By default each task asks for a yaw of the part's major axis, drawn with its start,
    /// and the judge checks it on parts whose outline has one.
    #[arg(long)]
    any_yaw: bool,
}

/// Which of the paper's tables a bench measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Table {
    /// Table II: the rows' closed-loop figures.
    Ii,
    /// Table IV: few-shot adaptation.
    Iv,
}

/// One episode to run.
#[derive(Clone, Copy)]
struct Job {
    row: Row,
    part: usize,
    k: usize,
}

/// Runs the bench.
pub fn run(a: &Args) -> anyhow::Result<()> {
    if a.episodes_per_part == 0 {
        bail!("--episodes-per-part must be at least 1");
    }
    if a.table == Table::Iv {
        return fewshot::run(a);
    }
    let t0 = std::time::Instant::now();
    let jobs = jobs(a)?;
    let mut rows = if a.rows.is_empty() {
        vec![Row::Agile, Row::Sync]
    } else {
        a.rows.clone()
    };
    rows.sort();
    rows.dedup();
    let configs = row_configs(a, &rows)?;
    let parts_arg = a.parts.as_deref().unwrap_or("did127");
    let (mut parts, skipped) = parts::load(parts_arg)?;
    for s in &skipped {
        eprintln!("left out {}: {}", s.file, s.why);
    }
    keep_only(&mut parts, &a.only, parts_arg)?;
    prepare_out(&a.out, a.force)?;

    let ks: Vec<usize> = match a.episode {
        Some(k) => vec![k],
        None => (0..a.episodes_per_part).collect(),
    };
    // Episode index outermost: a run cut short has covered every part and row about evenly.
    let plan: Vec<Job> = ks
        .iter()
        .flat_map(|&k| {
            let rows = &rows;
            (0..parts.len()).flat_map(move |part| rows.iter().map(move |&row| Job { row, part, k }))
        })
        .collect();
    let stop = Arc::new(AtomicBool::new(false));
    watch_ctrl_c(stop.clone());
    let spec = DrawSpec {
        seed: a.seed,
        goal_yaw: !a.any_yaw,
    };
    let records = execute(&plan, &parts, &configs, spec, jobs, &stop, &a.out)?;
    let interrupted = records.len() < plan.len();

    let setup = summary::Setup {
        command: std::env::args().collect::<Vec<_>>().join(" "),
        date: agile_station::utc::date(agile_station::utc::now_unix_s()),
        seed: a.seed,
        goal_yaw: !a.any_yaw,
        parts: parts_arg.to_string(),
        part_count: parts.len(),
        episodes_per_part: ks.len(),
        jobs,
        skipped: skipped
            .iter()
            .map(|s| format!("{}: {}", s.file, s.why))
            .collect(),
        interrupted,
        planned: plan.len(),
        wall_s: t0.elapsed().as_secs_f64(),
    };
    let summaries: Vec<summary::RowSummary> = rows
        .iter()
        .map(|&r| summary::summarise(r, &records))
        .collect();
    let md = summary::markdown(&setup, &summaries);
    write_file(&a.out.join("bench.md"), md.as_bytes())?;
    let json = summary::BenchJson {
        setup: &setup,
        criteria: agile_sim::judge::CRITERIA,
        rows: &summaries,
        episodes: &records,
    };
    let json = serde_json::to_vec_pretty(&json).context("serialising bench.json")?;
    write_file(&a.out.join("bench.json"), &json)?;
    let pngs = plots::write_all(&a.out, &summaries, &records)?;
    println!("{md}");
    println!(
        "{} episodes in {:.0} s ({:.3} episodes/s, {jobs} jobs); wrote {}: bench.md, bench.json, episodes.csv, {}",
        records.len(),
        setup.wall_s,
        records.len() as f64 / setup.wall_s.max(1e-9),
        a.out.display(),
        pngs.join(", ")
    );
    if interrupted {
        println!(
            "interrupted: {} of {} episodes ran; the files cover those",
            records.len(),
            plan.len()
        );
    }
    Ok(())
}

/// `--jobs`, or the cores available.
fn jobs(a: &Args) -> anyhow::Result<usize> {
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    if jobs == 0 {
        bail!("--jobs must be at least 1");
    }
    Ok(jobs)
}

/// Keeps the parts `only` names (all when it names none); a name not in the set is refused.
fn keep_only(parts: &mut Vec<parts::BenchPart>, only: &[String], set: &str) -> anyhow::Result<()> {
    if only.is_empty() {
        return Ok(());
    }
    for name in only {
        if !parts.iter().any(|p| &p.name == name) {
            bail!("--only {name}: no such part in `{set}`");
        }
    }
    parts.retain(|p| only.contains(&p.name));
    Ok(())
}

/// Each row's config: the base (file or defaults), the user's overrides, then the row's.
fn row_configs(a: &Args, rows: &[Row]) -> anyhow::Result<HashMap<Row, EdgeConfig>> {
    rows.iter()
        .map(|&row| {
            let mut o = a.overrides.clone();
            o.extend(row.overrides());
            let cfg = match &a.config {
                Some(path) => EdgeConfig::load_with(path, &o),
                None => EdgeConfig::defaults_with(Path::new("(defaults)"), &o),
            }
            .with_context(|| format!("the config of row {row}"))?;
            Ok((row, cfg))
        })
        .collect()
}

fn prepare_out(out: &Path, force: bool) -> anyhow::Result<()> {
    if out.exists() {
        if !force {
            bail!(
                "{} exists: choose a new --out, or pass --force to replace its bench files",
                out.display()
            );
        }
        if !out.is_dir() {
            bail!("{} exists and is not a folder", out.display());
        }
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))
}

fn write_file(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    std::fs::write(path, bytes).with_context(|| format!("writing {}", path.display()))
}

/// Sets `stop` on the first Ctrl-C: workers finish the episodes they are in and take no more.
fn watch_ctrl_c(stop: Arc<AtomicBool>) {
    std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build();
        if let Ok(rt) = rt {
            if rt.block_on(tokio::signal::ctrl_c()).is_ok() {
                eprintln!("Ctrl-C: finishing the episodes in progress, then writing what ran");
                stop.store(true, Ordering::SeqCst);
            }
        }
    });
}

/// Runs `plan` over `jobs` workers; writes `episodes.csv` as episodes finish; returns the
/// records in plan order.
fn execute(
    plan: &[Job],
    parts: &[parts::BenchPart],
    configs: &HashMap<Row, EdgeConfig>,
    spec: DrawSpec,
    jobs: usize,
    stop: &AtomicBool,
    out: &Path,
) -> anyhow::Result<Vec<Record>> {
    let csv_path = out.join("episodes.csv");
    let mut csv = csv::Writer::from_path(&csv_path)
        .with_context(|| format!("creating {}", csv_path.display()))?;
    csv.write_record(CSV_HEADER)?;
    csv.flush()?;
    let renderer = Arc::new(cell_renderer());
    let next = AtomicUsize::new(0);
    let progress = indicatif::ProgressBar::new(plan.len() as u64);
    progress.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:30} {pos}/{len} episodes, {elapsed} elapsed, ETA {eta} {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let (tx, rx) = mpsc::channel::<anyhow::Result<(usize, Record)>>();
    let mut done: Vec<Option<Record>> = vec![None; plan.len()];
    let mut first_error = None;
    std::thread::scope(|s| {
        for _ in 0..jobs.min(plan.len().max(1)) {
            let (tx, renderer, next) = (tx.clone(), renderer.clone(), &next);
            s.spawn(move || {
                let mut rigs: HashMap<Row, RowRig> = HashMap::new();
                loop {
                    if stop.load(Ordering::SeqCst) {
                        return;
                    }
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(job) = plan.get(i) else { return };
                    let rig = match rigs.entry(job.row) {
                        std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
                        std::collections::hash_map::Entry::Vacant(e) => {
                            match rig(&configs[&job.row]) {
                                Ok(r) => e.insert(r),
                                Err(err) => {
                                    let _ = tx.send(Err(err));
                                    return;
                                }
                            }
                        }
                    };
                    let r = episode::run(rig, &renderer, job.row, spec, &parts[job.part], job.k);
                    if tx.send(Ok((i, r))).is_err() {
                        return;
                    }
                }
            });
        }
        drop(tx);
        for msg in rx {
            match msg {
                Ok((i, r)) => {
                    progress.set_message(format!("{} {} {}", r.part, r.row, r.outcome));
                    progress.inc(1);
                    if let Err(e) = csv
                        .write_record(r.csv_fields())
                        .and_then(|()| csv.flush().map_err(csv::Error::from))
                    {
                        first_error.get_or_insert(anyhow::Error::from(e));
                        stop.store(true, Ordering::SeqCst);
                    }
                    done[i] = Some(r);
                }
                Err(e) => {
                    first_error.get_or_insert(e);
                    stop.store(true, Ordering::SeqCst);
                }
            }
        }
    });
    progress.finish_and_clear();
    if let Some(e) = first_error {
        return Err(e.context(format!("writing {}", csv_path.display())));
    }
    Ok(done.into_iter().flatten().collect())
}

/// A worker's perception stage for a row's config.
fn rig(cfg: &EdgeConfig) -> anyhow::Result<RowRig> {
    let model = AnchorModel::load(&cfg.perception.model, SessionSettings::default())
        .with_context(|| format!("loading {}", cfg.perception.model.display()))?;
    let stage = PerceptionStage::new(Perception::configured(
        model,
        cell_camera(),
        &cfg.perception,
    ));
    Ok(RowRig {
        cfg: cfg.clone(),
        stage,
    })
}
