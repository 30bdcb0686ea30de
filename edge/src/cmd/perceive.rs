//! `agile-edge perceive`: one frame through the model, the anchor as JSON.

use agile_edge::perception::{provider, AnchorModel, Perception, SessionSettings};
use agile_shared::config::ExecutionProvider;
use anyhow::{Context, Result};
use std::path::PathBuf;

/// Arguments of `perceive`.
#[derive(clap::Args)]
pub struct Args {
    /// The ONNX anchor model.
    #[arg(long, default_value = "models/anchor-base.onnx")]
    model: PathBuf,
    /// Colour frame: 640×480 8-bit RGB PNG.
    #[arg(long)]
    color: PathBuf,
    /// Depth frame: 640×480 16-bit PNG in millimetres, aligned to colour.
    #[arg(long)]
    depth: PathBuf,
    /// Camera position above the table origin `x,y,z` (m), looking straight down.
    #[arg(long, value_delimiter = ',', default_values_t = [0.45, 0.0, 0.70])]
    camera_m: Vec<f64>,
    /// Detections below this confidence are "no anchor" (the calibrated default of
    /// configs/edge.toml).
    #[arg(long, default_value_t = 0.15)]
    min_confidence: f64,
    /// Views the face head decides Front/Back on: 1 (the frame alone) to 4 (and its three
    /// mirrors), as `perception.face_views`.
    #[arg(long, default_value_t = agile_shared::config::DEFAULT_FACE_VIEWS as u8,
          value_parser = clap::value_parser!(u8).range(1..=4))]
    face_views: u8,
    /// Execution provider: cpu, cuda or tensorrt (tensorrt falls back to cuda, then cpu, each
    /// step logged; the JSON says which one ran).
    #[arg(long, value_enum, default_value_t = ProviderArg::Cpu)]
    execution_provider: ProviderArg,
}

/// `--execution-provider`.
#[derive(Clone, Copy, clap::ValueEnum)]
enum ProviderArg {
    Cpu,
    Cuda,
    Tensorrt,
}

impl From<ProviderArg> for ExecutionProvider {
    fn from(p: ProviderArg) -> Self {
        match p {
            ProviderArg::Cpu => ExecutionProvider::Cpu,
            ProviderArg::Cuda => ExecutionProvider::Cuda,
            ProviderArg::Tensorrt => ExecutionProvider::Tensorrt,
        }
    }
}

pub fn run(a: &Args) -> Result<()> {
    let color = agile_vision::image::RgbImage::load_png(&a.color)
        .with_context(|| format!("reading colour frame {}", a.color.display()))?;
    let depth = agile_vision::image::DepthImage::load_png(&a.depth)
        .with_context(|| format!("reading depth frame {}", a.depth.display()))?;
    let settings = SessionSettings {
        provider: a.execution_provider.into(),
        ..SessionSettings::default()
    };
    let model = AnchorModel::load(&a.model, settings)
        .with_context(|| format!("loading model {}", a.model.display()))?;
    let cam = crate::cmd::camera_arg::overhead(&a.camera_m)?;
    if (color.width, color.height) != (depth.width, depth.height) {
        anyhow::bail!(
            "colour is {}×{} but depth is {}×{}: frames must be aligned",
            color.width,
            color.height,
            depth.width,
            depth.height
        );
    }
    let runs_on = provider::config_name(model.runs_on());
    let mut p =
        Perception::new(model, cam, a.min_confidence).with_face_views(usize::from(a.face_views));
    let out = p
        .perceive(&color.data, &depth.data)
        .context("perceiving the frame")?;
    let json = serde_json::json!({
        "detection": out.detection,
        "rejected": out.rejected,
        "raw": out.raw,
        "memory_face": out.memory_face,
        "t_inf_us": out.t_inf_us,
        "execution_provider": runs_on,
    });
    println!("{}", serde_json::to_string_pretty(&json)?);
    Ok(())
}
