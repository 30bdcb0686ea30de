//! The edge agent brought up against the simulated cell: a DID-127-sim part on the table (and
//! the user's part files of `backend.parts` for later tasks), the simulated drivers, the simulated operator for later tasks, and the judge's view of the same
//! world, so a caller can set the agent's claim about a task beside the judge's verdict.

use crate::bringup::{self, Edge, StartError};
use crate::drivers::sim::{cell_parts, realtime_cell, SimCell};
use agile_shared::config::EdgeConfig;
use agile_sim::judge::{judge, Goal, Verdict, CRITERIA};
use agile_sim::pose::PartPose;
use agile_sim::workpiece::Workpiece;

/// Starts the agent on a simulated cell as `cfg` says.
pub fn start(cfg: &EdgeConfig) -> Result<Edge, StartError> {
    start_judged(cfg).map(|(edge, _)| edge)
}

/// Starts the agent on a simulated cell, with the judge of that cell.
pub fn start_judged(cfg: &EdgeConfig) -> Result<(Edge, SimJudge), StartError> {
    let parts = cell_parts(&cfg.backend.parts)?;
    let (mut rig, operator) = realtime_cell(cfg.task.home_q_rad, cfg.backend.sim_seed, parts)?;
    rig.camera
        .set_clock_offset_ms(cfg.backend.sim_camera_clock_offset_ms);
    let judge = SimJudge {
        cell: operator.cell().clone(),
    };
    let edge = bringup::start(cfg, rig, Some(Box::new(operator)), None)?;
    Ok((edge, judge))
}

/// The judge of a running simulated cell: its fixed criteria over the world's log since the
/// operator last set a part up (each task with a face to set up starts a new log).
#[derive(Clone)]
pub struct SimJudge {
    cell: SimCell,
}

impl SimJudge {
    /// The verdict on the episode so far, for the part centred on `goal_xy_m` with its major
    /// axis at `goal_yaw_rad` (where it has one; `None`: any yaw).
    pub fn verdict(&self, goal_xy_m: [f64; 2], goal_yaw_rad: Option<f64>) -> Verdict {
        let world = self.cell.lock();
        let goal = Goal::for_part(world.part(), goal_xy_m, goal_yaw_rad, &CRITERIA);
        judge(&CRITERIA, &goal, &world.episode_log())
    }

    /// The part on the table and its pose while it rests (`None` while held): the truth a
    /// person labeling a captured shot would see, for tests that stand in for them.
    pub fn part_at_rest(&self) -> Option<(Workpiece, PartPose)> {
        let world = self.cell.lock();
        world
            .resting_pose()
            .map(|pose| (world.part().clone(), pose))
    }
}
