//! DID-127-sim: 127 parts (75 easy, 52 hard) generated deterministically from a seed, covering
//! the paper's families. Whether a part is hard is measured ([`Workpiece::hard_reasons`]), not
//! declared: easy parts are drawn until they have no reason, hard parts are drawn aiming at one
//! reason and kept only if the measurement confirms at least one.

use crate::geometry::{self, P2};
use crate::workpiece::{
    Appearance, Family, Feature, FeatureKind, FeatureShape, HardReason, Workpiece, WorkpieceFile,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// Seed of the published catalog.
pub const DID127_SEED: u64 = 127;
/// Number of easy parts.
pub const EASY: usize = 75;
/// Number of hard parts.
pub const HARD: usize = 52;

/// Whether a part may be trained on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    /// Base-model training data may be rendered from it.
    Train,
    /// Only for evaluation: never trained on.
    HeldOut,
}

/// One catalog entry.
#[derive(Debug, Clone)]
pub struct CatalogPart {
    /// Index 0..127.
    pub index: usize,
    /// The part.
    pub part: Workpiece,
    /// Measured hardness reasons (empty for easy parts).
    pub hard: Vec<HardReason>,
    /// Train or held-out.
    pub split: Split,
}

impl CatalogPart {
    /// Whether the part is in the hard subset.
    pub fn is_hard(&self) -> bool {
        !self.hard.is_empty()
    }
}

/// Why the catalog could not be generated.
#[derive(Debug, thiserror::Error)]
pub enum CatalogError {
    /// A part kept failing validation: a generator bug, reported rather than looped on.
    #[error("catalog seed {seed}: could not draw a valid {what} part after {tries} tries")]
    Exhausted {
        /// Seed.
        seed: u64,
        /// Easy or hard (and target reason).
        what: String,
        /// Attempts made.
        tries: usize,
    },
}

/// Generates the catalog: indices 0..75 easy, 75..127 hard; every fifth part of each subset is
/// held out from training.
pub fn did127(seed: u64) -> Result<Vec<CatalogPart>, CatalogError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(EASY + HARD);
    const TRIES: usize = 500;
    for k in 0..EASY {
        let part = (0..TRIES)
            .find_map(|_| {
                let family = EASY_FAMILIES[rng.gen_range(0..EASY_FAMILIES.len())];
                let def = draw(&mut rng, family, None, &format!("did-{:03}", out.len()));
                Workpiece::new(def)
                    .ok()
                    .filter(|w| w.hard_reasons().is_empty())
            })
            .ok_or_else(|| CatalogError::Exhausted {
                seed,
                what: "easy".into(),
                tries: TRIES,
            })?;
        out.push(entry(out.len(), part, k));
    }
    for k in 0..HARD {
        let target = HARD_ORDER[k % HARD_ORDER.len()];
        let part = (0..TRIES)
            .find_map(|_| {
                let family = family_for(&mut rng, target);
                let def = draw(
                    &mut rng,
                    family,
                    Some(target),
                    &format!("did-{:03}", out.len()),
                );
                Workpiece::new(def)
                    .ok()
                    .filter(|w| w.hard_reasons().contains(&target))
            })
            .ok_or_else(|| CatalogError::Exhausted {
                seed,
                what: format!("hard ({target:?})"),
                tries: TRIES,
            })?;
        out.push(entry(out.len(), part, k));
    }
    Ok(out)
}

fn entry(index: usize, part: Workpiece, k_in_subset: usize) -> CatalogPart {
    CatalogPart {
        index,
        hard: part.hard_reasons(),
        part,
        split: if k_in_subset % 5 == 4 {
            Split::HeldOut
        } else {
            Split::Train
        },
    }
}

const EASY_FAMILIES: [Family; 9] = [
    Family::Battery,
    Family::Calculator,
    Family::Phone,
    Family::PhoneCase,
    Family::Chip,
    Family::Stamped,
    Family::Casting,
    Family::Ring,
    Family::Irregular,
];

const HARD_ORDER: [HardReason; 6] = [
    HardReason::HeavyOffCentre,
    HardReason::LowFriction,
    HardReason::ThinRim,
    HardReason::Concave,
    HardReason::Reflective,
    HardReason::NearStroke,
];

fn family_for(rng: &mut ChaCha8Rng, r: HardReason) -> Family {
    let pick = |rng: &mut ChaCha8Rng, f: &[Family]| f[rng.gen_range(0..f.len())];
    match r {
        HardReason::HeavyOffCentre => {
            pick(rng, &[Family::Casting, Family::Battery, Family::Calculator])
        }
        HardReason::LowFriction => pick(
            rng,
            &[
                Family::Phone,
                Family::Stamped,
                Family::Chip,
                Family::Battery,
            ],
        ),
        HardReason::ThinRim => pick(rng, &[Family::Pcb, Family::Stamped]),
        HardReason::Concave => pick(
            rng,
            &[
                Family::LBracket,
                Family::TBracket,
                Family::Irregular,
                Family::Chip,
            ],
        ),
        HardReason::Reflective => pick(rng, &[Family::Stamped, Family::Ring, Family::Casting]),
        HardReason::NearStroke => pick(
            rng,
            &[
                Family::Calculator,
                Family::Phone,
                Family::PhoneCase,
                Family::Pcb,
            ],
        ),
    }
}

fn rgb(rng: &mut ChaCha8Rng, lo: u8, hi: u8) -> [u8; 3] {
    [
        rng.gen_range(lo..=hi),
        rng.gen_range(lo..=hi),
        rng.gen_range(lo..=hi),
    ]
}

fn rect(kind: FeatureKind, c: P2, s: P2, angle_deg: f64, rgb: [u8; 3]) -> Feature {
    Feature {
        kind,
        shape: FeatureShape::Rect {
            center_mm: c,
            size_mm: s,
            angle_deg,
        },
        rgb,
    }
}

fn disc(kind: FeatureKind, c: P2, r: f64, rgb: [u8; 3]) -> Feature {
    Feature {
        kind,
        shape: FeatureShape::Circle {
            center_mm: c,
            radius_mm: r,
        },
        rgb,
    }
}

/// Draws one part definition of `family`, pushed toward `hard` when given.
fn draw(
    rng: &mut ChaCha8Rng,
    family: Family,
    hard: Option<HardReason>,
    name: &str,
) -> WorkpieceFile {
    use FeatureKind::*;
    let h = |r: HardReason| hard == Some(r);
    // Easy parts keep clear of every threshold; hard ones cross their target.
    let max_w = if h(HardReason::NearStroke) {
        84.0
    } else {
        70.0
    };
    let min_w_near = 76.0;
    let mut features = Vec::new();
    let (outline, holes, thickness, density_g_cm3): (Vec<P2>, Vec<Vec<P2>>, f64, f64) = match family
    {
        Family::Battery => {
            let (l, w) = (
                rng.gen_range(45.0..90.0),
                rng.gen_range(20.0..40.0f64.min(max_w)),
            );
            let t = rng.gen_range(6.0..14.0);
            features.push(rect(
                Label,
                [0.0, 0.0],
                [l * 0.7, w * 0.75],
                0.0,
                rgb(rng, 150, 255),
            ));
            features.push(rect(
                Pad,
                [l / 2.0 - 3.0, w * 0.2],
                [4.0, 6.0],
                0.0,
                [200, 200, 205],
            ));
            features.push(rect(
                Pad,
                [l / 2.0 - 3.0, -w * 0.2],
                [4.0, 6.0],
                0.0,
                [200, 200, 205],
            ));
            (geometry::rounded_rect(l, w, 2.0, 3), vec![], t, 2.2)
        }
        Family::Calculator | Family::Phone | Family::PhoneCase => {
            let near = h(HardReason::NearStroke);
            let w = if near {
                rng.gen_range(min_w_near..84.0)
            } else {
                rng.gen_range(55.0..max_w)
            };
            let l = rng.gen_range(w * 1.6..w * 2.1).min(170.0);
            let t = match family {
                Family::Calculator => rng.gen_range(8.0..14.0),
                Family::Phone => rng.gen_range(7.0..10.0),
                _ => rng.gen_range(9.0..12.0),
            };
            let mut holes = vec![];
            match family {
                Family::Calculator => {
                    features.push(rect(
                        Screen,
                        [0.0, l * 0.28],
                        [w * 0.75, l * 0.18],
                        0.0,
                        [40, 60, 50],
                    ));
                    for r in 0..4 {
                        for c in 0..4 {
                            let x = (c as f64 - 1.5) * w * 0.2;
                            let y = -(r as f64) * l * 0.12 - l * 0.02;
                            features.push(rect(
                                Button,
                                [x, y],
                                [w * 0.13, l * 0.07],
                                0.0,
                                rgb(rng, 30, 90),
                            ));
                        }
                    }
                }
                Family::Phone => {
                    features.push(rect(
                        Screen,
                        [0.0, 0.0],
                        [w * 0.9, l * 0.88],
                        0.0,
                        [15, 15, 25],
                    ));
                    features.push(disc(Marking, [0.0, l * 0.46], 1.8, [60, 60, 70]));
                }
                _ => {
                    holes.push(
                        geometry::rounded_rect(18.0, 18.0, 4.0, 3)
                            .into_iter()
                            .map(|p| [p[0] - w * 0.22, p[1] + l * 0.33])
                            .rev()
                            .collect(),
                    );
                    features.push(rect(
                        Marking,
                        [0.0, -l * 0.1],
                        [w * 0.35, w * 0.35],
                        45.0,
                        rgb(rng, 120, 255),
                    ));
                    features.push(rect(
                        Label,
                        [0.0, -l * 0.35],
                        [w * 0.6, l * 0.08],
                        0.0,
                        rgb(rng, 180, 255),
                    ));
                }
            }
            let density = match family {
                Family::PhoneCase => 0.25,
                _ => 1.3,
            };
            (
                geometry::rounded_rect(w, l, rng.gen_range(3.0..9.0), 4),
                holes,
                t,
                density,
            )
        }
        Family::Chip => {
            let s = rng.gen_range(16.0..40.0);
            let t = rng.gen_range(2.5..4.5);
            let outline = if h(HardReason::Concave) {
                // Pins as teeth along two sides: a concave outline.
                let pins = 6;
                let pitch = s / pins as f64;
                let mut o: Vec<P2> = vec![[-s / 2.0, -s / 2.0], [s / 2.0, -s / 2.0]];
                for k in 0..pins {
                    let y0 = -s / 2.0 + k as f64 * pitch;
                    o.push([s / 2.0, y0 + pitch * 0.3]);
                    o.push([s / 2.0 + 5.0, y0 + pitch * 0.3]);
                    o.push([s / 2.0 + 5.0, y0 + pitch * 0.7]);
                    o.push([s / 2.0, y0 + pitch * 0.7]);
                }
                o.push([s / 2.0, s / 2.0]);
                o.push([-s / 2.0, s / 2.0]);
                for k in (0..pins).rev() {
                    let y0 = -s / 2.0 + k as f64 * pitch;
                    o.push([-s / 2.0, y0 + pitch * 0.7]);
                    o.push([-s / 2.0 - 5.0, y0 + pitch * 0.7]);
                    o.push([-s / 2.0 - 5.0, y0 + pitch * 0.3]);
                    o.push([-s / 2.0, y0 + pitch * 0.3]);
                }
                o
            } else {
                geometry::rounded_rect(s, s * rng.gen_range(0.7..1.0), 0.8, 2)
            };
            features.push(rect(
                Marking,
                [0.0, 0.0],
                [s * 0.6, s * 0.25],
                0.0,
                [210, 210, 210],
            ));
            features.push(disc(
                Marking,
                [-s * 0.3, s * 0.3],
                s * 0.06,
                [230, 230, 230],
            ));
            (outline, vec![], t, 2.0)
        }
        Family::Pcb => {
            let near = h(HardReason::NearStroke);
            let w = if near {
                rng.gen_range(min_w_near..84.0)
            } else {
                rng.gen_range(35.0..max_w)
            };
            let l = rng.gen_range(w..w * 1.5);
            let t = if h(HardReason::ThinRim) { 1.6 } else { 2.4 };
            let holes = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]
                .iter()
                .map(|s| {
                    let mut c =
                        geometry::circle([s[0] * (w / 2.0 - 4.0), s[1] * (l / 2.0 - 4.0)], 1.6, 10);
                    c.reverse();
                    c
                })
                .collect();
            for _ in 0..rng.gen_range(5..12) {
                let c = [
                    rng.gen_range(-w * 0.3..w * 0.3),
                    rng.gen_range(-l * 0.3..l * 0.3),
                ];
                features.push(rect(
                    Pad,
                    c,
                    [rng.gen_range(3.0..10.0), rng.gen_range(3.0..10.0)],
                    0.0,
                    rgb(rng, 20, 200),
                ));
            }
            features.push(rect(
                Port,
                [0.0, l / 2.0 - 4.0],
                [12.0, 7.0],
                0.0,
                [190, 190, 195],
            ));
            (geometry::rounded_rect(w, l, 1.0, 2), holes, t, 1.85)
        }
        Family::Stamped | Family::Casting | Family::Irregular => {
            // A star-shaped polygon: convex-ish for easy parts, concave for the hard target.
            let n = rng.gen_range(6..11);
            let r0 = rng.gen_range(22.0..42.0);
            let dent = if h(HardReason::Concave) { 0.45 } else { 0.06 };
            let mut outline: Vec<P2> = (0..n)
                .map(|k| {
                    let a = std::f64::consts::TAU * k as f64 / n as f64 + rng.gen_range(-0.1..0.1);
                    let r = if k % 2 == 1 {
                        r0 * (1.0 - rng.gen_range(0.0..dent) - if dent > 0.1 { 0.25 } else { 0.0 })
                    } else {
                        r0 * rng.gen_range(0.9..1.15)
                    };
                    [r * a.cos(), r * a.sin() * rng.gen_range(0.6..0.9)]
                })
                .collect();
            if geometry::min_width(&outline).0 > max_w {
                outline
                    .iter_mut()
                    .for_each(|p| *p = [p[0] * 0.8, p[1] * 0.8]);
            }
            let (t, dens) = match family {
                Family::Casting => (rng.gen_range(10.0..22.0), 2.7),
                Family::Stamped => (
                    if h(HardReason::ThinRim) {
                        rng.gen_range(0.8..1.8)
                    } else {
                        rng.gen_range(2.5..4.0)
                    },
                    7.85,
                ),
                _ => (rng.gen_range(3.0..10.0), 1.2),
            };
            let holes = if family == Family::Stamped {
                vec![geometry::circle([0.0, 0.0], rng.gen_range(3.0..6.0), 12)
                    .into_iter()
                    .rev()
                    .collect()]
            } else {
                vec![]
            };
            features.push(rect(
                Marking,
                [r0 * 0.2, -r0 * 0.1],
                [r0 * 0.5, r0 * 0.2],
                rng.gen_range(-30.0..30.0),
                rgb(rng, 180, 255),
            ));
            features.push(disc(
                Marking,
                [-r0 * 0.3, r0 * 0.15],
                r0 * 0.12,
                rgb(rng, 0, 80),
            ));
            (outline, holes, t, dens)
        }
        Family::LBracket | Family::TBracket => {
            let (a, b) = (rng.gen_range(40.0..70.0), rng.gen_range(12.0..22.0));
            let outline: Vec<P2> = if family == Family::LBracket {
                vec![[0.0, 0.0], [a, 0.0], [a, b], [b, b], [b, a], [0.0, a]]
            } else {
                vec![
                    [-a / 2.0, 0.0],
                    [a / 2.0, 0.0],
                    [a / 2.0, b],
                    [b / 2.0, b],
                    [b / 2.0, a],
                    [-b / 2.0, a],
                    [-b / 2.0, b],
                    [-a / 2.0, b],
                ]
            };
            features.push(rect(
                Label,
                [b * 0.5, b * 0.5],
                [b * 0.8, b * 0.6],
                0.0,
                rgb(rng, 200, 255),
            ));
            features.push(disc(Port, [a * 0.35, b * 0.5], b * 0.22, [30, 30, 30]));
            (outline, vec![], rng.gen_range(3.0..6.0), 2.7)
        }
        Family::Ring => {
            let r = rng.gen_range(20.0..34.0);
            let ri = r * rng.gen_range(0.3..0.55);
            features.push(rect(
                Marking,
                [0.0, (r + ri) / 2.0],
                [5.0, (r - ri) * 0.6],
                0.0,
                rgb(rng, 0, 60),
            ));
            features.push(disc(
                Marking,
                [0.0, -(r + ri) / 2.0],
                (r - ri) * 0.25,
                rgb(rng, 200, 255),
            ));
            (
                geometry::circle([0.0, 0.0], r, 36),
                vec![geometry::circle([0.0, 0.0], ri, 24)
                    .into_iter()
                    .rev()
                    .collect()],
                rng.gen_range(3.0..8.0),
                7.85,
            )
        }
    };
    let (area_mm2, _) = geometry::area_centroid(&outline, &holes);
    let mut mass = area_mm2 * thickness * density_g_cm3 * 1e-6;
    let mut com = [0.0, 0.0];
    if h(HardReason::HeavyOffCentre) {
        // An embedded heavy insert (magnet, counterweight) toward one end.
        mass = mass.max(0.25) * rng.gen_range(1.5..3.0);
        let dir = rng.gen_range(0.0..std::f64::consts::TAU);
        let reach = geometry::width_along(&outline, dir) * 0.25;
        com = [reach * dir.cos(), reach * dir.sin()];
    } else {
        mass = mass.clamp(0.005, 0.5);
        let e = (0.035 / (mass * crate::G_M_S2 / 1000.0)).min(4.0);
        let a = rng.gen_range(0.0..std::f64::consts::TAU);
        let r = rng.gen_range(0.0..e);
        com = [com[0] + r * a.cos(), com[1] + r * a.sin()];
    }
    let friction_table = if h(HardReason::LowFriction) {
        rng.gen_range(0.12..0.28)
    } else {
        rng.gen_range(0.4..0.8)
    };
    let reflectivity = if h(HardReason::Reflective) {
        rng.gen_range(0.65..0.95)
    } else {
        rng.gen_range(0.0..0.4)
    };
    let front = rgb(rng, 40, 220);
    let back = if rng.gen_bool(0.5) {
        front.map(|c| (f64::from(c) * 0.8) as u8)
    } else {
        rgb(rng, 40, 200)
    };
    WorkpieceFile {
        name: name.to_owned(),
        family,
        outline_mm: outline,
        holes_mm: holes,
        thickness_mm: thickness,
        mass_kg: mass,
        com_offset_mm: com,
        friction_table,
        friction_finger: rng.gen_range(0.6..0.9),
        appearance: Appearance {
            front_rgb: front,
            back_rgb: back,
            side_rgb: back.map(|c| (f64::from(c) * 0.85) as u8),
            reflectivity,
        },
        front_features: features,
    }
}
