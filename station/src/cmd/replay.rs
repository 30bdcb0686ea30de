//! `agile-station replay FILE.mcap --rrd OUT.rrd`: a recorded session as the Rerun dashboard;
//! `agile-station replay FILE.mcap --model V`: the session's frames through registry model `V`,
//! against what was recorded (replay regression).

use agile_edge::deploy::shadow::rule::Verdict;
use agile_shared::config::{EdgeConfig, StationConfig};
use agile_station::registry::Registry;
use agile_station::regression;
use agile_station::viz::replay::replay;
use anyhow::{bail, Context, Result};
use std::path::PathBuf;

/// Arguments of `replay`.
#[derive(clap::Args)]
#[command(group(clap::ArgGroup::new("what").required(true).multiple(true).args(["rrd", "model"])))]
pub struct Args {
    /// The recorded session.
    mcap: PathBuf,
    /// Where to write the Rerun recording (open it with `rerun OUT.rrd`).
    #[arg(long)]
    rrd: Option<PathBuf>,
    /// A registry version to run the session's frames through (the session must hold depth
    /// frames: `[telemetry] camera_depth = true` on the edge); fails when the shadow rule would
    /// roll it back.
    #[arg(long)]
    model: Option<String>,
    /// The robot's config, for its `[perception]` settings and `[deploy.shadow]` rule (default:
    /// the defaults).
    #[arg(long)]
    edge_config: Option<PathBuf>,
    /// Counted frames the rule needs (default: the rule's `frames`).
    #[arg(long)]
    frames: Option<u64>,
    /// The station TOML file (`[registry]`).
    #[arg(long, default_value = "configs/station.toml")]
    config: PathBuf,
}

pub fn run(a: &Args) -> Result<()> {
    if let Some(rrd) = &a.rrd {
        draw(a, rrd)?;
    }
    match &a.model {
        Some(v) => regress(a, v),
        None => Ok(()),
    }
}

fn draw(a: &Args, rrd: &std::path::Path) -> Result<()> {
    let s = replay(&a.mcap, rrd, &agile_sim::scene::cell_camera())?;
    let c = s.counts;
    println!(
        "wrote {}: {} states ({} drawn), {} anchors, {} frames, {} events, {} metrics{}{}",
        rrd.display(),
        c.states,
        c.states_drawn,
        c.anchors,
        c.frames,
        c.events,
        c.metrics,
        if s.undecodable > 0 {
            format!("; {} messages did not decode", s.undecodable)
        } else {
            String::new()
        },
        if s.truncated {
            "; the file ends early (recorder crash?): drew what it holds"
        } else {
            ""
        }
    );
    Ok(())
}

fn regress(a: &Args, version: &str) -> Result<()> {
    let cfg = StationConfig::load(&a.config)?;
    let entry = Registry::open(&cfg.registry.dir)?.get(version)?;
    let onnx = entry.read_model()?;
    let edge = match &a.edge_config {
        Some(p) => EdgeConfig::load(p)?,
        None => EdgeConfig::default(),
    };
    let mut rule = edge.deploy.shadow.clone();
    if let Some(k) = a.frames {
        rule.frames = k.max(1);
    }
    let rec = regression::read(&a.mcap)?;
    let bar = indicatif::ProgressBar::new(rec.frames.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("replaying {bar:30} {pos}/{len} frames {eta}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let r = regression::replay_through(&rec, &onnx, &edge.perception, &rule, |n| {
        bar.set_position(n as u64)
    })
    .with_context(|| format!("replaying through {version}"))?;
    bar.finish_and_clear();
    let t = &r.tally;
    let px = |v: Option<f64>, unit: &str| v.map_or("—".into(), |v| format!("{v:.2} {unit}"));
    println!(
        "{version} on {} frames of {} (recorded by {}{}{}): faces agree on {:.1} % of {} \
         frames where the recording's model was confident; anchors {} apart (median), {} on \
         the part",
        r.frames,
        a.mcap.display(),
        r.recorded_versions
            .iter()
            .cloned()
            .collect::<Vec<_>>()
            .join(", "),
        if rec.skipped > 0 {
            format!("; {} frames did not decode", rec.skipped)
        } else {
            String::new()
        },
        if rec.truncated {
            "; the file ends early"
        } else {
            ""
        },
        t.face_agreement * 100.0,
        t.counted,
        px(t.anchor_median_px, "px"),
        px(t.anchor_median_mm, "mm"),
    );
    match &r.verdict {
        Verdict::Pass(why) => {
            println!("the shadow rule would promote {version}: {why}");
            Ok(())
        }
        Verdict::Fail(why) => bail!("the shadow rule would roll {version} back: {why}"),
        Verdict::Undecided => bail!(
            "undecided: the recording has {} counted frames, the rule needs {} (--frames)",
            t.counted,
            rule.frames
        ),
    }
}
