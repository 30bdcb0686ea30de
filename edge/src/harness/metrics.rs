//! The benchmark's per-episode measures, computed from what an episode recorded: the judge's
//! log and every control cycle's state. Definitions (docs/metrics.md states them for readers):
//!
//! - **Jerk**: the measured TCP position, resampled on the control period's grid by linear
//!   interpolation over the cycles' stamps (a stalled loop samples late), smoothed by a centred
//!   moving average of [`JERK_SMOOTHING_SAMPLES`] samples, then the third finite difference;
//!   RMS and peak of its norm over the episode (m/s³).
//! - **TCP jitter**: the measured TCP's distance from the commanded path (forward kinematics of
//!   the joint targets sent), at the constant lag of whole cycles (0..=[`MAX_JITTER_LAG`]) that
//!   makes it smallest, so the servo's steady lag is not counted as jitter; RMS and max (mm).
//! - **Peak wrist torque**: the largest norm of the wrist wrench's torque the arm reported (N·m),
//!   over the episode and over the turns of its flips alone ([`TURN_PHASES`]): the paper's RQ3
//!   reads it "at the flipping instant".
//! - **Collision**: any evidence the judge counts as a collision, whatever verdict took
//!   precedence: fingers deeper than the tolerance, the wrist below the table, a reported
//!   collision, the part pressed in beyond the tolerance.

use super::virtual_time::EpisodeReport;
use crate::agent::sync::StateSample;
use crate::agent::TaskEvent;
use agile_shared::kinematics::UR5E;
use agile_sim::judge::{Criteria, Incident};
use serde::Serialize;

/// Samples of the centred moving average applied before differencing (100 ms at 50 Hz): a
/// third difference of raw 20 ms samples amplifies the servo's step response into noise.
pub const JERK_SMOOTHING_SAMPLES: usize = 5;
/// Largest constant lag (cycles) tried when aligning the measured path to the commanded one.
pub const MAX_JITTER_LAG: usize = 10;
/// The phases in which a flip turns the part over: on the table, or in the air.
pub const TURN_PHASES: [&str; 2] = ["leverage_rotation", "aerial_rotation"];

/// One episode's measures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EpisodeMetrics {
    /// RMS of the TCP jerk's norm (m/s³).
    pub jerk_rms_m_s3: f64,
    /// Peak of the TCP jerk's norm (m/s³).
    pub jerk_peak_m_s3: f64,
    /// RMS distance of the measured TCP from the commanded path (mm).
    pub jitter_rms_mm: f64,
    /// Largest such distance (mm).
    pub jitter_max_mm: f64,
    /// The lag the commanded path was aligned at (control cycles).
    pub jitter_lag_cycles: usize,
    /// Largest wrist torque norm the arm reported (N·m).
    pub peak_wrist_torque_nm: f64,
    /// Largest wrist torque norm while a flip turned the part (N·m); NaN without a flip.
    pub flip_wrist_torque_nm: f64,
    /// Lowest manipulability along the executed path.
    pub min_manipulability: f64,
    /// Whether that fell under the judge's singularity threshold.
    pub singularity: bool,
    /// Whether the judge saw any collision.
    pub collided: bool,
    /// Median measured inference time (ms).
    pub t_inf_p50_ms: f64,
    /// Mean latency the inferences were delivered with (ms): T_inf, or the emulated profile's.
    pub latency_mean_ms: f64,
}

/// Measures `r`, judged under `c`, with the control period `period_s`.
pub fn measure(r: &EpisodeReport, c: &Criteria, period_s: f64) -> EpisodeMetrics {
    let stamps: Vec<f64> = r.states.iter().map(|s| s.stamp_ns as f64 / 1e9).collect();
    let measured: Vec<[f64; 3]> = r.states.iter().map(|s| s.tcp_m).collect();
    let (jerk_rms_m_s3, jerk_peak_m_s3) = jerk(&stamps, &measured, period_s);
    let tool = nalgebra::Translation3::new(0.0, 0.0, agile_shared::tool::TCP_OFFSET_M);
    let commanded: Vec<[f64; 3]> = r
        .states
        .iter()
        .map(|s| (UR5E.fk(&s.q_cmd) * tool).translation.vector.into())
        .collect();
    let (jitter_rms_mm, jitter_max_mm, jitter_lag_cycles) = jitter(&measured, &commanded);
    let peak_wrist_torque_nm = r.states.iter().map(wrist_torque).fold(0.0, f64::max);
    let turns = turn_windows(r);
    let flip_wrist_torque_nm = if turns.is_empty() {
        f64::NAN
    } else {
        r.states
            .iter()
            .filter(|s| turns.iter().any(|w| w.contains(&s.stamp_ns)))
            .map(wrist_torque)
            .fold(0.0, f64::max)
    };
    let log = &r.log;
    let collided = log.min_finger_clearance_m < -c.penetration_tol_m
        || log.min_wrist_clearance_m < 0.0
        || log.max_part_penetration_m > c.penetration_tol_m
        || log
            .incidents
            .iter()
            .any(|i| matches!(i, Incident::Collision { .. }));
    let mut t_inf: Vec<f64> = r.t_inf_us.iter().map(|&u| u as f64 / 1e3).collect();
    t_inf.sort_by(f64::total_cmp);
    EpisodeMetrics {
        jerk_rms_m_s3,
        jerk_peak_m_s3,
        jitter_rms_mm,
        jitter_max_mm,
        jitter_lag_cycles,
        peak_wrist_torque_nm,
        flip_wrist_torque_nm,
        min_manipulability: log.min_manipulability.0,
        singularity: log.min_manipulability.0 < c.min_manipulability,
        collided,
        t_inf_p50_ms: t_inf.get(t_inf.len() / 2).copied().unwrap_or(f64::NAN),
        latency_mean_ms: mean(&r.latency_ms),
    }
}

fn wrist_torque(s: &StateSample) -> f64 {
    norm([s.wrench[3], s.wrench[4], s.wrench[5]])
}

/// The stamp ranges (ns) of every flip's turn: from its phase's start to the next phase's.
pub fn turn_windows(r: &EpisodeReport) -> Vec<std::ops::Range<u64>> {
    let phases: Vec<(u64, &str)> = r
        .events
        .iter()
        .filter_map(|(t, e)| match e {
            TaskEvent::Phase { phase, .. } => Some((*t, *phase)),
            _ => None,
        })
        .collect();
    let end = r.states.last().map_or(0, |s| s.stamp_ns + 1);
    phases
        .iter()
        .enumerate()
        .filter(|(_, (_, p))| TURN_PHASES.contains(p))
        .map(|(i, (t, _))| *t..phases.get(i + 1).map_or(end, |n| n.0))
        .collect()
}

/// The wrist torque over the first flip's turn, as `[progress 0..=1, torque N·m]` at `n`
/// evenly spaced progress points (each the largest torque of the cycles nearest it); empty
/// without a flip.
pub fn turn_torque_profile(r: &EpisodeReport, n: usize) -> Vec<[f64; 2]> {
    let Some(w) = turn_windows(r).into_iter().next() else {
        return Vec::new();
    };
    let samples: Vec<(f64, f64)> = r
        .states
        .iter()
        .filter(|s| w.contains(&s.stamp_ns))
        .map(|s| {
            let span = (w.end - w.start).max(1) as f64;
            ((s.stamp_ns - w.start) as f64 / span, wrist_torque(s))
        })
        .collect();
    if samples.is_empty() || n < 2 {
        return Vec::new();
    }
    let bin = 1.0 / (n - 1) as f64;
    (0..n)
        .filter_map(|k| {
            let at = k as f64 * bin;
            let peak = samples
                .iter()
                .filter(|(p, _)| (p - at).abs() <= bin / 2.0)
                .map(|(_, t)| *t)
                .fold(f64::NAN, f64::max);
            peak.is_finite().then_some([at, peak])
        })
        .collect()
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn mean(x: &[f64]) -> f64 {
    if x.is_empty() {
        f64::NAN
    } else {
        x.iter().sum::<f64>() / x.len() as f64
    }
}

/// RMS and peak jerk norm of `path` sampled at `stamps` (s), on a `period_s` grid.
pub fn jerk(stamps: &[f64], path: &[[f64; 3]], period_s: f64) -> (f64, f64) {
    let grid = resample(stamps, path, period_s);
    let smooth = moving_average(&grid, JERK_SMOOTHING_SAMPLES);
    if smooth.len() < 4 {
        return (0.0, 0.0);
    }
    let dt3 = period_s.powi(3);
    let (mut sum_sq, mut peak) = (0.0, 0.0f64);
    let n = smooth.len() - 3;
    for k in 0..n {
        let mut j = [0.0; 3];
        for (a, jk) in j.iter_mut().enumerate() {
            *jk = (smooth[k + 3][a] - 3.0 * smooth[k + 2][a] + 3.0 * smooth[k + 1][a]
                - smooth[k][a])
                / dt3;
        }
        let m = norm(j);
        sum_sq += m * m;
        peak = peak.max(m);
    }
    ((sum_sq / n as f64).sqrt(), peak)
}

/// `path` at `stamps` linearly interpolated on a uniform grid from the first stamp.
fn resample(stamps: &[f64], path: &[[f64; 3]], period_s: f64) -> Vec<[f64; 3]> {
    let (Some(&t0), Some(&t1)) = (stamps.first(), stamps.last()) else {
        return Vec::new();
    };
    if path.len() != stamps.len() || period_s <= 0.0 {
        return Vec::new();
    }
    let n = ((t1 - t0) / period_s).floor() as usize + 1;
    let mut out = Vec::with_capacity(n);
    let mut i = 0;
    for k in 0..n {
        let t = t0 + k as f64 * period_s;
        while i + 1 < stamps.len() && stamps[i + 1] < t {
            i += 1;
        }
        let j = (i + 1).min(stamps.len() - 1);
        let span = stamps[j] - stamps[i];
        let f = if span > 0.0 {
            ((t - stamps[i]) / span).clamp(0.0, 1.0)
        } else {
            0.0
        };
        out.push(std::array::from_fn(|a| {
            path[i][a] + (path[j][a] - path[i][a]) * f
        }));
    }
    out
}

/// Centred moving average over `n` samples (the ends keep only what has full windows).
fn moving_average(x: &[[f64; 3]], n: usize) -> Vec<[f64; 3]> {
    if n <= 1 || x.len() < n {
        return x.to_vec();
    }
    x.windows(n)
        .map(|w| std::array::from_fn(|a| w.iter().map(|p| p[a]).sum::<f64>() / n as f64))
        .collect()
}

/// RMS and max distance (mm) of `measured[k]` from `commanded[k - lag]` at the best lag.
pub fn jitter(measured: &[[f64; 3]], commanded: &[[f64; 3]]) -> (f64, f64, usize) {
    let mut best = (f64::INFINITY, 0.0, 0);
    let n = measured.len().min(commanded.len());
    for lag in 0..=MAX_JITTER_LAG.min(n.saturating_sub(1)) {
        let d: Vec<f64> = (lag..n)
            .map(|k| {
                let (m, c) = (measured[k], commanded[k - lag]);
                norm([m[0] - c[0], m[1] - c[1], m[2] - c[2]]) * 1000.0
            })
            .collect();
        if d.is_empty() {
            continue;
        }
        let rms = (d.iter().map(|x| x * x).sum::<f64>() / d.len() as f64).sqrt();
        if rms < best.0 {
            best = (rms, d.iter().copied().fold(0.0, f64::max), lag);
        }
    }
    if best.0.is_finite() {
        best
    } else {
        (0.0, 0.0, 0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jerk_of_a_cubic_path_is_its_constant_third_derivative() {
        // x = t³: jerk 6 m/s³ everywhere; the moving average leaves a cubic's third
        // difference unchanged.
        let dt = 0.02;
        let stamps: Vec<f64> = (0..200).map(|k| k as f64 * dt).collect();
        let path: Vec<[f64; 3]> = stamps.iter().map(|t| [t * t * t, 0.0, 0.0]).collect();
        let (rms, peak) = jerk(&stamps, &path, dt);
        assert!((rms - 6.0).abs() < 1e-3, "rms {rms}");
        assert!((peak - 6.0).abs() < 1e-3, "peak {peak}");
    }

    #[test]
    fn a_still_or_uniform_path_has_no_jerk_and_late_samples_are_resampled() {
        let dt = 0.02;
        // Uniform motion sampled irregularly (a stalled loop): still no jerk.
        let stamps: Vec<f64> = [0.0, 0.02, 0.04, 0.165, 0.185, 0.205, 0.33, 0.35, 0.37, 0.39]
            .into_iter()
            .chain((20..60).map(|k| k as f64 * dt))
            .collect();
        let path: Vec<[f64; 3]> = stamps.iter().map(|t| [0.1 * t, 0.0, 0.3]).collect();
        let (rms, peak) = jerk(&stamps, &path, dt);
        assert!(rms < 1e-6 && peak < 1e-6, "{rms} {peak}");
    }

    #[test]
    fn a_step_in_the_path_shows_as_jerk() {
        let dt = 0.02;
        let stamps: Vec<f64> = (0..100).map(|k| k as f64 * dt).collect();
        let path: Vec<[f64; 3]> = (0..100)
            .map(|k| [if k < 50 { 0.0 } else { 0.01 }, 0.0, 0.0])
            .collect();
        let (_, peak) = jerk(&stamps, &path, dt);
        // Smoothed over 5 samples the 10 mm step is a 2 mm-per-sample ramp; its third
        // difference at the ramp's ends is 2 mm / dt³ = 250 m/s³.
        assert!((peak - 250.0).abs() < 1e-6, "peak {peak}");
    }

    #[test]
    fn jitter_ignores_a_constant_lag_and_counts_the_rest() {
        let cmd: Vec<[f64; 3]> = (0..100).map(|k| [k as f64 * 0.001, 0.0, 0.0]).collect();
        // Measured = commanded three cycles late, plus a 0.5 mm wobble on every other sample.
        let meas: Vec<[f64; 3]> = (0..100usize)
            .map(|k| {
                let base = k.saturating_sub(3) as f64 * 0.001;
                let wobble = if k % 2 == 0 { 0.0005 } else { -0.0005 };
                [base, wobble, 0.0]
            })
            .collect();
        let (rms, max, lag) = jitter(&meas, &cmd);
        assert_eq!(lag, 3);
        assert!((rms - 0.5).abs() < 1e-9, "rms {rms}");
        assert!((max - 0.5).abs() < 1e-9, "max {max}");
    }
}
