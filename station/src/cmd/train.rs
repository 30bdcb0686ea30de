//! `agile-station train-base`: the base model from DID-127-sim training frames, exported to ONNX
//! with its manifest (the training itself is `agile_learn::base`).

pub use agile_learn::base::cli::Args;

/// Runs `train-base`.
pub fn run(a: &Args) -> anyhow::Result<()> {
    Ok(agile_learn::base::cli::run(a)?)
}
