//! The table plane in the safety gate: no pad corner and no point of a held part's underside is
//! commanded more than `safety.table_margin_m` below the table, whatever perception said. The
//! gate refuses such a pose by name; each primitive, planned from observations whose heights
//! are off by ±5 mm, is either refused before it starts (`table_plane`) or keeps pads and part
//! above the table along every path it would command.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_edge::agent::gated_arm::GatedArm;
use agile_edge::anchoring::{anchor, AnchorObservation, Primitive};
use agile_edge::primitives::sequence::{Action, GripperCmd, Phases};
use agile_edge::primitives::{
    check_reach, GripperReading, PickPlace, PivotFlip, Runner, Status, Tick,
};
use agile_edge::servo::safety::{Fault, ToolState};
use agile_edge::servo::SafetyGate;
use agile_shared::config::{EdgeConfig, FlipSupport, SafetyConfig};
use agile_shared::kinematics::UR5E;
use agile_shared::tool::{lowest_pad_z, PAD_HALF_LENGTH_M, TCP_OFFSET_M};
use agile_shared::Face;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

const PERIOD_S: f64 = 0.02;
const MARGIN_M: f64 = 0.001;

fn gate() -> SafetyGate {
    SafetyGate::new(UR5E, TCP_OFFSET_M, SafetyConfig::default()).with_table(0.0)
}

/// The TCP pointing down with its pad tips `tip_z` above the table, turned `roll` about its
/// own x axis (which tips the closing axis y).
fn down(tip_z: f64, roll: f64) -> Isometry3<f64> {
    let r = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), roll);
    let axis = r * Vector3::z();
    Isometry3::from_parts(
        Translation3::from(Vector3::new(0.45, 0.0, tip_z) - axis * PAD_HALF_LENGTH_M),
        r,
    )
}

fn tool(opening_m: f64) -> ToolState {
    ToolState {
        opening_m,
        held: None,
    }
}

#[test]
fn pads_or_a_held_part_below_the_table_are_refused_by_name() {
    let g = gate();
    assert!(g.check_table(&down(0.002, 0.0), &ToolState::open()).is_ok());
    assert!(
        g.check_table(&down(-0.0005, 0.0), &tool(0.0)).is_ok(),
        "within the margin"
    );
    let e = g.check_table(&down(-0.0015, 0.0), &tool(0.0)).unwrap_err();
    assert_eq!(e.code(), "table_plane");
    match e {
        Fault::TablePlane { what, depth_mm, .. } => {
            assert_eq!(what, "pads");
            assert!((depth_mm - 1.5).abs() < 1e-6, "{depth_mm}");
        }
        other => panic!("{other}"),
    }
    // Tipped by 15°: open, the far pad's corner dips 42.5 mm × sin 15° = 11 mm; closed, none.
    let tipped = down(0.003, 15f64.to_radians());
    assert!(g.check_table(&tipped, &tool(0.0)).is_ok());
    let e = g.check_table(&tipped, &ToolState::open()).unwrap_err();
    assert!(e.to_string().contains("pads would be 8.0 mm below"), "{e}");
    assert!((lowest_pad_z(&tipped, 0.085) + 0.0080).abs() < 1e-4);

    // A held part whose underside reaches 2 mm under the table.
    let tcp = down(0.010, 0.0);
    let under = |z: f64| tcp.inverse_transform_point(&Point3::new(0.47, 0.01, z));
    let holding = |z| ToolState {
        opening_m: 0.0,
        held: Some([under(0.004), under(z), under(0.004), under(0.004)]),
    };
    assert!(g.check_table(&tcp, &holding(0.0)).is_ok());
    let e = g.check_table(&tcp, &holding(-0.002)).unwrap_err();
    assert!(
        e.to_string().contains("held part would be 2.0 mm below"),
        "{e}"
    );
    // Not a number is not above the table; a gate with no table checks none.
    let mut nan = tcp;
    nan.translation.z = f64::NAN;
    assert!(g.check_table(&nan, &ToolState::open()).is_err());
    let plain = SafetyGate::new(UR5E, TCP_OFFSET_M, SafetyConfig::default());
    assert!(plain
        .check_table(&down(-0.05, 0.0), &ToolState::open())
        .is_ok());
}

/// Every path `phases` would command, entered as the runner enters them and sampled every
/// millisecond, with the tool as the phases' grips leave it: the lowest pad corner and held
/// point (m above the table).
fn lowest_commanded<P: Phases + Clone>(phases: &P, from: &Isometry3<f64>) -> (f64, f64) {
    let mut p = phases.clone();
    let (mut at, mut opening, mut held) = (*from, 0.085, None::<[Point3<f64>; 4]>);
    let (mut pads, mut part) = (f64::INFINITY, f64::INFINITY);
    for i in 0..phases.phase_names().len() {
        match p.enter(i, &at).unwrap() {
            Action::Move(path) => {
                let n = (path.duration_s() / 0.001).ceil() as usize;
                for k in 0..=n {
                    let tcp = path.at((k as f64 * 0.001).min(path.duration_s()));
                    pads = pads.min(lowest_pad_z(&tcp, opening));
                    if let Some(h) = &held {
                        part = h.iter().map(|q| (tcp * q).z).fold(part, f64::min);
                    }
                }
                at = path.at(path.duration_s());
            }
            Action::Grip(GripperCmd::Close { .. }) => {
                opening = p.grip_opening_m();
                held = Some(p.underside().map(|q| at.inverse_transform_point(&q)));
            }
            Action::Grip(GripperCmd::Open) => (opening, held) = (0.085, None),
        }
    }
    (pads, part)
}

/// `obs` with every measured height off by `dz` (a depth offset): what the plan sees.
fn heights_off(mut obs: AnchorObservation, dz: f64) -> AnchorObservation {
    obs.anchor.z += dz;
    obs.centroid.z += dz;
    if let Some(p) = &mut obs.pivot {
        p.z += dz;
    }
    obs
}

/// A part `h` thick (m) seen with its centroid at (0.45, 0.05): front up, or back up with its
/// rim toward the base and the pivot 50 mm beyond the centroid.
fn part(face: Face, h: f64) -> AnchorObservation {
    let (x, y) = (0.45, 0.05);
    AnchorObservation {
        class: face,
        anchor: match face {
            Face::Front => Point3::new(x, y, h),
            Face::Back => Point3::new(x - 0.05, y, h),
        },
        centroid: Point3::new(x, y, h),
        yaw_rad: 0.0,
        elongation: 2.0,
        tangent: (face == Face::Back).then(Vector3::y),
        normal: Vector3::z(),
        pivot: (face == Face::Back).then(|| Point3::new(x + 0.05, y, 0.0)),
        grip_mid: None,
    }
}

/// Plans `face`'s primitive for a part `h` thick seen with heights off by `dz`, checks it
/// against the gate with the table, and returns the gate's refusal code or the lowest pad and
/// held-part heights along its paths.
fn planned(face: Face, h: f64, dz: f64, support: FlipSupport) -> Result<(f64, f64), &'static str> {
    planned_by(&gate(), face, h, dz, support)
}

/// [`planned`] against gate `g`.
fn planned_by(
    g: &SafetyGate,
    face: Face,
    h: f64,
    dz: f64,
    support: FlipSupport,
) -> Result<(f64, f64), &'static str> {
    let mut cfg = EdgeConfig::default();
    cfg.primitives.flip_support = support;
    let q0 = cfg.task.home_q_rad;
    let tcp = g.tcp(&q0);
    let arm = GatedArm::new(g, q0, PERIOD_S);
    let obs = heights_off(part(face, h), dz);
    let Ok(primitive) = anchor(&obs, cfg.primitives.pre_tilt_deg.to_radians()) else {
        return Err("anchor");
    };
    match primitive {
        Primitive::PickPlace(plan) => {
            let pick = PickPlace::new(plan, &cfg.primitives, [0.45, -0.05], tcp.rotation);
            check_reach(&pick, &tcp, &arm).map_err(|u| u.why)?;
            Ok(lowest_commanded(&pick, &tcp))
        }
        Primitive::PivotFlip(plan) => {
            let flip = PivotFlip::new(plan, &cfg.primitives, tcp.rotation);
            check_reach(&flip, &tcp, &arm).map_err(|u| u.why)?;
            Ok(lowest_commanded(&flip, &tcp))
        }
    }
}

/// Perception's heights off by −5, 0 and +5 mm, on a 0.76 mm card and a 10 mm plate: each plan
/// is refused before it starts or commands nothing below the table by more than the margin,
/// and the plans from true heights all run. Returns the refusals' codes.
fn never_below(face: Face, support: FlipSupport) -> Vec<&'static str> {
    let mut refused = Vec::new();
    for h in [0.00076, 0.010] {
        for dz in [-0.005, 0.0, 0.005] {
            match planned(face, h, dz, support) {
                Ok((pads, part)) => {
                    assert!(
                        pads >= -MARGIN_M - 1e-9,
                        "{face:?} h {h} dz {dz}: pads at {pads}"
                    );
                    assert!(
                        part >= -MARGIN_M - 1e-9,
                        "{face:?} h {h} dz {dz}: part at {part}"
                    );
                    assert!(part.is_finite(), "the grip held the part");
                }
                Err(why) => {
                    assert_ne!(dz, 0.0, "{face:?} h {h}: refused ({why}) on true heights");
                    refused.push(why);
                }
            }
        }
    }
    refused
}

#[test]
fn pick_and_place_with_heights_off_by_5_mm_never_commands_below_the_table() {
    let refused = never_below(Face::Front, FlipSupport::Table);
    // The card seen 5 mm low plans its pads under the table; the gate is what stops it.
    assert!(refused.contains(&"table_plane"), "{refused:?}");
    let plain = SafetyGate::new(UR5E, TCP_OFFSET_M, SafetyConfig::default());
    let (pads, _) = planned_by(&plain, Face::Front, 0.00076, -0.005, FlipSupport::Table).unwrap();
    assert!(
        pads < -MARGIN_M,
        "without the table check the pads reach {pads}"
    );
}

#[test]
fn a_pivot_flip_with_heights_off_by_5_mm_never_commands_below_the_table() {
    never_below(Face::Back, FlipSupport::Table);
}

#[test]
fn a_flip_in_the_air_with_heights_off_by_5_mm_never_commands_below_the_table() {
    never_below(Face::Back, FlipSupport::Air);
}

/// A pick run by its runner with a perfectly tracking arm: the commands carry the held part's
/// underside from the close that took it until the release, as the control loop hands them to
/// the gate before each servo command — at the table while the part lies there, refused once a
/// command would take it 5 mm lower.
#[test]
fn the_runner_carries_the_held_parts_underside_from_the_close_to_the_release() {
    let cfg = EdgeConfig::default();
    let g = gate();
    let q0 = cfg.task.home_q_rad;
    let home = g.tcp(&q0);
    let arm = GatedArm::new(&g, q0, PERIOD_S);
    let Primitive::PickPlace(plan) = anchor(&part(Face::Front, 0.0026), 0.0).unwrap() else {
        panic!("front up must pick");
    };
    let pick = PickPlace::new(plan, &cfg.primitives, [0.45, -0.05], home.rotation);
    let mut runner = Runner::new(pick, home);
    let (mut at, mut gripper) = (
        home,
        GripperReading {
            width_mm: 85.0,
            object: false,
        },
    );
    let (mut held_ticks, mut on_table_ticks, mut lowest) = (0usize, 0usize, f64::INFINITY);
    let mut released = false;
    for _ in 0..20_000 {
        let (cmd, status) = runner.step(&Tick {
            dt_s: PERIOD_S,
            hold: false,
            tcp: at,
            gripper,
            force_n: [0.0; 3],
            observation: None,
            arm: &arm,
        });
        match cmd.gripper {
            Some(GripperCmd::Close { .. }) => {
                gripper = GripperReading {
                    width_mm: 30.0,
                    object: true,
                }
            }
            Some(GripperCmd::Open) => {
                gripper = GripperReading {
                    width_mm: 85.0,
                    object: false,
                };
                released = true;
            }
            None => {}
        }
        let tool = ToolState {
            opening_m: gripper.width_mm / 1000.0,
            held: cmd.held,
        };
        g.check_table(&cmd.tcp, &tool).unwrap();
        if let Some(h) = &cmd.held {
            assert!(!released || gripper.object, "held points after the release");
            held_ticks += 1;
            let low = h
                .iter()
                .map(|q| (cmd.tcp * q).z)
                .fold(f64::INFINITY, f64::min);
            lowest = lowest.min(low);
            if low < 0.0005 {
                // The part on the table (grasp, set-down): 2 mm lower keeps the pads, whose tips
                // are 1.3 mm up, within the margin, and puts the part's underside under it.
                on_table_ticks += 1;
                let lower = Translation3::new(0.0, 0.0, -0.002) * cmd.tcp;
                let e = g.check_table(&lower, &tool).unwrap_err();
                assert!(e.to_string().contains("the held part would be"), "{e}");
            }
        }
        at = cmd.tcp;
        if status == Status::Done {
            break;
        }
    }
    assert!(released, "the pick never released");
    assert!(held_ticks > 50, "held for {held_ticks} ticks");
    assert!(on_table_ticks > 0, "never held on the table");
    // Set down where it was picked up from: the underside reaches the table, not below it.
    assert!(lowest.abs() < 0.0015, "lowest held point {lowest}");
}
