//! What the checks before a motion cost: a task's decision on a back-up part (Φ, the reach check
//! of the pivot flip and, when it fails, the relocation search) from the home pose, planned in
//! the calling thread as virtual time plans it (the real-time agent runs the same work on its
//! planning thread, `agent::plan::ThreadPlanner`), and the time scaling of one leverage rotation,
//! which stays in the control cycle that starts the path.
//!
//! `cargo run -p agile-edge --example reach_cost -- [REPEATS]` (default 200). Prints the median
//! and maximum wall time per decision for a part in reach (x = 0.42 m), one relocated (0.62 m)
//! and one out of reach even when moved (0.75 m), and per time-scaling call.

use agile_edge::agent::gated_arm::GatedArm;
use agile_edge::agent::Task;
use agile_edge::anchoring::{anchor, Primitive};
use agile_edge::primitives::sequence::{Action, Phases};
use agile_edge::primitives::{ArmModel, PivotFlip};
use agile_edge::servo::SafetyGate;
use agile_shared::config::EdgeConfig;
use agile_shared::kinematics::UR5E;
use agile_shared::tool::TCP_OFFSET_M;
use std::time::{Duration, Instant};

#[path = "../tests/common/look.rs"]
#[allow(dead_code)] // the benchmark looks only at back-up parts
mod look;
use look::{back_up_at, look_tick};

fn summary(mut d: Vec<Duration>) -> String {
    d.sort_unstable();
    format!(
        "median {:.3} ms, max {:.3} ms",
        d[d.len() / 2].as_secs_f64() * 1e3,
        d[d.len() - 1].as_secs_f64() * 1e3
    )
}

fn main() -> anyhow::Result<()> {
    let repeats: usize = match std::env::args().nth(1) {
        Some(s) => s
            .parse()
            .map_err(|e| anyhow::anyhow!("REPEATS must be a whole number, got `{s}`: {e}"))?,
        None => 200,
    };
    anyhow::ensure!(repeats > 0, "REPEATS must be at least 1");
    let cfg = EdgeConfig::default();
    let gate = SafetyGate::new(UR5E, TCP_OFFSET_M, cfg.safety.clone());
    let q0 = cfg.task.home_q_rad;
    let tcp = gate.tcp(&q0);
    let period_s = 1.0 / cfg.control.rate_hz;
    let arm = GatedArm::new(&gate, q0, period_s);
    for x in [0.42, 0.62, 0.75] {
        let mut times = Vec::with_capacity(repeats);
        let mut outcome = String::new();
        for _ in 0..repeats {
            let mut task = Task::new(&cfg.primitives, &cfg.task, 0);
            let mut last = None;
            // Two looks fill the votes; the third makes the decision, which is what is timed.
            for i in 1..=3u64 {
                let t0 = Instant::now();
                look_tick(
                    &mut task,
                    i,
                    back_up_at(x),
                    &tcp,
                    period_s,
                    &arm,
                    &mut |e| last = Some(e),
                );
                if i == 3 {
                    times.push(t0.elapsed());
                }
            }
            outcome = format!("{last:?}");
        }
        println!(
            "decision, part at x = {x:.2} m: {} ({outcome})",
            summary(times)
        );
    }
    // Time scaling of the leverage rotation of the flip in reach, from its grasp.
    let Primitive::PivotFlip(plan) =
        anchor(&back_up_at(0.42), cfg.primitives.pre_tilt_deg.to_radians())?
    else {
        anyhow::bail!("a back-up part must pivot");
    };
    let mut flip = PivotFlip::new(plan, &cfg.primitives, tcp.rotation);
    let grasp = flip.grasp_tcp();
    let q_grasp = gate.ik_nearest(&grasp, &q0)?;
    let at_grasp = GatedArm::new(&gate, q_grasp, period_s);
    let lever = flip
        .phase_names()
        .iter()
        .position(|p| *p == "leverage_rotation")
        .ok_or_else(|| anyhow::anyhow!("no leverage_rotation phase"))?;
    let Action::Move(path) = flip.enter(lever, &grasp)? else {
        anyhow::bail!("the leverage rotation is a motion");
    };
    let mut times = Vec::with_capacity(repeats);
    let mut k = 1.0;
    for _ in 0..repeats {
        let t0 = Instant::now();
        k = at_grasp.slowdown(&path);
        times.push(t0.elapsed());
    }
    println!(
        "time scaling of the {:.2} s leverage rotation at x = 0.42 m (slowdown {k:.2}): {}",
        path.duration_s(),
        summary(times)
    );
    Ok(())
}
