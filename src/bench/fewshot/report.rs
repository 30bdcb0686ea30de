//! Table IV's files: `table_iv.md` (the table as the paper lays it out, the paper's row beside
//! it, then one line per part), `table_iv.json`, `models.csv` (one line per part and model)
//! and `table_iv.png`.

use super::{ModelRun, PartRun};
use crate::bench::plots;
use crate::bench::summary::Rate;
use anyhow::Context;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// The paper's Table IV (N, anchor error px, success %, tuning time min), for the row beside
/// ours.
pub const PAPER: [(usize, f64, f64, f64); 3] = [
    (1, 18.4, 35.0, 0.8),
    (5, 3.5, 90.0, 2.5),
    (10, 3.2, 90.0, 5.1),
];

/// What the bench was asked.
#[derive(Debug, Clone, Serialize)]
pub struct Setup {
    /// The command line as given.
    pub command: String,
    /// UTC date of the run.
    pub date: String,
    /// Bench seed.
    pub seed: u64,
    /// The part set.
    pub parts: String,
    /// Parts asked for.
    pub part_count: usize,
    /// Shot counts.
    pub shots: Vec<usize>,
    /// Episodes per part and model.
    pub episodes_per_part: usize,
    /// Frames each model is measured on per part.
    pub eval_frames: usize,
    /// The base model's version.
    pub base_version: String,
    /// Worker threads.
    pub jobs: usize,
    /// Whether Ctrl-C ended the run before every part ran.
    pub interrupted: bool,
    /// Wall time (s).
    pub wall_s: f64,
}

/// One model row (the base, or N shots) over the parts.
#[derive(Debug, Clone, Serialize)]
pub struct ModelSummary {
    /// `base`, `n1`, ….
    pub row: String,
    /// Shots (0: the base).
    pub shots: usize,
    /// Parts it was measured on.
    pub parts: usize,
    /// The network alone: median over parts of each part's median anchor error, both faces (px).
    pub model_px: f64,
    /// … on Front-up frames (the centroid).
    pub model_front_px: f64,
    /// … on Back-up frames (the rim point).
    pub model_back_px: f64,
    /// The network's own Front/Back, mean over parts.
    pub model_front_back: f64,
    /// As deployed: median over parts of each part's median anchor error (px).
    pub deployed_px: f64,
    /// As deployed: Front/Back, mean over parts.
    pub deployed_front_back: f64,
    /// Closed-loop success as deployed.
    pub success: Rate,
    /// Mean time of the successes (s).
    pub success_time_s: f64,
    /// Tuning time: fastest, median, slowest (s); NaN for the base.
    pub tune_s: [f64; 3],
    /// Adaptations that kept the shots' face memory.
    pub face_memory_kept: usize,
}

/// `table_iv.json`.
#[derive(Serialize)]
struct Json<'a> {
    setup: &'a Setup,
    models: &'a [ModelSummary],
    parts: Vec<PartJson<'a>>,
}

#[derive(Serialize)]
struct PartJson<'a> {
    part: &'a str,
    hard: bool,
    refused: &'a Option<String>,
    models: Vec<ModelJson<'a>>,
}

#[derive(Serialize)]
struct ModelJson<'a> {
    row: String,
    shots: usize,
    tune_s: f64,
    face_memory: bool,
    deployed: &'a agile_edge::harness::frame_eval::FrameEval,
    model_only: &'a agile_edge::harness::frame_eval::FrameEval,
    successes: usize,
    episodes: usize,
}

/// Median of the finite values; NaN without one.
fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = v.filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// The model rows over the parts that were adapted (a part whose shots were refused has only
/// its base and is left out of every row, so each row covers the same parts).
pub fn summarise(runs: &[PartRun]) -> Vec<ModelSummary> {
    let mut by_row: BTreeMap<usize, Vec<&ModelRun>> = BTreeMap::new();
    for r in runs.iter().filter(|r| r.refused.is_none()) {
        for m in &r.models {
            by_row.entry(m.shots).or_default().push(m);
        }
    }
    by_row
        .into_iter()
        .map(|(shots, ms)| {
            let eps: Vec<_> = ms.iter().flat_map(|m| &m.episodes).collect();
            let wins: Vec<_> = eps.iter().filter(|e| e.success()).collect();
            let tunes = if shots == 0 {
                [f64::NAN; 3]
            } else {
                let mut t: Vec<f64> = ms.iter().map(|m| m.tune_s).collect();
                t.sort_by(f64::total_cmp);
                [
                    t.first().copied().unwrap_or(f64::NAN),
                    median(t.clone()),
                    t.last().copied().unwrap_or(f64::NAN),
                ]
            };
            ModelSummary {
                row: super::row_name(shots),
                shots,
                parts: ms.len(),
                model_px: median(ms.iter().map(|m| m.model_only.median_px).collect()),
                model_front_px: median(ms.iter().map(|m| m.model_only.front_median_px).collect()),
                model_back_px: median(ms.iter().map(|m| m.model_only.back_median_px).collect()),
                model_front_back: mean(ms.iter().map(|m| m.model_only.front_back)),
                deployed_px: median(ms.iter().map(|m| m.deployed.median_px).collect()),
                deployed_front_back: mean(ms.iter().map(|m| m.deployed.front_back)),
                success: Rate::of(wins.len(), eps.len()),
                success_time_s: mean(wins.iter().map(|e| e.time_s)),
                tune_s: tunes,
                face_memory_kept: ms.iter().filter(|m| m.face_memory).count(),
            }
        })
        .collect()
}

fn num(x: f64, d: usize) -> String {
    if x.is_finite() {
        format!("{x:.d$}")
    } else {
        "—".into()
    }
}

fn pct(x: f64) -> String {
    if x.is_finite() {
        format!("{:.1} %", 100.0 * x)
    } else {
        "—".into()
    }
}

/// The paper's values for the shot counts measured, `a / b / c`, or `—` where it has none.
fn paper(shots: &[usize], f: impl Fn(&(usize, f64, f64, f64)) -> String) -> String {
    let v: Vec<String> = shots
        .iter()
        .map(|n| PAPER.iter().find(|p| p.0 == *n).map_or("—".into(), &f))
        .collect();
    v.join(" / ")
}

/// `table_iv.md`.
pub fn markdown(setup: &Setup, models: &[ModelSummary], runs: &[PartRun]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Table IV, {}\n", setup.date);
    let _ = writeln!(s, "```\n{}\n```\n", setup.command);
    let _ = writeln!(
        s,
        "Seed {}, parts `{}` ({} of {} parts ran), base {}, N = {}; per part: shots captured \
         from the simulated cell (put down afresh each time, faces alternating, labeled by the \
         label rule from the simulator's truth), each model measured on {} frames and run in {} \
         closed-loop episode(s) (the same draws for every model); {} jobs, {:.0} s wall{}.\n",
        setup.seed,
        setup.parts,
        runs.len(),
        setup.part_count,
        setup.base_version,
        setup
            .shots
            .iter()
            .map(ToString::to_string)
            .collect::<Vec<_>>()
            .join(", "),
        setup.eval_frames,
        setup.episodes_per_part,
        setup.jobs,
        setup.wall_s,
        if setup.interrupted {
            "; **interrupted** (Ctrl-C): the tables cover the parts that finished"
        } else {
            ""
        }
    );
    let refused: Vec<&PartRun> = runs.iter().filter(|r| r.refused.is_some()).collect();
    let head: Vec<String> = models
        .iter()
        .map(|m| {
            if m.shots == 0 {
                "base".to_string()
            } else {
                format!("N = {}", m.shots)
            }
        })
        .collect();
    let _ = writeln!(
        s,
        "| | {} | paper N = {} |",
        head.join(" | "),
        setup
            .shots
            .iter()
            .map(ToString::to_string)
            .collect::<Vec<_>>()
            .join(" / ")
    );
    let _ = writeln!(s, "| --- |{} --- |", " --- |".repeat(models.len()));
    let mut line = |name: &str, cell: &dyn Fn(&ModelSummary) -> String, paper_cell: String| {
        let cells: Vec<String> = models.iter().map(cell).collect();
        let _ = writeln!(s, "| {name} | {} | {paper_cell} |", cells.join(" | "));
    };
    let shots = &setup.shots;
    line(
        "model-only anchor error, median of part medians, both faces (px)",
        &|m| num(m.model_px, 2),
        paper(shots, |p| format!("{}", p.1)),
    );
    line(
        "… Front (centroid)",
        &|m| num(m.model_front_px, 2),
        "—".into(),
    );
    line("… Back (rim)", &|m| num(m.model_back_px, 2), "—".into());
    line(
        "model-only Front/Back, mean over parts",
        &|m| pct(m.model_front_back),
        "—".into(),
    );
    line(
        "anchor error as deployed, median of part medians (px)",
        &|m| num(m.deployed_px, 2),
        "—".into(),
    );
    line(
        "Front/Back as deployed (depth outline + face memory)",
        &|m| pct(m.deployed_front_back),
        "—".into(),
    );
    line(
        "closed-loop success as deployed (95 % Wilson)",
        &|m| {
            format!(
                "{} ({}/{}; {:.0}–{:.0})",
                pct(m.success.k as f64 / m.success.n.max(1) as f64),
                m.success.k,
                m.success.n,
                100.0 * m.success.low,
                100.0 * m.success.high
            )
        },
        paper(shots, |p| format!("{} %", p.2)),
    );
    line(
        "time of successes (s)",
        &|m| num(m.success_time_s, 1),
        "—".into(),
    );
    line(
        "tuning time, fastest / median / slowest (s)",
        &|m| {
            if m.shots == 0 {
                "—".into()
            } else {
                format!(
                    "{} / {} / {}",
                    num(m.tune_s[0], 1),
                    num(m.tune_s[1], 1),
                    num(m.tune_s[2], 1)
                )
            }
        },
        paper(shots, |p| format!("{} min", p.3)),
    );
    line(
        "adaptations that kept the face memory",
        &|m| {
            if m.shots == 0 {
                "—".into()
            } else {
                format!("{} of {}", m.face_memory_kept, m.parts)
            }
        },
        "—".into(),
    );
    let _ = writeln!(
        s,
        "\nThe paper's tuning times are on a Jetson; ours are wall time on this machine's CPU, \
         with the other jobs sharing it."
    );
    if !refused.is_empty() {
        let _ = writeln!(s, "\nLeft out of the rows (shots refused, not adapted):");
        for r in &refused {
            let _ = writeln!(
                s,
                "- {}: {}",
                r.part.name,
                r.refused.as_deref().unwrap_or("")
            );
        }
    }
    let _ = writeln!(
        s,
        "\n## Per part\n\n| part | Front/Back as deployed, {} | successes, {} | failures at the largest N |\n| --- | --- | --- | --- |",
        head.join(" / "),
        head.join(" / ")
    );
    for r in runs.iter().filter(|r| r.refused.is_none()) {
        let fb: Vec<String> = r
            .models
            .iter()
            .map(|m| format!("{:.0}", 100.0 * m.deployed.front_back))
            .collect();
        let wins: Vec<String> = r
            .models
            .iter()
            .map(|m| {
                format!(
                    "{}/{}",
                    m.episodes.iter().filter(|e| e.success()).count(),
                    m.episodes.len()
                )
            })
            .collect();
        let mut fails: BTreeMap<&str, usize> = BTreeMap::new();
        if let Some(last) = r.models.last() {
            for e in last.episodes.iter().filter(|e| !e.success()) {
                *fails.entry(e.outcome.as_str()).or_default() += 1;
            }
        }
        let fails: Vec<String> = fails.iter().map(|(k, v)| format!("{v} {k}")).collect();
        let _ = writeln!(
            s,
            "| {}{} | {} % | {} | {} |",
            r.part.name,
            if r.part.hard.is_empty() {
                ""
            } else {
                " (hard)"
            },
            fb.join(" / "),
            wins.join(" / "),
            if fails.is_empty() {
                "—".into()
            } else {
                fails.join(", ")
            }
        );
    }
    s
}

/// Writes the files; returns their names.
pub fn write(out: &Path, setup: &Setup, runs: &[PartRun]) -> anyhow::Result<Vec<String>> {
    let models = summarise(runs);
    let md = markdown(setup, &models, runs);
    let file = |name: &str, bytes: &[u8]| {
        let path = out.join(name);
        std::fs::write(&path, bytes).with_context(|| format!("writing {}", path.display()))
    };
    file("table_iv.md", md.as_bytes())?;
    let json = Json {
        setup,
        models: &models,
        parts: runs
            .iter()
            .map(|r| PartJson {
                part: &r.part.name,
                hard: !r.part.hard.is_empty(),
                refused: &r.refused,
                models: r
                    .models
                    .iter()
                    .map(|m| ModelJson {
                        row: m.row(),
                        shots: m.shots,
                        tune_s: m.tune_s,
                        face_memory: m.face_memory,
                        deployed: &m.deployed,
                        model_only: &m.model_only,
                        successes: m.episodes.iter().filter(|e| e.success()).count(),
                        episodes: m.episodes.len(),
                    })
                    .collect(),
            })
            .collect(),
    };
    file(
        "table_iv.json",
        &serde_json::to_vec_pretty(&json).context("serialising table_iv.json")?,
    )?;
    write_models_csv(&out.join("models.csv"), runs)?;
    let points: Vec<plots::FewShotPoint> = models
        .iter()
        .map(|m| plots::FewShotPoint {
            shots: m.shots,
            model_px: m.model_px,
            model_front_px: m.model_front_px,
            model_back_px: m.model_back_px,
            success: if m.success.n > 0 {
                m.success.k as f64 / m.success.n as f64
            } else {
                f64::NAN
            },
        })
        .collect();
    plots::table_iv(&out.join("table_iv.png"), &points, &PAPER)?;
    Ok(vec![
        "table_iv.md".into(),
        "table_iv.json".into(),
        "models.csv".into(),
        "episodes.csv".into(),
        "table_iv.png".into(),
    ])
}

/// The columns of `models.csv`, in order.
pub const MODELS_CSV_HEADER: [&str; 17] = [
    "part",
    "hard",
    "row",
    "shots",
    "tune_s",
    "face_memory",
    "frames",
    "model_front_back",
    "model_median_px",
    "model_p95_px",
    "model_front_median_px",
    "model_back_median_px",
    "deployed_front_back",
    "deployed_median_px",
    "successes",
    "episodes",
    "refused",
];

fn write_models_csv(path: &Path, runs: &[PartRun]) -> anyhow::Result<()> {
    let mut w =
        csv::Writer::from_path(path).with_context(|| format!("creating {}", path.display()))?;
    w.write_record(MODELS_CSV_HEADER)?;
    let f = |x: f64| {
        if x.is_finite() {
            format!("{x:.3}")
        } else {
            String::new()
        }
    };
    for r in runs {
        for m in &r.models {
            w.write_record([
                r.part.name.clone(),
                (!r.part.hard.is_empty()).to_string(),
                m.row(),
                m.shots.to_string(),
                f(m.tune_s),
                m.face_memory.to_string(),
                m.model_only.frames.to_string(),
                f(m.model_only.front_back),
                f(m.model_only.median_px),
                f(m.model_only.p95_px),
                f(m.model_only.front_median_px),
                f(m.model_only.back_median_px),
                f(m.deployed.front_back),
                f(m.deployed.median_px),
                m.episodes
                    .iter()
                    .filter(|e| e.success())
                    .count()
                    .to_string(),
                m.episodes.len().to_string(),
                r.refused.clone().unwrap_or_default(),
            ])?;
        }
    }
    w.flush()
        .with_context(|| format!("writing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_an_even_count_is_the_mean_of_the_middle_two_and_skips_nan() {
        assert_eq!(median(vec![4.0, 1.0, f64::NAN, 3.0, 2.0]), 2.5);
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert!(median(vec![f64::NAN]).is_nan());
    }

    #[test]
    fn the_paper_column_lists_its_values_for_the_counts_measured_only() {
        assert_eq!(
            paper(&[1, 5, 10], |p| format!("{}", p.1)),
            "18.4 / 3.5 / 3.2"
        );
        assert_eq!(paper(&[2, 5], |p| format!("{} %", p.2)), "— / 90 %");
    }
}
