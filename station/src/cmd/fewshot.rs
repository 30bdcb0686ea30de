//! `agile-station fewshot`: a new part in one command — capture frames from the robot, label
//! them on the page (the base model proposing each label), adapt the base into a signed registry
//! version, deploy it in shadow (the robot's rule promotes it or rolls it back). Each step is skipped when its result is already there (the frames, a
//! complete set of labels, the version in the registry), so the command resumes where it
//! stopped; the single-step commands stay for scripts.

use super::{adapt, capture, deploy};
use agile_learn::fewshot::cli::TuneArgs;
use agile_learn::fewshot::propose::Proposer;
use agile_shared::config::StationConfig;
use agile_station::label::server::LabelServer;
use agile_station::label::{LabelSet, LABELS_FILE, UNLABELED_FILE};
use agile_station::registry::{check_version, Registry};
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Arguments of `fewshot`.
#[derive(clap::Args)]
pub struct Args {
    /// The robot whose camera takes the frames and which gets the model.
    #[arg(long)]
    robot: String,
    /// The new part's name (the shots folder and the version are named after it).
    #[arg(long)]
    part: String,
    /// The registry version to adapt from.
    #[arg(long, default_value = "anchor-base-5")]
    base: String,
    /// The new version (default `<part>-1`).
    #[arg(long)]
    version: Option<String>,
    /// The shots folder (default `shots/<part>`).
    #[arg(long)]
    dir: Option<PathBuf>,
    /// Frames to take.
    #[arg(long, default_value_t = 5)]
    count: usize,
    /// A simulated cell puts the part (one of its parts by this name) down afresh before each
    /// frame; on a real cell leave it out and move the part between frames.
    #[arg(long)]
    place: bool,
    /// Seconds between frames (move the part between them).
    #[arg(long, default_value_t = 3.0)]
    interval_s: f64,
    /// The labeling page's port on 127.0.0.1 (0: any free one).
    #[arg(long, default_value_t = 8765)]
    port: u16,
    /// Give up waiting for the labels after this many seconds (default: wait).
    #[arg(long)]
    label_timeout_s: Option<f64>,
    /// Stop after adapting: register the version, do not deploy it.
    #[arg(long)]
    no_deploy: bool,
    /// Deploy the new version live at once instead of in shadow (where it runs beside the live
    /// model until the robot's `[deploy.shadow]` rule promotes or rolls it back).
    #[arg(long, conflicts_with = "no_deploy")]
    live: bool,
    /// How long to wait for the shadow's verdict (s).
    #[arg(long, default_value_t = 900.0)]
    verdict_timeout_s: f64,
    /// The station TOML file (`[zenoh]`, `[registry]`).
    #[arg(long, default_value = "configs/station.toml")]
    config: PathBuf,
    #[command(flatten)]
    tune: TuneArgs,
}

/// Runs `agile-station fewshot`.
pub fn run(a: &Args) -> Result<()> {
    if a.count == 0 {
        bail!("--count must be at least 1");
    }
    let version = a.version.clone().unwrap_or_else(|| format!("{}-1", a.part));
    check_version(&version).with_context(|| format!("the new version {version}"))?;
    let dir = a
        .dir
        .clone()
        .unwrap_or_else(|| Path::new("shots").join(&a.part));
    let cfg = StationConfig::load(&a.config)?;
    let reg = Registry::open(&cfg.registry.dir)?;
    let base = reg.get(&a.base)?;

    // 1. Frames.
    let have = images_in(&dir);
    if have >= a.count {
        println!(
            "1/4 capture: {have} frames already in {} (remove the folder to capture again)",
            dir.display()
        );
    } else {
        println!(
            "1/4 capture: {} frames from {} into {}",
            a.count,
            a.robot,
            dir.display()
        );
        capture::run(&capture::Args {
            robot: a.robot.clone(),
            count: a.count,
            out: dir.clone(),
            interval_s: a.interval_s,
            part: a.place.then(|| a.part.clone()),
            faces: capture::Faces::Alternate,
            config: a.config.clone(),
        })?;
    }

    // 2. Labels.
    let labels = dir.join(LABELS_FILE);
    let camera = adapt::shots_camera(&labels)?;
    let set = LabelSet::open(&dir, camera)?;
    if complete(&set) {
        println!(
            "2/4 label: all {} images labeled in {}",
            set.labeled(),
            labels.display()
        );
    } else {
        let proposer = Proposer::new(&base.read_model()?)
            .with_context(|| format!("the base {} as the labeling page's proposer", a.base))?;
        label(set.with_proposer(proposer), &dir, camera, a)?;
    }

    // 3. The adapted version.
    if reg.versions()?.contains(&version) {
        println!(
            "3/4 adapt: {version} is already in the registry {} (give --version a new name to adapt again)",
            reg.dir().display()
        );
    } else {
        println!("3/4 adapt: {} on the labels into {version}", a.base);
        adapt::run(&adapt::Args {
            base: a.base.clone(),
            shots: labels,
            out: version.clone(),
            config: a.config.clone(),
            tune: a.tune.clone(),
        })?;
    }

    // 4. The robot.
    if a.no_deploy {
        println!("4/4 deploy: skipped (--no-deploy); `agile-station deploy --model {version} --robot {}`", a.robot);
        return Ok(());
    }
    if runs(&cfg, &a.robot, &version)? {
        println!("4/4 deploy: {} already runs {version}", a.robot);
        return Ok(());
    }
    println!(
        "4/4 deploy: {version} to {}{}",
        a.robot,
        if a.live {
            " (live)"
        } else {
            " in shadow, beside the model it runs"
        }
    );
    deploy::run_deploy(&deploy::DeployArgs {
        model: version,
        robot: vec![a.robot.clone()],
        all: false,
        config: a.config.clone(),
        timeout_s: 20.0,
        shadow: !a.live,
        no_wait: false,
        verdict_timeout_s: a.verdict_timeout_s,
        baseline_s: 5.0,
    })
}

/// Whether `robot` reports running `version` (its metrics, which come every second).
fn runs(cfg: &StationConfig, robot: &str, version: &str) -> Result<bool> {
    let alive = deploy::runtime()?.block_on(agile_station::fleet::status(
        &cfg.zenoh,
        Duration::from_millis(1500),
    ))?;
    Ok(alive.iter().any(|r| {
        r.robot == robot
            && r.metrics
                .as_ref()
                .is_some_and(|m| m.model_version == version)
    }))
}

/// Colour images the folder lists (`labels.json`, else `unlabeled.json`), 0 when none.
fn images_in(dir: &Path) -> usize {
    [LABELS_FILE, UNLABELED_FILE]
        .iter()
        .find_map(|f| {
            let bytes = std::fs::read(dir.join(f)).ok()?;
            let coco: agile_learn::fewshot::shots::Coco = serde_json::from_slice(&bytes).ok()?;
            Some(coco.images.len())
        })
        .unwrap_or(0)
}

/// Every image labeled and none that `adapt` would refuse.
fn complete(set: &LabelSet) -> bool {
    set.labeled() == set.entries().len() && set.refused() == 0
}

/// Serves the page until the labels on disk are complete (polled every half second).
fn label(
    set: LabelSet,
    dir: &Path,
    camera: agile_vision::camera::MountedCamera,
    a: &Args,
) -> Result<()> {
    let n = set.entries().len();
    let mut server = LabelServer::bind(set, a.port)?;
    println!(
        "2/4 label: open http://{}/ and label the {n} images (the base model proposes each: `a` accepts, a click corrects)",
        server.addr()
    );
    let stop = Arc::new(AtomicBool::new(false));
    let worker = std::thread::spawn({
        let stop = stop.clone();
        move || server.run(&stop)
    });
    let started = Instant::now();
    let bar = indicatif::ProgressBar::new(n as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("2/4 label: {pos}/{len} labeled {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let outcome = loop {
        std::thread::sleep(Duration::from_millis(500));
        match LabelSet::open(dir, camera) {
            Ok(s) => {
                bar.set_position(s.labeled() as u64);
                bar.set_message(if s.refused() > 0 {
                    format!("({} adapt would refuse: click the part again)", s.refused())
                } else {
                    String::new()
                });
                if complete(&s) {
                    break Ok(());
                }
            }
            Err(e) => break Err(anyhow::Error::from(e).context("reading the labels back")),
        }
        if a.label_timeout_s
            .is_some_and(|t| started.elapsed().as_secs_f64() > t)
        {
            break Err(anyhow::anyhow!(
                "the labels were not complete within --label-timeout-s; run the command again to go on where it stopped"
            ));
        }
    };
    bar.finish();
    stop.store(true, Ordering::Relaxed);
    match worker.join() {
        Ok(r) => r.context("the labeling server")?,
        Err(_) => bail!("the labeling server thread panicked"),
    }
    outcome
}
