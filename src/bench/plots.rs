//! The bench's PNG plots (plotters' bitmap backend, encoded with the `png` crate; text in the
//! bundled DejaVu Sans, so no system font or fontconfig is read): success by row with its
//! intervals, times of successes, jerk and TCP jitter, and peak wrist torque, one point per
//! episode.

use super::episode::Record;
use super::summary::RowSummary;
use anyhow::{anyhow, Context};
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};
use std::path::Path;
use std::sync::OnceLock;

const FONT: &str = "dejavu-sans";
const W: u32 = 960;
const H: u32 = 540;

fn font_registered() -> anyhow::Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        let bytes: &'static [u8] = include_bytes!("../../third_party/fonts/DejaVuSans.ttf");
        register_font(FONT, FontStyle::Normal, bytes).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(anyhow!("the bundled DejaVu Sans font did not load"))
    }
}

/// One value per episode, grouped by row.
struct Strip<'a> {
    title: &'a str,
    y_desc: &'a str,
    /// (row index, value, success)
    points: Vec<(usize, f64, bool)>,
}

/// Writes every plot into `dir`; returns the files written.
pub fn write_all(
    dir: &Path,
    rows: &[RowSummary],
    records: &[Record],
) -> anyhow::Result<Vec<String>> {
    font_registered()?;
    let names: Vec<&str> = rows.iter().map(|r| r.row.as_str()).collect();
    let index = |r: &Record| names.iter().position(|n| *n == r.row);
    let strip = |title, y_desc, f: &dyn Fn(&Record) -> Option<f64>| Strip {
        title,
        y_desc,
        points: records
            .iter()
            .filter_map(|r| Some((index(r)?, f(r)?, r.success())))
            .filter(|p| p.1.is_finite())
            .collect(),
    };
    let mut out = Vec::new();
    let mut write = |file: &str, draw: &dyn Fn(&mut Vec<u8>) -> anyhow::Result<()>| {
        let mut buf = vec![0u8; (W * H * 3) as usize];
        draw(&mut buf)?;
        let path = dir.join(file);
        encode_png(&path, &buf).with_context(|| format!("writing {}", path.display()))?;
        out.push(file.to_string());
        Ok::<(), anyhow::Error>(())
    };
    write("success.png", &|buf| success_plot(buf, rows))?;
    let time = strip("Episode time (filled: success)", "time (s)", &|r| {
        Some(r.time_s)
    });
    write("time.png", &|buf| strip_plot(buf, &names, &time))?;
    let jerk = strip("TCP jerk, RMS per episode", "jerk RMS (m/s³)", &|r| {
        Some(r.metrics.jerk_rms_m_s3)
    });
    write("jerk.png", &|buf| strip_plot(buf, &names, &jerk))?;
    let jitter = strip(
        "TCP jitter (measured vs commanded path), RMS per episode",
        "jitter RMS (mm)",
        &|r| Some(r.metrics.jitter_rms_mm),
    );
    write("jitter.png", &|buf| strip_plot(buf, &names, &jitter))?;
    let torque = strip("Peak wrist torque per episode", "torque (N·m)", &|r| {
        Some(r.metrics.peak_wrist_torque_nm)
    });
    write("wrist_torque.png", &|buf| strip_plot(buf, &names, &torque))?;
    Ok(out)
}

fn encode_png(path: &Path, rgb: &[u8]) -> anyhow::Result<()> {
    let file = std::fs::File::create(path)?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), W, H);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header()?.write_image_data(rgb)?;
    Ok(())
}

fn label_of(names: &[&str], x: f64) -> String {
    let i = x.round();
    if (x - i).abs() < 1e-6 && i >= 0.0 {
        names
            .get(i as usize)
            .map_or(String::new(), |s| s.to_string())
    } else {
        String::new()
    }
}

fn success_plot(buf: &mut [u8], rows: &[RowSummary]) -> anyhow::Result<()> {
    let names: Vec<&str> = rows.iter().map(|r| r.row.as_str()).collect();
    let root = BitMapBackend::with_buffer(buf, (W, H)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let n = rows.len().max(1) as f64;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Success by row, 95 % Wilson intervals (all, easy, hard)",
            (FONT, 20),
        )
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(-0.5f64..n - 0.5, 0.0f64..100.0)
        .map_err(|e| anyhow!("{e}"))?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(rows.len().max(2))
        .x_label_formatter(&|x| label_of(&names, *x))
        .y_desc("success (%)")
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 14))
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    let series = [
        (-0.18, BLACK, "all"),
        (0.0, GREEN, "easy"),
        (0.18, RED, "hard"),
    ];
    for (dx, colour, name) in series {
        let pts: Vec<(f64, f64, f64, f64)> = rows
            .iter()
            .enumerate()
            .filter_map(|(i, r)| {
                let rate = match name {
                    "all" => r.all,
                    "easy" => r.easy,
                    _ => r.hard,
                };
                (rate.n > 0).then(|| {
                    (
                        i as f64 + dx,
                        100.0 * rate.k as f64 / rate.n as f64,
                        100.0 * rate.low,
                        100.0 * rate.high,
                    )
                })
            })
            .collect();
        chart
            .draw_series(pts.iter().map(|&(x, _, lo, hi)| {
                PathElement::new(vec![(x, lo), (x, hi)], colour.stroke_width(2))
            }))
            .map_err(|e| anyhow!("{e}"))?;
        chart
            .draw_series(
                pts.iter()
                    .map(|&(x, y, _, _)| Circle::new((x, y), 5, colour.filled())),
            )
            .map_err(|e| anyhow!("{e}"))?
            .label(name)
            .legend(move |(x, y)| Circle::new((x, y), 5, colour.filled()));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font((FONT, 13))
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    root.present().map_err(|e| anyhow!("{e}"))?;
    Ok(())
}

fn strip_plot(buf: &mut [u8], names: &[&str], s: &Strip<'_>) -> anyhow::Result<()> {
    let root = BitMapBackend::with_buffer(buf, (W, H)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let n = names.len().max(1) as f64;
    let top = s.points.iter().map(|p| p.1).fold(0.0, f64::max);
    let top = if top > 0.0 { top * 1.08 } else { 1.0 };
    let mut chart = ChartBuilder::on(&root)
        .caption(s.title, (FONT, 20))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(64)
        .build_cartesian_2d(-0.5f64..n - 0.5, 0.0f64..top)
        .map_err(|e| anyhow!("{e}"))?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(names.len().max(2))
        .x_label_formatter(&|x| label_of(names, *x))
        .y_desc(s.y_desc)
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 14))
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    // Spread each row's points across its column by their order, so equal values stay apart.
    let mut seen = vec![0usize; names.len()];
    let counts: Vec<usize> = (0..names.len())
        .map(|i| s.points.iter().filter(|p| p.0 == i).count())
        .collect();
    let placed: Vec<(f64, f64, bool)> = s
        .points
        .iter()
        .map(|&(i, y, ok)| {
            let k = seen[i];
            seen[i] += 1;
            let spread = if counts[i] > 1 {
                -0.3 + 0.6 * k as f64 / (counts[i] - 1) as f64
            } else {
                0.0
            };
            (i as f64 + spread, y, ok)
        })
        .collect();
    chart
        .draw_series(placed.iter().map(|&(x, y, ok)| {
            let style = if ok {
                BLUE.mix(0.7).filled()
            } else {
                RED.mix(0.8).stroke_width(1)
            };
            Circle::new((x, y), 3, style)
        }))
        .map_err(|e| anyhow!("{e}"))?;
    root.present().map_err(|e| anyhow!("{e}"))?;
    Ok(())
}
