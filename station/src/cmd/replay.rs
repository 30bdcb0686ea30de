//! `agile-station replay FILE.mcap --rrd OUT.rrd`: a recorded session as the Rerun dashboard.

use agile_station::viz::replay::replay;
use anyhow::Result;
use std::path::PathBuf;

/// Arguments of `replay`.
#[derive(clap::Args)]
pub struct Args {
    /// The recorded session.
    mcap: PathBuf,
    /// Where to write the Rerun recording (open it with `rerun OUT.rrd`).
    #[arg(long)]
    rrd: PathBuf,
}

pub fn run(a: &Args) -> Result<()> {
    let s = replay(&a.mcap, &a.rrd, &agile_sim::scene::cell_camera())?;
    let c = s.counts;
    println!(
        "wrote {}: {} states ({} drawn), {} anchors, {} frames, {} events, {} metrics{}{}",
        a.rrd.display(),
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
