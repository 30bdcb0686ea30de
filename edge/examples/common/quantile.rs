//! The quantile the benchmark examples report, shared by them.

/// The `p` quantile (0..=1, nearest rank) of `v`, sorting it; NaN when empty.
pub fn q(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}
