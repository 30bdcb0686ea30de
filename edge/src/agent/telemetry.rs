//! What the agent's threads hand telemetry, without locks or allocation on the control thread:
//! the loop's statistics in atomics, perception results, and JPEG-encoded colour frames.

use agile_shared::wire::{AnchorDetection, ControlStats};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// Control-loop statistics of the latest window, as f64 bits in atomics: the control thread
/// stores, telemetry loads, neither locks nor allocates.
#[derive(Debug, Default)]
pub struct LoopStats {
    rate_hz: AtomicU64,
    p50_us: AtomicU64,
    p99_us: AtomicU64,
    max_us: AtomicU64,
    misses: AtomicU64,
    cycles: AtomicU64,
}

impl LoopStats {
    pub(super) fn store(&self, s: &ControlStats) {
        let st = |a: &AtomicU64, v: f64| a.store(v.to_bits(), Ordering::Relaxed);
        st(&self.rate_hz, s.rate_hz);
        st(&self.p50_us, s.period_error_p50_us);
        st(&self.p99_us, s.period_error_p99_us);
        st(&self.max_us, s.period_error_max_us);
        self.misses.store(s.deadline_misses, Ordering::Relaxed);
        // Written last, read first: a reader that sees the new count sees the new window.
        self.cycles.store(s.cycles, Ordering::Release);
    }

    /// The latest window (zeros before the first one closes).
    pub fn load(&self) -> ControlStats {
        let cycles = self.cycles.load(Ordering::Acquire);
        let ld = |a: &AtomicU64| f64::from_bits(a.load(Ordering::Relaxed));
        ControlStats {
            rate_hz: ld(&self.rate_hz),
            period_error_p50_us: ld(&self.p50_us),
            period_error_p99_us: ld(&self.p99_us),
            period_error_max_us: ld(&self.max_us),
            deadline_misses: self.misses.load(Ordering::Relaxed),
            cycles,
        }
    }
}

/// One perception result for telemetry.
#[derive(Debug, Clone)]
pub struct AnchorOut {
    /// Exposure time (ns, agent clock).
    pub capture_ns: u64,
    /// The detection, or `None`.
    pub detection: Option<AnchorDetection>,
    /// Inference time (µs).
    pub t_inf_us: u64,
    /// Version of the model that perceived it.
    pub model_version: Arc<String>,
}

/// One colour frame, JPEG-encoded on the perception thread.
#[derive(Debug, Clone)]
pub struct JpegFrame {
    /// Exposure time (ns, agent clock).
    pub capture_ns: u64,
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// The JPEG file.
    pub jpeg: Vec<u8>,
    /// The same capture's depth as a 16-bit PNG file (`telemetry.camera_depth`).
    pub depth_png: Option<Vec<u8>>,
}

/// Encodes an RGB8 image as JPEG.
pub fn encode_jpeg(rgb: &[u8], width: u32, height: u32, quality: u8) -> Result<Vec<u8>, String> {
    let (Ok(w), Ok(h)) = (u16::try_from(width), u16::try_from(height)) else {
        return Err(format!("{width}x{height} is too large for JPEG"));
    };
    let mut out = Vec::with_capacity(rgb.len() / 8);
    jpeg_encoder::Encoder::new(&mut out, quality.clamp(1, 100))
        .encode(rgb, w, h, jpeg_encoder::ColorType::Rgb)
        .map_err(|e| e.to_string())?;
    Ok(out)
}

/// Whether a task runs and how many have ended, as the control thread last stored them (a
/// shadow deployment waits for a task's end before it promotes, and may count tasks).
#[derive(Debug, Default)]
pub struct TaskGauge {
    running: std::sync::atomic::AtomicBool,
    ended: AtomicU64,
}

impl TaskGauge {
    /// Stores whether a task runs now; a task that was running and is not counts as ended.
    pub fn store(&self, running: bool) {
        let was = self.running.swap(running, Ordering::AcqRel);
        if was && !running {
            self.ended.fetch_add(1, Ordering::AcqRel);
        }
    }

    /// Whether a task runs.
    pub fn running(&self) -> bool {
        self.running.load(Ordering::Acquire)
    }

    /// Tasks ended since start.
    pub fn ended(&self) -> u64 {
        self.ended.load(Ordering::Acquire)
    }
}
