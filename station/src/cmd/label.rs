//! `agile-station label DIR`: the labeling page on localhost until Ctrl-C or `--duration-s`.

use agile_station::label::server::LabelServer;
use agile_station::label::{LabelSet, LABELS_FILE};
use anyhow::{Context, Result};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Arguments of `label`.
#[derive(clap::Args)]
pub struct Args {
    /// The shots folder (`capture`'s output: `*.png`, `*.depth.png`, `unlabeled.json`).
    dir: PathBuf,
    /// Port on 127.0.0.1 (0: any free one; the URL is printed).
    #[arg(long, default_value_t = 8765)]
    port: u16,
    /// A model (`.onnx`) whose reading of each image the page proposes: face and anchor with
    /// its confidence, `a` to accept, a click to correct.
    #[arg(long)]
    model: Option<PathBuf>,
    /// Stop after this many seconds (default: run until Ctrl-C).
    #[arg(long)]
    duration_s: Option<f64>,
}

pub fn run(a: &Args) -> Result<()> {
    // The camera `adapt` imports with, so the page warns of exactly what it will refuse.
    let camera = super::adapt::shots_camera(&a.dir.join(LABELS_FILE))?;
    let mut set = LabelSet::open(&a.dir, camera)?;
    if let Some(m) = &a.model {
        let bytes = std::fs::read(m).with_context(|| format!("reading --model {}", m.display()))?;
        let proposer = agile_learn::fewshot::propose::Proposer::new(&bytes)
            .with_context(|| format!("--model {}", m.display()))?;
        set = set.with_proposer(proposer);
    }
    let (n, labeled) = (set.entries().len(), set.labeled());
    let mut server = LabelServer::bind(set, a.port)?;
    println!(
        "labeling {n} images in {} ({labeled} labeled) at http://{}/ — saved to {} on every change; Ctrl-C to stop",
        a.dir.display(),
        server.addr(),
        a.dir.join(LABELS_FILE).display()
    );
    let stop = Arc::new(AtomicBool::new(false));
    let worker = std::thread::spawn({
        let stop = stop.clone();
        move || server.run(&stop)
    });
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the tokio runtime")?;
    rt.block_on(agile_shared::cli::until_stopped(a.duration_s));
    stop.store(true, Ordering::Relaxed);
    match worker.join() {
        Ok(r) => r.context("the labeling server")?,
        Err(_) => anyhow::bail!("the labeling server thread panicked"),
    }
    Ok(())
}
