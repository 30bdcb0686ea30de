//! `agile-edge calibrate`: hand-eye calibration of the cell's camera (eye-to-hand) with a
//! checkerboard on the tool; prints the camera's pose in the arm's base with its residuals,
//! writes a report, and with `--write` puts the pose and the fitted table into the config's
//! `[camera]` and the table's height under the view's middle into `[primitives] table_z_m`.

use agile_edge::calibrate::{calibrate, Outcome, Settings};
use agile_edge::drivers::ServoSettings;
use agile_edge::servo::SafetyGate;
use agile_shared::config::{BackendKind, EdgeConfig, Override, PoseConfig, TableConfig};
use agile_shared::kinematics::UR5E;
use agile_shared::tool::TCP_OFFSET_M;
use agile_vision::calib::Board;
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};

/// Arguments of `calibrate`.
#[derive(clap::Args)]
pub struct Args {
    /// The edge TOML file (`[backend]` says which cell; `--write` updates its `[camera]`).
    #[arg(long, default_value = "configs/edge.toml")]
    config: PathBuf,
    /// Override a config value, validated as in the file (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<Override>,
    /// Views to plan (at least 6 must show the board).
    #[arg(long, default_value_t = 12)]
    views: usize,
    /// Inner corners of the board along its long side.
    #[arg(long, default_value_t = 9)]
    board_cols: usize,
    /// Inner corners along its short side (cols + rows must be odd).
    #[arg(long, default_value_t = 6)]
    board_rows: usize,
    /// Side of a printed square, measured on the print (mm).
    #[arg(long, default_value_t = 20.0)]
    square_mm: f64,
    /// White border around the squares (mm).
    #[arg(long, default_value_t = 12.0)]
    margin_mm: f64,
    /// Where the board's centre sits beyond the TCP along the approach axis, face against it
    /// (mm): the plan's assumption, the solve finds the real mount.
    #[arg(long, default_value_t = 20.0)]
    mount_offset_mm: f64,
    /// The report (TOML: the pose, the board on the flange, residuals per view).
    #[arg(long, default_value = "out/calibration.toml")]
    out: PathBuf,
    /// Also write the camera pose into the config file's `[camera] base_from_camera`
    /// (comments and the rest of the file kept).
    #[arg(long)]
    write: bool,
}

/// Runs `agile-edge calibrate`.
pub fn run(a: &Args) -> Result<()> {
    let cfg = EdgeConfig::load_with(&a.config, &a.overrides)?;
    let settings = Settings {
        board: Board {
            cols: a.board_cols,
            rows: a.board_rows,
            square_m: a.square_mm * 1e-3,
            margin_m: a.margin_mm * 1e-3,
        },
        views: a.views,
        mount_offset_m: a.mount_offset_mm * 1e-3,
        ..Settings::default()
    };
    settings.board.validate()?;
    if a.views < agile_edge::calibrate::MIN_VIEWS {
        bail!(
            "--views {}: at least {} are needed",
            a.views,
            agile_edge::calibrate::MIN_VIEWS
        );
    }
    let gate = SafetyGate::new(UR5E, TCP_OFFSET_M, cfg.safety.clone());
    let servo = ServoSettings {
        t_s: 1.0 / cfg.control.rate_hz,
        lookahead_s: cfg.control.servo_lookahead_s,
        gain: cfg.control.servo_gain,
    };
    let out = match cfg.backend.kind {
        BackendKind::Sim => sim(&cfg, gate, servo, &settings)?,
        BackendKind::Real => {
            let rig = agile_edge::drivers::real::rig(&cfg)
                .with_context(|| format!("the real cell of {}", a.config.display()))?;
            let mut camera = rig.camera;
            calibrate(rig.arm, &mut camera, gate, servo, &settings).with_context(|| {
                format!(
                    "calibrating with UR {} and camera {}",
                    cfg.backend.ur.host, cfg.backend.camera.id
                )
            })?
        }
    };
    print_summary(&out);
    write_report(&a.out, &out, &settings)?;
    println!("report: {}", a.out.display());
    if a.write {
        write_config(&a.config, &out)?;
        println!(
            "wrote [camera] (and [primitives] table_z_m where the table was fitted) into {}; the agent uses them from its next start",
            a.config.display()
        );
    } else {
        println!("to use it: --write, or copy [camera] from the report into the edge config");
    }
    Ok(())
}

/// The simulated cell, with the board mounted as a person would fix it: near, not exactly at,
/// where the plan assumes ([`mounted_by_hand`](agile_edge::calibrate::plan::mounted_by_hand)).
#[cfg(feature = "sim")]
fn sim(
    cfg: &EdgeConfig,
    gate: SafetyGate,
    servo: ServoSettings,
    settings: &Settings,
) -> Result<Outcome> {
    use agile_edge::calibrate::plan::mounted_by_hand;
    use agile_edge::drivers::sim::{cell_parts, realtime_cell};
    let parts = cell_parts(&cfg.backend.parts)?;
    let (rig, operator) = realtime_cell(cfg.task.home_q_rad, cfg.backend.sim_seed, parts)?;
    let mount = mounted_by_hand(&settings.board, settings.mount_offset_m);
    operator
        .cell()
        .lock()
        .mount_board(Some((settings.board, mount)));
    let mut camera = rig.camera;
    calibrate(rig.arm, &mut camera, gate, servo, settings)
        .context("calibrating on the simulated cell")
}

#[cfg(not(feature = "sim"))]
fn sim(_: &EdgeConfig, _: SafetyGate, _: ServoSettings, _: &Settings) -> Result<Outcome> {
    bail!("backend.kind = \"sim\", but this agile-edge was built without the simulator (cargo feature `sim`)")
}

fn print_summary(out: &Outcome) {
    let s = &out.solution;
    let t = s.base_from_camera.translation.vector;
    let (rx, ry, rz) = s.base_from_camera.rotation.euler_angles();
    println!(
        "calibrated from {} of {} views: RMS reprojection {:.3} px",
        out.used, out.planned, s.rms_px
    );
    println!(
        "camera in the base: ({:.4}, {:.4}, {:.4}) m, roll/pitch/yaw ({:.3}, {:.3}, {:.3})°",
        t.x,
        t.y,
        t.z,
        rx.to_degrees(),
        ry.to_degrees(),
        rz.to_degrees()
    );
    let (mm, deg) = out.change();
    println!("moved {mm:.2} mm and {deg:.3}° from the camera driver's pose");
    println!("view  board seen vs. placed by the arm   reprojection");
    for (k, ((mm, deg), px)) in s.residuals.iter().zip(&s.reprojection_px).enumerate() {
        println!("{k:>4}  {mm:>8.3} mm {deg:>8.4}°              {px:>6.3} px");
    }
    for d in &out.dropped {
        println!("dropped: {d}");
    }
    match &out.table {
        Ok(t) => {
            let [x, y] = view_centre(out);
            println!(
                "table: {:.2} mm under the image centre ({x:.3}, {y:.3}) m, tilted {:.3}°, RMS {:.2} mm over {:.0} % of the depth",
                t.table.z_at(x, y) * 1e3,
                t.table.tilt_deg(),
                t.rms_m * 1e3,
                t.inlier_fraction * 100.0
            );
        }
        Err(e) => println!("table: not fitted: {e}"),
    }
}

/// Where the calibrated camera's optical axis meets the base's z = 0 plane (the middle of the
/// workspace it sees): where `[primitives] table_z_m` is read off the fitted table.
fn view_centre(out: &Outcome) -> [f64; 2] {
    let cam = out.camera();
    let (o, d) = cam.world_ray(&nalgebra::Point2::new(cam.intrinsics.cx, cam.intrinsics.cy));
    if d.z.abs() < 1e-6 {
        return [o.x, o.y];
    }
    let t = -o.z / d.z;
    [o.x + d.x * t, o.y + d.y * t]
}

#[derive(serde::Serialize)]
struct Report<'a> {
    camera: CameraSection,
    calibration: Details<'a>,
}

#[derive(serde::Serialize)]
struct CameraSection {
    base_from_camera: PoseConfig,
    #[serde(skip_serializing_if = "Option::is_none")]
    table: Option<TableConfig>,
}

/// The fitted table as the config holds it.
fn table_config(out: &Outcome) -> Option<TableConfig> {
    out.table.as_ref().ok().map(|t| TableConfig {
        z0_m: t.table.z0_m,
        dz_dx: t.table.dz_dx,
        dz_dy: t.table.dz_dy,
    })
}

#[derive(serde::Serialize)]
struct Details<'a> {
    views_planned: usize,
    views_used: usize,
    rms_px: f64,
    residual_mm: Vec<f64>,
    residual_deg: Vec<f64>,
    reprojection_px: Vec<f64>,
    dropped: &'a [String],
    flange_from_board: PoseConfig,
    driver_base_from_camera: PoseConfig,
    board: Board,
}

fn write_report(path: &Path, out: &Outcome, settings: &Settings) -> Result<()> {
    let s = &out.solution;
    let report = Report {
        camera: CameraSection {
            base_from_camera: PoseConfig::from(&s.base_from_camera),
            table: table_config(out),
        },
        calibration: Details {
            views_planned: out.planned,
            views_used: out.used,
            rms_px: s.rms_px,
            residual_mm: s.residuals.iter().map(|r| r.0).collect(),
            residual_deg: s.residuals.iter().map(|r| r.1).collect(),
            reprojection_px: s.reprojection_px.clone(),
            dropped: &out.dropped,
            flange_from_board: PoseConfig::from(&s.flange_from_board),
            driver_base_from_camera: PoseConfig::from(&out.reported.world_from_camera),
            board: settings.board,
        },
    };
    let text = format!(
        "# agile-edge calibrate: the camera's pose in the arm's base ([camera] goes into the edge config)\n{}",
        toml::to_string_pretty(&report).context("rendering the report")?
    );
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

/// The config's `[name]` section, made when the file has none.
fn section<'a>(
    doc: &'a mut toml_edit::DocumentMut,
    name: &str,
    path: &Path,
) -> Result<&'a mut dyn toml_edit::TableLike> {
    match doc
        .entry(name)
        .or_insert_with(|| toml_edit::Item::Table(toml_edit::Table::new()))
        .as_table_like_mut()
    {
        Some(t) => Ok(t),
        None => bail!("{}: `{name}` is not a table", path.display()),
    }
}

/// Sets `[camera] base_from_camera` in the config file, keeping everything else as written;
/// the new file must load before it replaces the old one.
fn write_config(path: &Path, out: &Outcome) -> Result<()> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut doc: toml_edit::DocumentMut = text
        .parse()
        .with_context(|| format!("parsing {}", path.display()))?;
    let pose = PoseConfig::from(&out.solution.base_from_camera);
    let mut inline = toml_edit::InlineTable::new();
    let arr = |v: &[f64]| {
        let mut a = toml_edit::Array::new();
        for x in v {
            a.push(*x);
        }
        toml_edit::Value::Array(a)
    };
    inline.insert("position_m", arr(&pose.position_m));
    inline.insert("orientation_xyzw", arr(&pose.orientation_xyzw));
    let table = section(&mut doc, "camera", path)?;
    table.insert(
        "base_from_camera",
        toml_edit::Item::Value(toml_edit::Value::InlineTable(inline)),
    );
    if let Ok(fit) = &out.table {
        let t = fit.table;
        let mut plane = toml_edit::InlineTable::new();
        plane.insert("z0_m", t.z0_m.into());
        plane.insert("dz_dx", t.dz_dx.into());
        plane.insert("dz_dy", t.dz_dy.into());
        table.insert(
            "table",
            toml_edit::Item::Value(toml_edit::Value::InlineTable(plane)),
        );
        // The primitives plan to one height: the table's under the middle of the view.
        let [x, y] = view_centre(out);
        section(&mut doc, "primitives", path)?.insert("table_z_m", toml_edit::value(t.z_at(x, y)));
    }
    let new = doc.to_string();
    let tmp = path.with_extension("toml.calibrate-tmp");
    std::fs::write(&tmp, &new).with_context(|| format!("writing {}", tmp.display()))?;
    if let Err(e) = EdgeConfig::load(&tmp) {
        let _ = std::fs::remove_file(&tmp);
        bail!(
            "the updated config would not load, {} left as it was: {e}",
            path.display()
        );
    }
    std::fs::rename(&tmp, path).with_context(|| format!("replacing {}", path.display()))
}
