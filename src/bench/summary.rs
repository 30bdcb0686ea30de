//! The tables from the episode records: success with 95 % Wilson intervals (easy / hard / all),
//! time, collisions, jerk, TCP jitter, inference latency, and RQ3's wrist torque and singularity
//! trigger rate; written as `bench.md` and `bench.json`.

use super::episode::Record;
use super::rows::Row;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;

/// A success rate with its 95 % interval.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Rate {
    /// Successes.
    pub k: usize,
    /// Episodes.
    pub n: usize,
    /// Wilson score interval, 95 %: low end.
    pub low: f64,
    /// High end.
    pub high: f64,
}

impl Rate {
    /// `k` of `n`.
    pub fn of(k: usize, n: usize) -> Self {
        let (low, high) = wilson(k, n);
        Self { k, n, low, high }
    }

    fn cell(&self) -> String {
        if self.n == 0 {
            return "—".into();
        }
        format!(
            "{:.1} % ({}/{}; {:.0}–{:.0})",
            100.0 * self.k as f64 / self.n as f64,
            self.k,
            self.n,
            100.0 * self.low,
            100.0 * self.high
        )
    }
}

/// The Wilson score interval at 95 % (z = 1.96): honest at 0 and at n, unlike the normal one.
pub fn wilson(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (k, n, z) = (k as f64, n as f64, 1.96f64);
    let p = k / n;
    let d = 1.0 + z * z / n;
    let c = (p + z * z / (2.0 * n)) / d;
    let h = z * ((p * (1.0 - p) + z * z / (4.0 * n)) / n).sqrt() / d;
    ((c - h).max(0.0), (c + h).min(1.0))
}

/// One row's figures.
#[derive(Debug, Clone, Serialize)]
pub struct RowSummary {
    /// Row name.
    pub row: String,
    /// Row label.
    pub label: String,
    /// Success on easy parts.
    pub easy: Rate,
    /// Success on hard parts.
    pub hard: Rate,
    /// Success on all.
    pub all: Rate,
    /// Mean episode time of successes (s).
    pub time_success_s: Option<f64>,
    /// Share of episodes with a collision.
    pub collision: Rate,
    /// Mean over episodes of the RMS jerk (m/s³).
    pub jerk_rms_m_s3: f64,
    /// Median over episodes of the peak jerk (m/s³).
    pub jerk_peak_p50_m_s3: f64,
    /// Mean over episodes of the RMS TCP jitter (mm).
    pub jitter_rms_mm: f64,
    /// Largest TCP jitter of any episode (mm).
    pub jitter_max_mm: f64,
    /// Median of the episodes' median measured T_inf (ms).
    pub t_inf_p50_ms: f64,
    /// Mean inference latency delivered (ms).
    pub latency_mean_ms: f64,
    /// Control deadlines missed per episode, mean.
    pub deadline_misses_mean: f64,
    /// Mean of the episodes' peak wrist torque (N·m).
    pub peak_wrist_torque_mean_nm: f64,
    /// Largest peak wrist torque (N·m).
    pub peak_wrist_torque_max_nm: f64,
    /// Mean of the flip turns' peak wrist torque, over episodes with a flip (N·m).
    pub flip_wrist_torque_mean_nm: Option<f64>,
    /// Largest flip-turn peak (N·m).
    pub flip_wrist_torque_max_nm: Option<f64>,
    /// Share of episodes whose path came under the singularity threshold.
    pub singularity: Rate,
    /// The same on the RQ3 extreme parts (heavy off-centre, near-stroke, concave).
    pub extreme_peak_wrist_torque_mean_nm: Option<f64>,
    /// Mean flip-turn peak on the extreme parts (N·m).
    pub extreme_flip_wrist_torque_mean_nm: Option<f64>,
    /// Singularity trigger rate on the extreme parts.
    pub extreme_singularity: Rate,
    /// How the episodes ended, by the judge's outcome.
    pub outcomes: BTreeMap<String, usize>,
}

/// RQ3's extreme parts: those hard for a reason that loads the wrist or the grasp.
pub fn is_extreme(r: &Record) -> bool {
    ["heavy_off_centre", "near_stroke", "concave"]
        .iter()
        .any(|h| r.hard_reasons.split(';').any(|x| x == *h))
}

fn mean(x: impl Iterator<Item = f64>) -> Option<f64> {
    let (s, n) = x.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    (n > 0).then(|| s / n as f64)
}

fn median(mut x: Vec<f64>) -> f64 {
    x.retain(|v| v.is_finite());
    x.sort_by(f64::total_cmp);
    x.get(x.len() / 2).copied().unwrap_or(f64::NAN)
}

/// The flip-turn peaks of the episodes that flipped.
fn flips<'a>(rs: impl IntoIterator<Item = &'a Record>) -> Vec<f64> {
    rs.into_iter()
        .map(|r| r.metrics.flip_wrist_torque_nm)
        .filter(|t| t.is_finite())
        .collect()
}

/// Summarises the records of `row`.
pub fn summarise(row: Row, records: &[Record]) -> RowSummary {
    let rs: Vec<&Record> = records.iter().filter(|r| r.row == row.name()).collect();
    let rate = |f: &dyn Fn(&Record) -> bool, sel: &dyn Fn(&Record) -> bool| {
        let sel: Vec<&&Record> = rs.iter().filter(|r| sel(r)).collect();
        Rate::of(sel.iter().filter(|r| f(r)).count(), sel.len())
    };
    let extreme: Vec<&&Record> = rs.iter().filter(|r| is_extreme(r)).collect();
    let mut outcomes = BTreeMap::new();
    for r in &rs {
        *outcomes.entry(r.outcome.clone()).or_insert(0) += 1;
    }
    let m = |f: &dyn Fn(&Record) -> f64| mean(rs.iter().map(|r| f(r))).unwrap_or(f64::NAN);
    RowSummary {
        row: row.name().to_string(),
        label: row.label().to_string(),
        easy: rate(&Record::success, &|r| !r.hard),
        hard: rate(&Record::success, &|r| r.hard),
        all: rate(&Record::success, &|_| true),
        time_success_s: mean(rs.iter().filter(|r| r.success()).map(|r| r.time_s)),
        collision: rate(&|r| r.metrics.collided, &|_| true),
        jerk_rms_m_s3: m(&|r| r.metrics.jerk_rms_m_s3),
        jerk_peak_p50_m_s3: median(rs.iter().map(|r| r.metrics.jerk_peak_m_s3).collect()),
        jitter_rms_mm: m(&|r| r.metrics.jitter_rms_mm),
        jitter_max_mm: rs
            .iter()
            .map(|r| r.metrics.jitter_max_mm)
            .fold(0.0, f64::max),
        t_inf_p50_ms: median(rs.iter().map(|r| r.metrics.t_inf_p50_ms).collect()),
        latency_mean_ms: m(&|r| r.metrics.latency_mean_ms),
        deadline_misses_mean: m(&|r| r.deadline_misses as f64),
        peak_wrist_torque_mean_nm: m(&|r| r.metrics.peak_wrist_torque_nm),
        peak_wrist_torque_max_nm: rs
            .iter()
            .map(|r| r.metrics.peak_wrist_torque_nm)
            .fold(0.0, f64::max),
        flip_wrist_torque_mean_nm: mean(flips(rs.iter().copied()).into_iter()),
        flip_wrist_torque_max_nm: flips(rs.iter().copied()).into_iter().reduce(f64::max),
        singularity: rate(&|r| r.metrics.singularity, &|_| true),
        extreme_peak_wrist_torque_mean_nm: mean(
            extreme.iter().map(|r| r.metrics.peak_wrist_torque_nm),
        ),
        extreme_flip_wrist_torque_mean_nm: mean(flips(extreme.iter().map(|r| **r)).into_iter()),
        extreme_singularity: Rate::of(
            extreme.iter().filter(|r| r.metrics.singularity).count(),
            extreme.len(),
        ),
        outcomes,
    }
}

/// What the bench was asked, for the report's head.
#[derive(Debug, Clone, Serialize)]
pub struct Setup {
    /// The command line as given.
    pub command: String,
    /// UTC date of the run.
    pub date: String,
    /// Bench seed.
    pub seed: u64,
    /// Whether the tasks asked for a goal yaw (else any yaw).
    pub goal_yaw: bool,
    /// The part set.
    pub parts: String,
    /// Parts run.
    pub part_count: usize,
    /// Episodes per part.
    pub episodes_per_part: usize,
    /// Worker threads.
    pub jobs: usize,
    /// Part files left out, with why.
    pub skipped: Vec<String>,
    /// Whether Ctrl-C ended the run before every episode ran.
    pub interrupted: bool,
    /// Episodes planned.
    pub planned: usize,
    /// Wall time (s).
    pub wall_s: f64,
}

/// `bench.json`.
#[derive(Serialize)]
pub struct BenchJson<'a> {
    /// The set-up.
    pub setup: &'a Setup,
    /// The judge's fixed criteria.
    pub criteria: agile_sim::judge::Criteria,
    /// Per row.
    pub rows: &'a [RowSummary],
    /// Every episode.
    pub episodes: &'a [Record],
}

fn num(x: f64, d: usize) -> String {
    if x.is_finite() {
        format!("{x:.d$}")
    } else {
        "—".into()
    }
}

/// `bench.md`: the tables as the paper lays them out.
pub fn markdown(setup: &Setup, rows: &[RowSummary]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Bench, {}\n", setup.date);
    let _ = writeln!(s, "```\n{}\n```\n", setup.command);
    let _ = writeln!(
        s,
        "Seed {}, parts `{}` ({} parts × {} episodes), {}, {} jobs, {:.0} s wall{}.\n",
        setup.seed,
        setup.parts,
        setup.part_count,
        setup.episodes_per_part,
        if setup.goal_yaw {
            "a goal yaw per task (judged on parts with a major axis)"
        } else {
            "any yaw (`--any-yaw`)"
        },
        setup.jobs,
        setup.wall_s,
        if setup.interrupted {
            format!(
                "; **interrupted** (Ctrl-C) with {} of {} episodes planned: the tables cover what finished",
                rows.iter().map(|r| r.all.n).sum::<usize>(),
                setup.planned
            )
        } else {
            String::new()
        }
    );
    for k in &setup.skipped {
        let _ = writeln!(s, "- left out: {k}");
    }
    if !setup.skipped.is_empty() {
        s.push('\n');
    }
    let _ = writeln!(
        s,
        "Success is the judge's verdict (sim/src/judge.rs; docs/metrics.md defines every column). \
         Intervals are 95 % Wilson intervals, in %.\n"
    );
    let _ = writeln!(s, "## Table II: success, time, collisions, jerk\n");
    let _ = writeln!(
        s,
        "| Method | Easy SR | Hard SR | Avg SR | Time of successes (s) | Collision | Jerk RMS (m/s³) | Peak jerk p50 (m/s³) |"
    );
    let _ = writeln!(s, "| --- | --- | --- | --- | --- | --- | --- | --- |");
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} |",
            r.label,
            r.easy.cell(),
            r.hard.cell(),
            r.all.cell(),
            r.time_success_s.map_or("—".into(), |t| num(t, 1)),
            r.collision.cell(),
            num(r.jerk_rms_m_s3, 2),
            num(r.jerk_peak_p50_m_s3, 1),
        );
    }
    let _ = writeln!(
        s,
        "\n## Table I (this bench's part): latency and TCP jitter\n"
    );
    let _ = writeln!(
        s,
        "| Method | T_inf measured p50 (ms) | Inference latency delivered, mean (ms) | Deadline misses / episode | TCP jitter RMS (mm) | TCP jitter max (mm) |"
    );
    let _ = writeln!(s, "| --- | --- | --- | --- | --- | --- |");
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} |",
            r.label,
            num(r.t_inf_p50_ms, 2),
            num(r.latency_mean_ms, 1),
            num(r.deadline_misses_mean, 1),
            num(r.jitter_rms_mm, 2),
            num(r.jitter_max_mm, 1),
        );
    }
    let _ = writeln!(s, "\n## RQ3: wrist load and singularities\n");
    let _ = writeln!(
        s,
        "| Method | Flip turn: peak wrist torque, mean / max (N·m) | Episode: peak wrist torque, mean / max (N·m) | Singularity trigger | Extreme parts: flip turn / episode peak torque mean (N·m) | Extreme parts: singularity trigger |"
    );
    let _ = writeln!(s, "| --- | --- | --- | --- | --- | --- |");
    let opt = |t: Option<f64>| t.map_or("—".into(), |t| num(t, 3));
    for r in rows {
        let _ = writeln!(
            s,
            "| {} | {} / {} | {} / {} | {} | {} / {} | {} |",
            r.label,
            opt(r.flip_wrist_torque_mean_nm),
            opt(r.flip_wrist_torque_max_nm),
            num(r.peak_wrist_torque_mean_nm, 3),
            num(r.peak_wrist_torque_max_nm, 3),
            r.singularity.cell(),
            opt(r.extreme_flip_wrist_torque_mean_nm),
            opt(r.extreme_peak_wrist_torque_mean_nm),
            r.extreme_singularity.cell(),
        );
    }
    let _ = writeln!(s, "\n## How episodes ended\n");
    for r in rows {
        let list: Vec<String> = r.outcomes.iter().map(|(k, v)| format!("{k} {v}")).collect();
        let _ = writeln!(s, "- {}: {}", r.label, list.join(", "));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::wilson;

    #[test]
    fn wilson_intervals_match_their_textbook_values() {
        // 20/20: 83.9–100 %; 0/10: 0–27.8 %; 10/20: 29.9–70.1 %.
        let (l, h) = wilson(20, 20);
        assert!(
            (l - 0.8389).abs() < 1e-3 && (h - 1.0).abs() < 1e-9,
            "{l} {h}"
        );
        let (l, h) = wilson(0, 10);
        assert!(l.abs() < 1e-9 && (h - 0.2775).abs() < 1e-3, "{l} {h}");
        let (l, h) = wilson(10, 20);
        assert!(
            (l - 0.2993).abs() < 1e-3 && (h - 0.7007).abs() < 1e-3,
            "{l} {h}"
        );
    }
}
