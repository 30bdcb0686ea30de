//! The bench's PNG plots (plotters' bitmap backend, encoded with the `png` crate; text in the
//! bundled DejaVu Sans, so no system font or fontconfig is read): success by row with its
//! intervals, times of successes, jerk and TCP jitter, and peak wrist torque, one point per
//! episode; and the wrist torque over the flip's turn, pivot against direct (RQ3). Table IV's
//! error and success against the shot count, the paper's points beside ours.

use super::episode::Record;
use super::summary::RowSummary;
use anyhow::{anyhow, Context};
use plotters::coord::types::RangedCoordf64;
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
    write("flip_torque.png", &|buf| turn_plot(buf, &names, records))?;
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
    legend_drawn(&mut chart)?;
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

/// Colours of the rows in line plots, in table order.
const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// The wrist torque over the first flip's turn of each episode (thin), and each row's mean
/// at every progress point (thick): on the RQ3 extreme parts where any flipped, else on all.
fn turn_plot(buf: &mut [u8], names: &[&str], records: &[Record]) -> anyhow::Result<()> {
    let flipped: Vec<&Record> = records
        .iter()
        .filter(|r| !r.turn_torque.is_empty())
        .collect();
    let extreme: Vec<&Record> = flipped
        .iter()
        .copied()
        .filter(|r| super::summary::is_extreme(r))
        .collect();
    let (shown, which) = if extreme.is_empty() {
        (flipped, "all parts")
    } else {
        (extreme, "extreme parts")
    };
    let root = BitMapBackend::with_buffer(buf, (W, H)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let top = shown
        .iter()
        .flat_map(|r| r.turn_torque.iter().map(|p| p[1]))
        .fold(0.0, f64::max);
    let top = if top > 0.0 { top * 1.08 } else { 1.0 };
    let title = format!("Wrist torque over the flip's turn ({which}; thick: row mean)");
    let mut chart = ChartBuilder::on(&root)
        .caption(title, (FONT, 20))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0f64..1.0, 0.0f64..top)
        .map_err(|e| anyhow!("{e}"))?;
    chart
        .configure_mesh()
        .x_desc("progress through the turn")
        .y_desc("wrist torque (N·m)")
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 14))
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    for (i, name) in names.iter().enumerate() {
        let colour = PALETTE[i % PALETTE.len()];
        let mine: Vec<&&Record> = shown.iter().filter(|r| r.row == *name).collect();
        if mine.is_empty() {
            continue;
        }
        for r in &mine {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    r.turn_torque
                        .iter()
                        .map(|p| (p[0], p[1]))
                        .collect::<Vec<_>>(),
                    colour.mix(0.18).stroke_width(1),
                )))
                .map_err(|e| anyhow!("{e}"))?;
        }
        let mut sums: std::collections::BTreeMap<u64, (f64, usize)> = Default::default();
        for p in mine.iter().flat_map(|r| r.turn_torque.iter()) {
            let e = sums.entry((p[0] * 1e6).round() as u64).or_insert((0.0, 0));
            e.0 += p[1];
            e.1 += 1;
        }
        let mean: Vec<(f64, f64)> = sums
            .iter()
            .map(|(x, (s, n))| (*x as f64 / 1e6, s / *n as f64))
            .collect();
        chart
            .draw_series(std::iter::once(PathElement::new(
                mean,
                colour.stroke_width(3),
            )))
            .map_err(|e| anyhow!("{e}"))?
            .label(format!("{name} ({} turns)", mine.len()))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(3))
            });
    }
    legend_drawn(&mut chart)?;
    root.present().map_err(|e| anyhow!("{e}"))?;
    Ok(())
}

/// Draws the labelled series' legend in the plots' one style.
fn legend_drawn<'a, DB: DrawingBackend + 'a>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
) -> anyhow::Result<()> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font((FONT, 13))
        .draw()
        .map_err(|e| anyhow!("{e}"))
}

/// One model row of Table IV, for its plot.
pub struct FewShotPoint {
    /// Shots (0: the base).
    pub shots: usize,
    /// Model-only anchor error, both faces, Front and Back (px).
    pub model_px: f64,
    /// … Front.
    pub model_front_px: f64,
    /// … Back.
    pub model_back_px: f64,
    /// Closed-loop success (0..=1).
    pub success: f64,
}

/// One value of a [`FewShotPoint`].
type PointValue = fn(&FewShotPoint) -> f64;

/// `table_iv.png`: the model-only anchor error (left) and closed-loop success (right) against
/// N, ours as lines, the paper's `(N, px, success %, min)` as crosses.
pub fn table_iv(
    path: &Path,
    points: &[FewShotPoint],
    paper: &[(usize, f64, f64, f64)],
) -> anyhow::Result<()> {
    font_registered()?;
    let mut buf = vec![0u8; (W * H * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (W, H)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
        let (left, right) = root.split_horizontally(W / 2);
        let x_top = points
            .iter()
            .map(|p| p.shots)
            .chain(paper.iter().map(|p| p.0))
            .max()
            .unwrap_or(1) as f64
            + 0.5;
        let px_top = points
            .iter()
            .flat_map(|p| [p.model_px, p.model_front_px, p.model_back_px])
            .chain(paper.iter().map(|p| p.1))
            .filter(|x| x.is_finite())
            .fold(1.0, f64::max)
            * 1.1;
        let mut err = ChartBuilder::on(&left)
            .caption("Model-only anchor error (median of parts)", (FONT, 16))
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(48)
            .build_cartesian_2d(-0.5f64..x_top, 0.0f64..px_top)
            .map_err(|e| anyhow!("{e}"))?;
        err.configure_mesh()
            .x_desc("shots N (0: the base)")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_desc("px")
            .label_style((FONT, 12))
            .axis_desc_style((FONT, 13))
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        let series: [(&str, RGBColor, PointValue); 3] = [
            ("both faces", PALETTE[0], |p| p.model_px),
            ("Front", PALETTE[2], |p| p.model_front_px),
            ("Back", PALETTE[1], |p| p.model_back_px),
        ];
        for (name, colour, f) in series {
            let line: Vec<(f64, f64)> = points
                .iter()
                .map(|p| (p.shots as f64, f(p)))
                .filter(|p| p.1.is_finite())
                .collect();
            err.draw_series(LineSeries::new(line.clone(), colour.stroke_width(2)))
                .map_err(|e| anyhow!("{e}"))?
                .label(name)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
                });
            err.draw_series(line.iter().map(|&p| Circle::new(p, 4, colour.filled())))
                .map_err(|e| anyhow!("{e}"))?;
        }
        err.draw_series(
            paper
                .iter()
                .map(|p| Cross::new((p.0 as f64, p.1), 6, BLACK.stroke_width(2))),
        )
        .map_err(|e| anyhow!("{e}"))?
        .label("paper")
        .legend(|(x, y)| Cross::new((x + 9, y), 5, BLACK.stroke_width(2)));
        legend_drawn(&mut err)?;
        let mut ok = ChartBuilder::on(&right)
            .caption("Closed-loop success as deployed", (FONT, 16))
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(48)
            .build_cartesian_2d(-0.5f64..x_top, 0.0f64..100.0)
            .map_err(|e| anyhow!("{e}"))?;
        ok.configure_mesh()
            .x_desc("shots N (0: the base)")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&|y| format!("{y:.0}"))
            .y_desc("success (%)")
            .label_style((FONT, 12))
            .axis_desc_style((FONT, 13))
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        let line: Vec<(f64, f64)> = points
            .iter()
            .map(|p| (p.shots as f64, 100.0 * p.success))
            .filter(|p| p.1.is_finite())
            .collect();
        ok.draw_series(LineSeries::new(line.clone(), PALETTE[0].stroke_width(2)))
            .map_err(|e| anyhow!("{e}"))?
            .label("measured")
            .legend(|(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], PALETTE[0].stroke_width(2))
            });
        ok.draw_series(line.iter().map(|&p| Circle::new(p, 4, PALETTE[0].filled())))
            .map_err(|e| anyhow!("{e}"))?;
        ok.draw_series(
            paper
                .iter()
                .map(|p| Cross::new((p.0 as f64, p.2), 6, BLACK.stroke_width(2))),
        )
        .map_err(|e| anyhow!("{e}"))?
        .label("paper")
        .legend(|(x, y)| Cross::new((x + 9, y), 5, BLACK.stroke_width(2)));
        legend_drawn(&mut ok)?;
        root.present().map_err(|e| anyhow!("{e}"))?;
    }
    encode_png(path, &buf).with_context(|| format!("writing {}", path.display()))
}
