//! `agile bench --table iv`: the paper's Table IV measured on a part set. For each part, shots
//! are captured from a running simulated cell ([`capture`]: the operator puts the part down
//! afresh, the camera driver takes the frame, the label rule labels it), written and read back
//! as the labeling page's COCO folder, and the base model is adapted on the first N of them for
//! every N asked; each model is deployed (written with its manifest, read back with its sha256
//! checked, loaded and self-tested as the edge's deployer does), measured frame by frame through
//! the edge's perception (anchor error by face, Front/Back), and run in the closed loop on the
//! bench's episodes of that part — the same draws as Table II's, the same for every model.
//! `table_iv.md`, `table_iv.json`, `models.csv` (one line per part and model), `episodes.csv`
//! and `table_iv.png`, with the paper's row beside the measured ones.

mod capture;
mod report;

use super::episode::{self, fnv, mix, DrawSpec, Record, RowRig, CSV_HEADER};
use super::parts::{self, BenchPart};
use super::rows::Row;
use agile_edge::agent::perception_stream::PerceptionStage;
use agile_edge::drivers::sim::{cell_parts, CellParts};
use agile_edge::harness::frame_eval::{frame_eval, FrameEval, EVAL_FRAMES};
use agile_edge::perception::{AnchorModel, Perception, SessionSettings};
use agile_learn::fewshot::adapt::{adapt, rehearsal_set, AdaptSettings};
use agile_learn::fewshot::shots;
use agile_learn::model::dataset::Sample;
use agile_learn::model::file::read_model_with_manifest;
use agile_shared::config::{EdgeConfig, FrontAnchor, RimAnchor};
use agile_shared::manifest::ModelManifest;
use agile_sim::render::Renderer;
use agile_sim::scene::{cell_camera, cell_renderer};
use anyhow::{bail, Context};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{mpsc, Arc};

/// The part set Table IV runs on unless `--parts` says otherwise: the real parts, shapes the
/// generator never draws and no model was trained on.
pub const DEFAULT_PARTS: &str = "configs/parts/real";

/// The most shots one adaptation may be asked for: the labeling page's sessions are a handful
/// of frames; more is a typo.
const MAX_SHOTS: usize = 50;

/// Seed streams mixed with (bench seed, part name): the capture session, the frames a model is
/// measured on.
const CAPTURE_STREAM: u64 = 0xC4_97_0E;
const EVAL_STREAM: u64 = 0xE7_A1;

/// One model of a part: the base, or the base adapted on N shots.
#[derive(Debug, Clone)]
pub struct ModelRun {
    /// Shots it was adapted on; 0 for the base.
    pub shots: usize,
    /// Tuning time (s, wall); 0 for the base.
    pub tune_s: f64,
    /// Whether the adapted model kept the shots' face memory.
    pub face_memory: bool,
    /// Frame by frame as deployed: anchors from the depth outline the model's pixel seeds,
    /// Front/Back with the face memory where the model carries one.
    pub deployed: FrameEval,
    /// Frame by frame, the network alone: its own pixels and its own face head.
    pub model_only: FrameEval,
    /// Its closed-loop episodes.
    pub episodes: Vec<Record>,
}

impl ModelRun {
    /// The row name its episodes carry: `base`, `n1`, `n5`, ….
    pub fn row(&self) -> String {
        row_name(self.shots)
    }
}

fn row_name(shots: usize) -> String {
    if shots == 0 {
        "base".into()
    } else {
        format!("n{shots}")
    }
}

/// One part's Table IV: every model, or why its shots could not be taken or adapted on.
pub struct PartRun {
    /// The part.
    pub part: BenchPart,
    /// Base first, then by N.
    pub models: Vec<ModelRun>,
    /// Why the part has no adapted models, when it has none.
    pub refused: Option<String>,
}

/// What every worker shares.
struct Shared<'a> {
    cfg: &'a EdgeConfig,
    cell_parts: &'a CellParts,
    base_onnx: &'a [u8],
    base: &'a ModelManifest,
    rehearsal: &'a [Sample],
    settings: &'a AdaptSettings,
    renderer: Arc<Renderer>,
    shots: &'a [usize],
    episodes: usize,
    spec: DrawSpec,
    out: &'a Path,
    parts_arg: &'a str,
}

/// Runs Table IV for `a`.
pub fn run(a: &super::Args) -> anyhow::Result<()> {
    let t0 = std::time::Instant::now();
    if !a.rows.is_empty() {
        bail!("--rows is Table II's: --table iv runs the agile row's config with each model");
    }
    let mut shots = a.shots.clone();
    shots.sort_unstable();
    shots.dedup();
    if shots.is_empty() {
        bail!("--shots names no shot count");
    }
    if let Some(&bad) = shots.iter().find(|&&n| n == 0 || n > MAX_SHOTS) {
        bail!("--shots {bad}: each shot count must be in 1..={MAX_SHOTS}");
    }
    let jobs = super::jobs(a)?;
    let parts_arg = a.parts.clone().unwrap_or_else(|| DEFAULT_PARTS.to_string());
    let (cell_parts, mut parts) = load_parts(&parts_arg)?;
    super::keep_only(&mut parts, &a.only, &parts_arg)?;
    let cfg = super::row_configs(a, &[Row::Agile])?
        .remove(&Row::Agile)
        .context("the agile row's config")?;
    let (base_onnx, base) = read_model_with_manifest(&cfg.perception.model)
        .with_context(|| format!("the base model {}", cfg.perception.model.display()))?;
    super::prepare_out(&a.out, a.force)?;
    let settings = AdaptSettings::default();
    eprintln!(
        "rendering {} rehearsal frames of the base's training distribution …",
        settings.rehearsal
    );
    let rehearsal = rehearsal_set(settings.rehearsal, settings.seed, &base)?;
    let episodes = a.episodes_per_part;
    let shared = Shared {
        cfg: &cfg,
        cell_parts: &cell_parts,
        base_onnx: &base_onnx,
        base: &base,
        rehearsal: &rehearsal,
        settings: &settings,
        renderer: Arc::new(cell_renderer()),
        shots: &shots,
        episodes,
        spec: DrawSpec {
            seed: a.seed,
            goal_yaw: !a.any_yaw,
        },
        out: &a.out,
        parts_arg: &parts_arg,
    };
    let stop = Arc::new(AtomicBool::new(false));
    super::watch_ctrl_c(stop.clone());
    let only_episode = a.episode;
    let runs = execute(&shared, &parts, jobs, &stop, only_episode)?;
    let setup = report::Setup {
        command: std::env::args().collect::<Vec<_>>().join(" "),
        date: agile_station::utc::date(agile_station::utc::now_unix_s()),
        seed: a.seed,
        parts: parts_arg.clone(),
        part_count: parts.len(),
        shots: shots.clone(),
        episodes_per_part: only_episode.map_or(episodes, |_| 1),
        eval_frames: EVAL_FRAMES,
        base_version: base.version.clone(),
        jobs,
        interrupted: runs.len() < parts.len(),
        wall_s: t0.elapsed().as_secs_f64(),
    };
    let written = report::write(&a.out, &setup, &runs)?;
    println!("{}", std::fs::read_to_string(a.out.join("table_iv.md"))?);
    println!(
        "{} part(s) in {:.0} s ({jobs} jobs); wrote {}: {}",
        runs.len(),
        setup.wall_s,
        a.out.display(),
        written.join(", ")
    );
    if setup.interrupted {
        println!(
            "interrupted: {} of {} parts ran; the files cover those",
            runs.len(),
            parts.len()
        );
    }
    Ok(())
}

/// The parts and the simulated cell that puts them down: a catalog set (`did127`, `held-out`,
/// `train`) or a folder of part files, loaded as the running cell loads `backend.parts` — a
/// broken file stops the bench rather than leave a silent gap in the table.
fn load_parts(spec: &str) -> anyhow::Result<(CellParts, Vec<BenchPart>)> {
    if matches!(spec, "did127" | "held-out" | "train") {
        let (parts, _) = parts::load(spec)?;
        return Ok((cell_parts(&[])?, parts));
    }
    let dir = Path::new(spec);
    if !dir.is_dir() {
        bail!("--parts {spec}: not did127, held-out, train, or a folder of part TOML files");
    }
    let glob = dir.join("*.toml").display().to_string();
    let cell = cell_parts(&[glob]).with_context(|| format!("the part files of {spec}"))?;
    let parts: Vec<BenchPart> = cell.files().iter().cloned().map(BenchPart::user).collect();
    if parts.is_empty() {
        bail!("--parts {spec}: no .toml part files in it");
    }
    Ok((cell, parts))
}

/// Runs every part over `jobs` workers; writes `episodes.csv` as parts finish; returns the
/// parts that finished, in part order.
fn execute(
    shared: &Shared<'_>,
    parts: &[BenchPart],
    jobs: usize,
    stop: &AtomicBool,
    only_episode: Option<usize>,
) -> anyhow::Result<Vec<PartRun>> {
    let csv_path = shared.out.join("episodes.csv");
    let mut csv = csv::Writer::from_path(&csv_path)
        .with_context(|| format!("creating {}", csv_path.display()))?;
    csv.write_record(CSV_HEADER)?;
    csv.flush()?;
    let steps_per_part =
        (shared.shots.len() + (shared.shots.len() + 1) * episodes_run(shared, only_episode)) as u64;
    let progress = indicatif::ProgressBar::new(parts.len() as u64 * steps_per_part);
    progress.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:30} {pos}/{len} adaptations and episodes, {elapsed} elapsed, ETA {eta} {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let next = AtomicUsize::new(0);
    let (tx, rx) = mpsc::channel::<anyhow::Result<(usize, PartRun)>>();
    let mut done: Vec<Option<PartRun>> = (0..parts.len()).map(|_| None).collect();
    let mut first_error = None;
    std::thread::scope(|s| {
        for _ in 0..jobs.min(parts.len().max(1)) {
            let (tx, next, progress) = (tx.clone(), &next, &progress);
            s.spawn(move || loop {
                if stop.load(Ordering::SeqCst) {
                    return;
                }
                let i = next.fetch_add(1, Ordering::SeqCst);
                let Some(part) = parts.get(i) else { return };
                let r = part_run(shared, part, only_episode, &|msg| {
                    progress.set_message(msg);
                    progress.inc(1);
                })
                .with_context(|| format!("part {}", part.name));
                let failed = r.is_err();
                if tx.send(r.map(|r| (i, r))).is_err() || failed {
                    return;
                }
            });
        }
        drop(tx);
        for msg in rx {
            match msg {
                Ok((i, r)) => {
                    for e in r.models.iter().flat_map(|m| &m.episodes) {
                        if let Err(err) = csv
                            .write_record(e.csv_fields())
                            .and_then(|()| csv.flush().map_err(csv::Error::from))
                        {
                            first_error.get_or_insert(
                                anyhow::Error::from(err)
                                    .context(format!("writing {}", csv_path.display())),
                            );
                            stop.store(true, Ordering::SeqCst);
                        }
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
        return Err(e);
    }
    Ok(done.into_iter().flatten().collect())
}

fn episodes_run(shared: &Shared<'_>, only_episode: Option<usize>) -> usize {
    if only_episode.is_some() {
        1
    } else {
        shared.episodes
    }
}

/// One part: capture, adapt on each N, deploy, measure, run the episodes.
fn part_run(
    shared: &Shared<'_>,
    part: &BenchPart,
    only_episode: Option<usize>,
    step: &dyn Fn(String),
) -> anyhow::Result<PartRun> {
    let part_seed = mix(shared.spec.seed, fnv(part.name.as_bytes()));
    let max_n = shared.shots.iter().copied().max().unwrap_or(0);
    let camera = cell_camera();
    let mut models = vec![(0usize, shared.base_onnx.to_vec(), 0.0, false)];
    let mut refused = None;
    match capture::capture(
        shared.cell_parts,
        &part.part,
        max_n,
        mix(part_seed, CAPTURE_STREAM),
        &shared.renderer,
        shared.cfg.task.home_q_rad,
    ) {
        Err(e) => refused = Some(format!("capture: {}", one_line(e.as_ref()))),
        Ok(captured) => {
            write_session(&shared.out.join("shots").join(&part.name), &captured)?;
            for &n in shared.shots {
                let dir = shared.out.join("shots").join(&part.name).join(row_name(n));
                let list: Vec<_> = captured[..n]
                    .iter()
                    .enumerate()
                    .map(|(i, s)| (format!("shot-{i}"), &s.color, &s.depth, s.face, s.anchor_px))
                    .collect();
                let labels = shots::write(&dir, &list)?;
                // Shots the importer refuses (a part the camera cannot see in depth) are this
                // part's result, not the end of the bench.
                let imported = match shots::import(&labels, &camera) {
                    Ok(s) => s,
                    Err(e) => {
                        refused = Some(format!("N = {n}: {}", one_line(&e)));
                        break;
                    }
                };
                let version = format!("{}-{}", part.name, row_name(n));
                let t = std::time::Instant::now();
                let adapted = adapt(
                    shared.base_onnx,
                    shared.base,
                    &imported,
                    shared.rehearsal,
                    &version,
                    &camera,
                    shared.settings,
                    &mut |_, _, _| {},
                )?;
                let tune_s = t.elapsed().as_secs_f64();
                let kept = adapted.report.face_memory.as_ref().is_some_and(|m| m.kept);
                let path = shared.out.join("models").join(format!("{version}.onnx"));
                let onnx = deploy(&path, &adapted.onnx, &adapted.manifest)?;
                models.push((n, onnx, tune_s, kept));
                step(format!("{} adapted on {n}", part.name));
            }
        }
    }
    if refused.is_some() {
        // The base alone means nothing in a table of adaptations.
        models.truncate(1);
    }
    let mut runs = Vec::with_capacity(models.len());
    for (n, onnx, tune_s, face_memory) in models {
        let mut model = AnchorModel::from_bytes(&onnx, SessionSettings::default())?;
        model
            .self_test()
            .context("the deployed model's self-test")?;
        let mut rig = RowRig {
            cfg: shared.cfg.clone(),
            stage: PerceptionStage::new(Perception::configured(
                model,
                camera,
                &shared.cfg.perception,
            )),
        };
        let eval_seed = mix(part_seed, EVAL_STREAM);
        let deployed = frame_eval(
            rig.stage.perception_mut(),
            &part.part,
            &shared.renderer,
            eval_seed,
            EVAL_FRAMES,
        )?;
        let mut alone = Perception::configured(
            AnchorModel::from_bytes(&onnx, SessionSettings::default())?,
            camera,
            &shared.cfg.perception,
        )
        .with_front_anchor(FrontAnchor::Model)
        .with_rim_anchor(RimAnchor::Model)
        .with_face_memory(false);
        let model_only = frame_eval(
            &mut alone,
            &part.part,
            &shared.renderer,
            eval_seed,
            EVAL_FRAMES,
        )?;
        let row = row_name(n);
        let ks: Vec<usize> = match only_episode {
            Some(k) => vec![k],
            None => (0..shared.episodes).collect(),
        };
        let mut episodes = Vec::with_capacity(ks.len());
        if refused.is_none() {
            for k in ks {
                let mut r = episode::run_as(&mut rig, &shared.renderer, &row, shared.spec, part, k);
                r.rerun = rerun(shared, &part.name, k, n);
                step(format!("{} {row} {}", part.name, r.outcome));
                episodes.push(r);
            }
        }
        runs.push(ModelRun {
            shots: n,
            tune_s,
            face_memory,
            deployed,
            model_only,
            episodes,
        });
    }
    Ok(PartRun {
        part: part.clone(),
        models: runs,
        refused,
    })
}

/// Deploys an adapted model as a station hands one over: written with its manifest beside it,
/// read back with the manifest's sha256 checked (what the edge's deployer checks of a push);
/// returns the bytes read back.
fn deploy(path: &Path, onnx: &[u8], manifest: &ModelManifest) -> anyhow::Result<Vec<u8>> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let json = serde_json::to_vec_pretty(manifest)?;
    let manifest_path: PathBuf = path.with_extension("json");
    std::fs::write(&manifest_path, json)
        .with_context(|| format!("writing {}", manifest_path.display()))?;
    std::fs::write(path, onnx).with_context(|| format!("writing {}", path.display()))?;
    let (bytes, _) = read_model_with_manifest(path)
        .with_context(|| format!("reading the deployed {} back", path.display()))?;
    Ok(bytes)
}

/// `session.csv` of a capture session: where the part rested for each shot, its label and the
/// put-downs it took, for a person checking the shots against the frames.
fn write_session(dir: &Path, captured: &[capture::CapturedShot]) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let path = dir.join("session.csv");
    let mut w =
        csv::Writer::from_path(&path).with_context(|| format!("creating {}", path.display()))?;
    w.write_record([
        "shot",
        "x_m",
        "y_m",
        "yaw_deg",
        "face",
        "anchor_u",
        "anchor_v",
        "put_downs",
    ])?;
    for (i, s) in captured.iter().enumerate() {
        w.write_record([
            format!("shot-{i}"),
            format!("{:.4}", s.pose.x_m),
            format!("{:.4}", s.pose.y_m),
            format!("{:.1}", s.pose.yaw_rad.to_degrees()),
            format!("{:?}", s.face).to_lowercase(),
            format!("{:.2}", s.anchor_px[0]),
            format!("{:.2}", s.anchor_px[1]),
            s.put_downs.to_string(),
        ])?;
    }
    w.flush()
        .with_context(|| format!("writing {}", path.display()))
}

/// The command that re-runs one Table IV episode (its part's capture and adaptations too).
fn rerun(shared: &Shared<'_>, part: &str, k: usize, n: usize) -> String {
    format!(
        "agile bench --table iv --parts {} --only {part} --episode {k} --seed {} --shots {}{} --out OUT",
        shared.parts_arg,
        shared.spec.seed,
        if n == 0 {
            shared.shots.first().copied().unwrap_or(1)
        } else {
            n
        },
        if shared.spec.goal_yaw { "" } else { " --any-yaw" }
    )
}

fn one_line(e: &(dyn std::error::Error + 'static)) -> String {
    agile_shared::error_chain::one_line(e)
}
