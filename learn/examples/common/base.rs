//! The flags the benchmark examples share: which base model, which unseen parts, which seed.

use agile_learn::fewshot::unseen::PartKind;
use std::path::{Path, PathBuf};

/// The base model and the unseen parts a benchmark runs on.
#[derive(clap::Args)]
pub struct PartsArgs {
    /// The base model (its manifest `<stem>.json` beside it; default the shipped
    /// `models/anchor-base.onnx`).
    #[arg(long)]
    pub base: Option<PathBuf>,
    /// How many unseen parts (the first of those `--kind` takes).
    #[arg(long)]
    pub parts: Option<usize>,
    /// Seed of the shots and frames.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Which unseen parts: `any`, `easy` or `hard` held-out parts, or `family:NAME`, every
    /// part of a family the base was trained without.
    #[arg(long, default_value = "any")]
    pub kind: PartKind,
}

impl PartsArgs {
    /// The base model's path.
    pub fn base_path(&self) -> PathBuf {
        self.base.clone().unwrap_or_else(|| {
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/anchor-base.onnx")
        })
    }
}
