//! Which ONNX Runtime execution provider a session runs on: the one configured, else the next
//! of TensorRT → CUDA → CPU that this ONNX Runtime build has and that builds the session. Each
//! step down is logged with its reason, and the provider that runs is kept with the model (for
//! the log, `metrics` and `agile-edge perceive`), so a Jetson that silently ran on its CPU shows.

use super::model::ModelError;
use agile_shared::config::ExecutionProvider;
use ort::ep::{self, ExecutionProvider as _};
use ort::session::Session;
use std::path::PathBuf;

/// How a session is made.
#[derive(Debug, Clone)]
pub struct SessionSettings {
    /// Intra-op threads.
    pub threads: usize,
    /// The provider asked for.
    pub provider: ExecutionProvider,
    /// TensorRT's engine cache (engines take seconds to minutes to build; the cache makes the
    /// next start fast). `None`: no cache.
    pub tensorrt_cache: Option<PathBuf>,
}

impl Default for SessionSettings {
    fn default() -> Self {
        Self {
            threads: 1,
            provider: ExecutionProvider::Cpu,
            tensorrt_cache: None,
        }
    }
}

/// A session and the provider it runs on.
pub struct Built {
    /// The session.
    pub session: Session,
    /// The provider that runs it.
    pub runs_on: ExecutionProvider,
    /// Why each provider tried before it did not run (empty when the one asked for runs).
    pub fell_back: Vec<String>,
}

/// The providers tried for `requested`, best first.
pub fn chain(requested: ExecutionProvider) -> &'static [ExecutionProvider] {
    use ExecutionProvider::{Cpu, Cuda, Tensorrt};
    match requested {
        Tensorrt => &[Tensorrt, Cuda, Cpu],
        Cuda => &[Cuda, Cpu],
        Cpu => &[Cpu],
    }
}

fn name(p: ExecutionProvider) -> &'static str {
    match p {
        ExecutionProvider::Cpu => ep::CPU::NAME,
        ExecutionProvider::Cuda => ep::CUDA::NAME,
        ExecutionProvider::Tensorrt => ep::TensorRT::NAME,
    }
}

fn load_err(e: impl std::fmt::Display) -> ModelError {
    ModelError::Load(e.to_string())
}

/// One attempt: `p` registered on a fresh builder, then the session committed.
fn attempt(
    env: &ort::environment::Environment,
    bytes: &[u8],
    settings: &SessionSettings,
    p: ExecutionProvider,
) -> Result<Session, String> {
    let mut builder = Session::builder(env)
        .map_err(|e| e.to_string())?
        .with_intra_threads(settings.threads.max(1))
        .map_err(|e| e.to_string())?;
    let available = |ok: ort::Result<bool>| match ok {
        Ok(true) => Ok(()),
        Ok(false) => Err(format!(
            "{} is not in this ONNX Runtime build (set ORT_DYLIB_PATH to a GPU build: JetPack's \
             onnxruntime-gpu on a Jetson)",
            name(p)
        )),
        Err(e) => Err(format!("asking ONNX Runtime for {}: {e}", name(p))),
    };
    match p {
        ExecutionProvider::Cpu => {}
        ExecutionProvider::Cuda => {
            available(ep::CUDA::is_available())?;
            ep::CUDA::default()
                .register(&mut builder)
                .map_err(|e| format!("registering {}: {e}", name(p)))?;
        }
        ExecutionProvider::Tensorrt => {
            available(ep::TensorRT::is_available())?;
            // FP16 where the GPU has fast FP16 (TensorRT keeps FP32 layers where it does not).
            let mut trt = ep::TensorRT::default().with_fp16(true);
            if let Some(dir) = &settings.tensorrt_cache {
                trt = trt
                    .with_engine_cache(true)
                    .with_engine_cache_path(dir.display())
                    .with_timing_cache(true)
                    .with_timing_cache_path(dir.display());
            }
            trt.register(&mut builder)
                .map_err(|e| format!("registering {}: {e}", name(p)))?;
        }
    }
    builder
        .commit_from_memory(bytes)
        .map_err(|e| format!("building the session on {}: {e}", name(p)))
}

/// Builds a session on the best provider of `settings.provider`'s chain that works.
pub fn build(
    env: &ort::environment::Environment,
    bytes: &[u8],
    settings: &SessionSettings,
) -> Result<Built, ModelError> {
    let mut fell_back = Vec::new();
    for &p in chain(settings.provider) {
        match attempt(env, bytes, settings, p) {
            Ok(session) => {
                return Ok(Built {
                    session,
                    runs_on: p,
                    fell_back,
                })
            }
            // The CPU is the last resort: its failure is the model's, not a provider's.
            Err(e) if p == ExecutionProvider::Cpu => return Err(load_err(e)),
            Err(e) => fell_back.push(e),
        }
    }
    // `chain` always ends with the CPU, which returns above either way.
    Err(load_err("no execution provider to try"))
}

/// The provider's name as the configuration writes it (`cpu`, `cuda`, `tensorrt`).
pub fn config_name(p: ExecutionProvider) -> &'static str {
    match p {
        ExecutionProvider::Cpu => "cpu",
        ExecutionProvider::Cuda => "cuda",
        ExecutionProvider::Tensorrt => "tensorrt",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_chain_ends_on_the_cpu_and_starts_with_what_was_asked() {
        for p in [
            ExecutionProvider::Cpu,
            ExecutionProvider::Cuda,
            ExecutionProvider::Tensorrt,
        ] {
            let c = chain(p);
            assert_eq!(c.first(), Some(&p));
            assert_eq!(c.last(), Some(&ExecutionProvider::Cpu));
        }
        assert_eq!(chain(ExecutionProvider::Tensorrt).len(), 3);
    }
}
