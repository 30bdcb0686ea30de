//! Which parts a bench runs: the DID-127-sim catalog (all, held-out or train), or a folder of
//! the user's part TOML files. A bad file in a folder is named and left out; the rest run.

use agile_sim::catalog::{did127, Split, DID127_SEED};
use agile_sim::workpiece::Workpiece;
use anyhow::{bail, Context};
use std::path::Path;

/// One part of the set, with what the tables group it by.
#[derive(Clone)]
pub struct BenchPart {
    /// The part.
    pub part: Workpiece,
    /// Its name (unique within the set).
    pub name: String,
    /// `train`, `held-out` or `user`.
    pub set: &'static str,
    /// Why it is hard, measured ([`Workpiece::hard_reasons`]); empty for an easy part.
    pub hard: Vec<&'static str>,
}

impl BenchPart {
    /// A part of the user's part files.
    pub fn user(part: Workpiece) -> Self {
        Self {
            hard: part
                .hard_reasons()
                .into_iter()
                .map(agile_sim::workpiece::HardReason::name)
                .collect(),
            name: part.name().to_string(),
            set: "user",
            part,
        }
    }
}

/// A part file of a folder that did not load.
pub struct Skipped {
    /// The file.
    pub file: String,
    /// Why.
    pub why: String,
}

/// The parts `spec` names: `did127`, `held-out`, `train`, or a folder of `*.toml` part files.
pub fn load(spec: &str) -> anyhow::Result<(Vec<BenchPart>, Vec<Skipped>)> {
    let split = match spec {
        "did127" => None,
        "held-out" => Some(Split::HeldOut),
        "train" => Some(Split::Train),
        dir => return load_dir(Path::new(dir)),
    };
    let parts = did127(DID127_SEED)
        .context("generating the DID-127-sim catalog")?
        .into_iter()
        .filter(|p| split.is_none_or(|s| p.split == s))
        .map(|p| BenchPart {
            name: p.part.name().to_string(),
            set: match p.split {
                Split::Train => "train",
                Split::HeldOut => "held-out",
            },
            hard: p.hard.iter().map(|h| h.name()).collect(),
            part: p.part,
        })
        .collect();
    Ok((parts, Vec::new()))
}

fn load_dir(dir: &Path) -> anyhow::Result<(Vec<BenchPart>, Vec<Skipped>)> {
    if !dir.is_dir() {
        bail!(
            "--parts {}: not did127, held-out, train, or a folder of part TOML files",
            dir.display()
        );
    }
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .with_context(|| format!("reading the part folder {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    let (mut parts, mut skipped) = (Vec::new(), Vec::new());
    for f in files {
        match Workpiece::load(&f) {
            Ok(part) => {
                let name = part.name().to_string();
                if parts.iter().any(|p: &BenchPart| p.name == name) {
                    skipped.push(Skipped {
                        file: f.display().to_string(),
                        why: format!("a second part named `{name}` (names key the episodes)"),
                    });
                    continue;
                }
                parts.push(BenchPart::user(part));
            }
            Err(e) => skipped.push(Skipped {
                file: f.display().to_string(),
                why: agile_shared::error_chain::one_line(&e),
            }),
        }
    }
    if parts.is_empty() {
        let why: Vec<String> = skipped
            .iter()
            .map(|s| format!("{}: {}", s.file, s.why))
            .collect();
        bail!(
            "no part in {} loaded{}",
            dir.display(),
            if why.is_empty() {
                " (no .toml files)".to_string()
            } else {
                format!(": {}", why.join("; "))
            }
        );
    }
    Ok((parts, skipped))
}
