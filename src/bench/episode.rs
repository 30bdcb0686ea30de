//! One bench episode: its draw from (bench seed, part, index) alone, so every row starts the
//! same part from the same pose under the same look, and any episode re-runs by itself; then
//! the virtual-time run and the record the tables are made from.

use super::parts::BenchPart;
use super::rows::Row;
use agile_edge::agent::perception_stream::PerceptionStage;
use agile_edge::agent::TaskEvent;
use agile_edge::harness::metrics::{measure, turn_torque_profile, EpisodeMetrics};
use agile_edge::harness::virtual_time::{run_episode, Episode, EpisodeReport};
use agile_shared::config::EdgeConfig;
use agile_sim::judge::{Goal, Outcome, CRITERIA};
use agile_sim::pose::PartPose;
use agile_sim::render::{Look, Renderer};
use agile_sim::scene::random_pose;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::sync::Arc;

/// What the episodes are drawn from: the bench seed, and whether each task asks for a goal
/// yaw.
#[derive(Debug, Clone, Copy)]
pub struct DrawSpec {
    /// The bench seed.
    pub seed: u64,
    /// Each task asks for a goal yaw of the part's major axis, drawn with its start; `false`
    /// (`--any-yaw`): any yaw is accepted, as in the bench's runs before goal yaw existed.
    pub goal_yaw: bool,
}

/// The stream a goal yaw is drawn from, apart from the start's own stream so that the start
/// pose, face, look and noise are the same with and without goal yaws.
const GOAL_YAW_STREAM: u64 = 0x9_0A1_7A3;

/// Where an episode starts, from its identity.
pub struct Draw {
    /// The part's start pose (position, yaw, face up).
    pub pose: PartPose,
    /// Lighting and appearance.
    pub look: Look,
    /// Sensor noise seed.
    pub noise_seed: u64,
    /// The seed all of it came from.
    pub episode_seed: u64,
    /// The goal yaw of the part's major axis (world, rad, in [−π/2, π/2)).
    pub goal_yaw_rad: f64,
}

/// The draw of episode `k` of `part` under bench seed `seed`.
pub fn draw(seed: u64, part: &str, k: usize) -> Draw {
    let episode_seed = mix(mix(seed, fnv(part.as_bytes())), k as u64);
    let mut rng = ChaCha8Rng::seed_from_u64(episode_seed);
    let pose = random_pose(&mut rng, None);
    let look = Look::randomized(&mut rng);
    let half = std::f64::consts::FRAC_PI_2;
    let goal_yaw_rad =
        ChaCha8Rng::seed_from_u64(mix(episode_seed, GOAL_YAW_STREAM)).gen_range(-half..half);
    Draw {
        pose,
        look,
        noise_seed: rng.gen(),
        episode_seed,
        goal_yaw_rad,
    }
}

/// FNV-1a of `bytes`: a part's name as a seed.
pub fn fnv(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// SplitMix64's finaliser over `a` and `b`: nearby inputs give unrelated seeds.
pub fn mix(a: u64, b: u64) -> u64 {
    let mut z = a ^ b
        .wrapping_add(0x9E37_79B9_7F4A_7C15)
        .wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// One episode's line of `episodes.csv`.
#[derive(Debug, Clone, Serialize)]
pub struct Record {
    /// Part name.
    pub part: String,
    /// `train`, `held-out` or `user`.
    pub set: String,
    /// Whether the part is hard.
    pub hard: bool,
    /// Why, `;`-separated.
    pub hard_reasons: String,
    /// The face up at the start.
    pub face: String,
    /// The row.
    pub row: String,
    /// The bench seed.
    pub seed: u64,
    /// The episode's index for this part.
    pub episode: usize,
    /// The seed its draw came from.
    pub episode_seed: u64,
    /// The goal yaw of the part's major axis the task asked for (deg); NaN for any yaw.
    pub goal_yaw_deg: f64,
    /// Whether the judge judged that yaw (the part's outline has a major axis).
    pub yaw_judged: bool,
    /// The judge's verdict.
    pub outcome: String,
    /// The judge's reason.
    pub reason: String,
    /// What the agent claimed (`placed`, or its fault).
    pub agent: String,
    /// Episode time (s, virtual).
    pub time_s: f64,
    /// Primitives the agent started.
    pub primitives: u32,
    /// The flips it started, in order, joined by `+` (`pivot_flip`, `direct_flip`); empty
    /// without one.
    pub flips: String,
    /// Frames perceived.
    pub frames: u64,
    /// Control deadlines missed.
    pub deadline_misses: u64,
    /// The measures (flattened into the record's JSON; the CSV lists them by name).
    #[serde(flatten)]
    pub metrics: EpisodeMetrics,
    /// Wall time the episode took here (s).
    pub wall_s: f64,
    /// The command that runs this episode alone.
    pub rerun: String,
    /// Wrist torque over the first flip's turn, `[progress, N·m]` (for the plot; empty
    /// without a flip; not in the CSV or JSON).
    #[serde(skip)]
    pub turn_torque: Vec<[f64; 2]>,
}

/// The flips `r`'s agent started, in order, joined by `+`.
fn flips_started(r: &EpisodeReport) -> String {
    r.events
        .iter()
        .filter_map(|(_, e)| match e {
            TaskEvent::Primitive(p) if p.ends_with("_flip") => Some(*p),
            _ => None,
        })
        .collect::<Vec<_>>()
        .join("+")
}

/// Points of the flip-turn torque profile kept per episode for the plot.
const TURN_PROFILE_POINTS: usize = 41;

/// The columns of `episodes.csv`, in order.
pub const CSV_HEADER: [&str; 33] = [
    "part",
    "set",
    "hard",
    "hard_reasons",
    "face",
    "row",
    "seed",
    "episode",
    "episode_seed",
    "goal_yaw_deg",
    "yaw_judged",
    "outcome",
    "reason",
    "agent",
    "time_s",
    "collided",
    "jerk_rms_m_s3",
    "jerk_peak_m_s3",
    "jitter_rms_mm",
    "jitter_max_mm",
    "jitter_lag_cycles",
    "peak_wrist_torque_nm",
    "flip_wrist_torque_nm",
    "min_manipulability",
    "singularity",
    "t_inf_p50_ms",
    "latency_mean_ms",
    "primitives",
    "flips",
    "frames",
    "deadline_misses",
    "wall_s",
    "rerun",
];

impl Record {
    /// The record as `episodes.csv` writes it, in [`CSV_HEADER`]'s order.
    pub fn csv_fields(&self) -> Vec<String> {
        let m = &self.metrics;
        let f = |x: f64, d: usize| format!("{x:.d$}");
        vec![
            self.part.clone(),
            self.set.clone(),
            self.hard.to_string(),
            self.hard_reasons.clone(),
            self.face.clone(),
            self.row.clone(),
            self.seed.to_string(),
            self.episode.to_string(),
            self.episode_seed.to_string(),
            f(self.goal_yaw_deg, 2),
            self.yaw_judged.to_string(),
            self.outcome.clone(),
            self.reason.clone(),
            self.agent.clone(),
            f(self.time_s, 3),
            m.collided.to_string(),
            f(m.jerk_rms_m_s3, 3),
            f(m.jerk_peak_m_s3, 2),
            f(m.jitter_rms_mm, 3),
            f(m.jitter_max_mm, 3),
            m.jitter_lag_cycles.to_string(),
            f(m.peak_wrist_torque_nm, 4),
            f(m.flip_wrist_torque_nm, 4),
            f(m.min_manipulability, 5),
            m.singularity.to_string(),
            f(m.t_inf_p50_ms, 3),
            f(m.latency_mean_ms, 3),
            self.primitives.to_string(),
            self.flips.clone(),
            self.frames.to_string(),
            self.deadline_misses.to_string(),
            f(self.wall_s, 2),
            self.rerun.clone(),
        ]
    }

    /// The command that runs this Table II episode alone.
    fn table_ii_rerun(&self) -> String {
        format!(
            "agile bench --parts {} --only {} --episode {} --seed {} --rows {}{} --out OUT",
            if self.set == "user" { "DIR" } else { "did127" },
            self.part,
            self.episode,
            self.seed,
            self.row,
            if self.goal_yaw_deg.is_nan() {
                " --any-yaw"
            } else {
                ""
            }
        )
    }

    /// Whether the judge called it a success.
    pub fn success(&self) -> bool {
        self.outcome == Outcome::Success.name()
    }
}

/// What a worker keeps for a row: its config and perception stage (the stage's only state
/// between episodes is its observation counter, which the controller does not read, so
/// episodes do not depend on which ran before on the same worker).
pub struct RowRig {
    /// The row's config.
    pub cfg: EdgeConfig,
    /// Its perception stage.
    pub stage: PerceptionStage,
}

/// Runs episode `k` of `part` in `row` and records it.
pub fn run(
    rig: &mut RowRig,
    renderer: &Arc<Renderer>,
    row: Row,
    spec: DrawSpec,
    part: &BenchPart,
    k: usize,
) -> Record {
    let mut r = run_as(rig, renderer, row.name(), spec, part, k);
    r.rerun = r.table_ii_rerun();
    r
}

/// Runs episode `k` of `part` with `rig`, recorded under the row name `row`; the record's
/// `rerun` is left for the caller, who knows which command ran it.
pub fn run_as(
    rig: &mut RowRig,
    renderer: &Arc<Renderer>,
    row: &str,
    spec: DrawSpec,
    part: &BenchPart,
    k: usize,
) -> Record {
    let d = draw(spec.seed, &part.name, k);
    let goal_yaw_rad = spec.goal_yaw.then_some(d.goal_yaw_rad);
    let judged = Goal::for_part(&part.part, rig.cfg.task.goal_xy_m, goal_yaw_rad, &CRITERIA);
    let t0 = std::time::Instant::now();
    let r = run_episode(
        &Episode {
            cfg: &rig.cfg,
            part: &part.part,
            pose: d.pose,
            look: d.look,
            seed: d.noise_seed,
            goal_yaw_rad,
        },
        &mut rig.stage,
        renderer,
    );
    let period_s = 1.0 / rig.cfg.control.rate_hz;
    Record {
        part: part.name.clone(),
        set: part.set.to_string(),
        hard: !part.hard.is_empty(),
        hard_reasons: part.hard.join(";"),
        face: format!("{:?}", d.pose.face).to_lowercase(),
        row: row.to_string(),
        seed: spec.seed,
        episode: k,
        episode_seed: d.episode_seed,
        goal_yaw_deg: goal_yaw_rad.map_or(f64::NAN, f64::to_degrees),
        yaw_judged: judged.yaw_rad.is_some(),
        outcome: r.verdict.outcome.name().to_string(),
        reason: r.verdict.reason.clone(),
        agent: match &r.agent {
            Some(Ok(())) => "placed".to_string(),
            Some(Err(e)) => e.to_string(),
            None => "running".to_string(),
        },
        time_s: r.log.duration_s,
        primitives: r.primitives,
        flips: flips_started(&r),
        frames: r.frames,
        deadline_misses: r.deadline_misses,
        metrics: measure(&r, &CRITERIA, period_s),
        wall_s: t0.elapsed().as_secs_f64(),
        turn_torque: turn_torque_profile(&r, TURN_PROFILE_POINTS),
        rerun: String::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_draw_depends_on_seed_part_and_index_only() {
        let a = draw(7, "did-001", 3);
        let b = draw(7, "did-001", 3);
        assert_eq!(a.pose, b.pose);
        assert_eq!(a.noise_seed, b.noise_seed);
        for other in [
            draw(8, "did-001", 3),
            draw(7, "did-002", 3),
            draw(7, "did-001", 4),
        ] {
            assert_ne!(other.episode_seed, a.episode_seed);
            assert_ne!(other.pose, a.pose);
        }
    }
}
