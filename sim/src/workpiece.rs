//! The workpiece model: an extruded outline with holes, mass properties, friction, and an
//! appearance whose front face carries the features the back lacks. Loadable from a user's TOML.

use crate::geometry::{self, P2};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Family of industrial part (the paper's DID-127 covers these).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Family {
    /// Prismatic battery cell or pack.
    Battery,
    /// Pocket calculator.
    Calculator,
    /// Phone.
    Phone,
    /// Phone case (a shell with a camera cut-out).
    PhoneCase,
    /// IC package with pins.
    Chip,
    /// Printed circuit board with mounting holes.
    Pcb,
    /// Stamped sheet-metal plate with holes.
    Stamped,
    /// Casting-like thick plate.
    Casting,
    /// L-shaped bracket.
    LBracket,
    /// T-shaped bracket.
    TBracket,
    /// Ring / washer / flange.
    Ring,
    /// Irregular outline.
    Irregular,
}

impl Family {
    /// Every family, in declaration order.
    pub const ALL: [Family; 12] = [
        Family::Battery,
        Family::Calculator,
        Family::Phone,
        Family::PhoneCase,
        Family::Chip,
        Family::Pcb,
        Family::Stamped,
        Family::Casting,
        Family::LBracket,
        Family::TBracket,
        Family::Ring,
        Family::Irregular,
    ];

    /// The family's name as files and command lines spell it (`phone_case`, `l_bracket`).
    pub fn name(self) -> &'static str {
        match self {
            Family::Battery => "battery",
            Family::Calculator => "calculator",
            Family::Phone => "phone",
            Family::PhoneCase => "phone_case",
            Family::Chip => "chip",
            Family::Pcb => "pcb",
            Family::Stamped => "stamped",
            Family::Casting => "casting",
            Family::LBracket => "l_bracket",
            Family::TBracket => "t_bracket",
            Family::Ring => "ring",
            Family::Irregular => "irregular",
        }
    }
}

/// A family name that is not one of [`Family::ALL`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown part family `{0}` (known: battery, calculator, phone, phone_case, chip, pcb, stamped, casting, l_bracket, t_bracket, ring, irregular)")]
pub struct UnknownFamily(pub String);

impl std::str::FromStr for Family {
    type Err = UnknownFamily;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Family::ALL
            .into_iter()
            .find(|f| f.name() == s)
            .ok_or_else(|| UnknownFamily(s.to_owned()))
    }
}

/// A shape drawn on a face, in the part frame (mm).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "snake_case", deny_unknown_fields)]
pub enum FeatureShape {
    /// Rectangle with centre, size and rotation.
    Rect {
        /// Centre (mm).
        center_mm: P2,
        /// Width and height (mm).
        size_mm: P2,
        /// Rotation (degrees).
        #[serde(default)]
        angle_deg: f64,
    },
    /// Disc.
    Circle {
        /// Centre (mm).
        center_mm: P2,
        /// Radius (mm).
        radius_mm: f64,
    },
}

/// What a feature is; labels render with text-like rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FeatureKind {
    /// Printed label with text rows.
    Label,
    /// Metal contact pad or terminal.
    Pad,
    /// Connector port or opening.
    Port,
    /// Printed marking or logo.
    Marking,
    /// Glass display or screen.
    Screen,
    /// Key or button.
    Button,
}

/// A visible feature of the front face. (Unknown keys are refused by [`FeatureShape`], which
/// receives every key but `kind` and `rgb`; serde cannot deny them on a struct with a flattened
/// field.)
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Feature {
    /// What it is.
    pub kind: FeatureKind,
    /// Where and how big.
    #[serde(flatten)]
    pub shape: FeatureShape,
    /// Colour.
    pub rgb: [u8; 3],
}

impl Feature {
    /// Whether the part-frame point `p` (mm) lies on the feature.
    pub fn contains(&self, p: P2) -> bool {
        match &self.shape {
            FeatureShape::Rect {
                center_mm,
                size_mm,
                angle_deg,
            } => {
                let d = geometry::rotate(
                    [p[0] - center_mm[0], p[1] - center_mm[1]],
                    -angle_deg.to_radians(),
                );
                d[0].abs() <= size_mm[0] / 2.0 && d[1].abs() <= size_mm[1] / 2.0
            }
            FeatureShape::Circle {
                center_mm,
                radius_mm,
            } => (p[0] - center_mm[0]).hypot(p[1] - center_mm[1]) <= *radius_mm,
        }
    }
}

/// Colours and optical properties.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Appearance {
    /// Base colour of the front face.
    pub front_rgb: [u8; 3],
    /// Colour of the back face.
    pub back_rgb: [u8; 3],
    /// Colour of the side walls.
    pub side_rgb: [u8; 3],
    /// 0 (matte) ..= 1 (mirror-like metal): specular highlights and depth dropouts at edges.
    #[serde(default)]
    pub reflectivity: f64,
}

/// The TOML layout of a part file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorkpieceFile {
    /// Part name.
    pub name: String,
    /// Family.
    pub family: Family,
    /// Outer outline (mm), any orientation; re-centred on its geometric centroid.
    pub outline_mm: Vec<P2>,
    /// Holes (mm).
    #[serde(default)]
    pub holes_mm: Vec<Vec<P2>>,
    /// Thickness (mm).
    pub thickness_mm: f64,
    /// Mass (kg).
    pub mass_kg: f64,
    /// Centre of mass offset from the geometric centroid, in the front-face plane (mm).
    #[serde(default)]
    pub com_offset_mm: P2,
    /// Coulomb friction coefficient part–table.
    pub friction_table: f64,
    /// Coulomb friction coefficient part–finger pads.
    pub friction_finger: f64,
    /// Appearance.
    pub appearance: Appearance,
    /// Features of the front face.
    #[serde(default)]
    pub front_features: Vec<Feature>,
}

/// Why a part definition is refused.
#[derive(Debug, thiserror::Error)]
pub enum WorkpieceError {
    /// The file could not be read.
    #[error("cannot read part file {file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// OS error.
        #[source]
        source: std::io::Error,
    },
    /// TOML syntax, unknown key or wrong type.
    #[error("part file {file}: {source}")]
    Parse {
        /// The file.
        file: String,
        /// toml's message (names the key and line).
        #[source]
        source: toml::de::Error,
    },
    /// A value is physically impossible or outside what the cell handles.
    #[error("part `{part}`: {field} {message}")]
    Invalid {
        /// Part name.
        part: String,
        /// Field path.
        field: String,
        /// What is wrong.
        message: String,
    },
}

/// Why a part is hard, each decided by a measured property against a fixed threshold
/// (see [`HARDNESS_THRESHOLDS`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HardReason {
    /// Gravity torque of the off-centre mass about the centroid grasp is large.
    HeavyOffCentre,
    /// Table friction too low for a comfortable no-slip pivot.
    LowFriction,
    /// Thin rim: hard to pinch, barely visible in depth.
    ThinRim,
    /// Concave outline: the centroid may be off-material, the rim ambiguous.
    Concave,
    /// Reflective: depth dropouts on edges, specular highlights.
    Reflective,
    /// Narrowest width close to the gripper's 85 mm stroke.
    NearStroke,
}

impl HardReason {
    /// As files and tables spell it (the serialised name: `heavy_off_centre`).
    pub fn name(self) -> &'static str {
        match self {
            HardReason::HeavyOffCentre => "heavy_off_centre",
            HardReason::LowFriction => "low_friction",
            HardReason::ThinRim => "thin_rim",
            HardReason::Concave => "concave",
            HardReason::Reflective => "reflective",
            HardReason::NearStroke => "near_stroke",
        }
    }
}

/// The thresholds behind [`HardReason`], fixed before any experiment.
pub struct HardnessThresholds {
    /// `m·g·|com offset|` at or above this (N·m) is heavy off-centre.
    pub offcentre_torque_nm: f64,
    /// Table friction below this is low.
    pub low_friction: f64,
    /// Thickness below this (mm) is a thin rim.
    pub thin_mm: f64,
    /// Area / convex-hull area below this is concave.
    pub convexity: f64,
    /// Reflectivity at or above this is reflective.
    pub reflectivity: f64,
    /// Minimum width at or above this (mm) is near the stroke.
    pub near_stroke_mm: f64,
}

/// The fixed thresholds.
pub const HARDNESS_THRESHOLDS: HardnessThresholds = HardnessThresholds {
    offcentre_torque_nm: 0.05,
    low_friction: 0.3,
    thin_mm: 2.0,
    convexity: 0.85,
    reflectivity: 0.6,
    near_stroke_mm: 75.0,
};

/// Gripper stroke (Robotiq 2F-85).
pub const GRIPPER_STROKE_MM: f64 = 85.0;

/// A validated workpiece; the outline is centred on its geometric centroid (part frame origin),
/// outer ring counter-clockwise, holes clockwise.
#[derive(Debug, Clone, PartialEq)]
pub struct Workpiece {
    /// The definition, re-centred.
    pub def: WorkpieceFile,
    /// Area (mm²).
    pub area_mm2: f64,
    /// Narrowest caliper width (mm) and its direction (rad): how the gripper closes for a pick.
    pub min_width: (f64, f64),
}

impl Workpiece {
    /// Loads and validates a part file.
    pub fn load(path: &Path) -> Result<Self, WorkpieceError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| WorkpieceError::Io {
            file: file.clone(),
            source,
        })?;
        Self::from_toml(&text, &file)
    }

    /// Parses and validates TOML text; `origin` names the source in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, WorkpieceError> {
        let def: WorkpieceFile = toml::from_str(text).map_err(|source| WorkpieceError::Parse {
            file: origin.to_owned(),
            source,
        })?;
        Self::new(def)
    }

    /// Validates a definition and centres it on its centroid.
    pub fn new(mut def: WorkpieceFile) -> Result<Self, WorkpieceError> {
        let name = def.name.clone();
        let bad = |field: &str, message: String| WorkpieceError::Invalid {
            part: name.clone(),
            field: field.to_owned(),
            message,
        };
        if def.name.trim().is_empty() {
            return Err(bad("name", "must not be empty".into()));
        }
        let all_finite = |r: &[P2]| r.iter().all(|p| p[0].is_finite() && p[1].is_finite());
        if def.outline_mm.len() < 3 || !all_finite(&def.outline_mm) {
            return Err(bad(
                "outline_mm",
                format!(
                    "needs at least 3 finite points (got {})",
                    def.outline_mm.len()
                ),
            ));
        }
        if geometry::self_intersects(&def.outline_mm) {
            return Err(bad("outline_mm", "crosses itself".into()));
        }
        if geometry::signed_area(&def.outline_mm).abs() < 1.0 {
            return Err(bad("outline_mm", "encloses less than 1 mm²".into()));
        }
        geometry::normalize_ring(&mut def.outline_mm, true);
        for (i, h) in def.holes_mm.iter_mut().enumerate() {
            let field = format!("holes_mm[{i}]");
            if h.len() < 3 || !all_finite(h) {
                return Err(bad(&field, "needs at least 3 finite points".into()));
            }
            if geometry::self_intersects(h) {
                return Err(bad(&field, "crosses itself".into()));
            }
            if !h
                .iter()
                .all(|p| geometry::contains(&def.outline_mm, &[], *p))
            {
                return Err(bad(&field, "is not inside outline_mm".into()));
            }
            geometry::normalize_ring(h, false);
        }
        let (area, c) = geometry::area_centroid(&def.outline_mm, &def.holes_mm);
        if area <= 1.0 {
            return Err(bad("holes_mm", "leave less than 1 mm² of material".into()));
        }
        let shift = |p: &mut P2| {
            p[0] -= c[0];
            p[1] -= c[1];
        };
        def.outline_mm.iter_mut().for_each(shift);
        def.holes_mm.iter_mut().flatten().for_each(shift);
        for f in &mut def.front_features {
            match &mut f.shape {
                FeatureShape::Rect { center_mm, .. } | FeatureShape::Circle { center_mm, .. } => {
                    shift(center_mm)
                }
            }
        }
        let positive = |field: &str, v: f64, max: f64| {
            if v.is_finite() && v > 0.0 && v <= max {
                Ok(())
            } else {
                Err(bad(field, format!("must be in (0, {max}] (got {v})")))
            }
        };
        positive("thickness_mm", def.thickness_mm, 60.0)?;
        // The UR5e's rated payload minus the 2F-85 (0.925 kg).
        positive("mass_kg", def.mass_kg, 4.0)?;
        positive("friction_table", def.friction_table, 2.0)?;
        positive("friction_finger", def.friction_finger, 2.0)?;
        let r = def.appearance.reflectivity;
        if !(0.0..=1.0).contains(&r) {
            return Err(bad(
                "appearance.reflectivity",
                format!("must be in 0..=1 (got {r})"),
            ));
        }
        // A centre of mass always lies in the convex hull (for an L it may be off-material).
        let com = def.com_offset_mm;
        let hull = geometry::convex_hull(&def.outline_mm);
        if !(com[0].is_finite() && com[1].is_finite() && geometry::contains(&hull, &[], com)) {
            return Err(bad(
                "com_offset_mm",
                format!("must lie inside the outline's convex hull (got {com:?})"),
            ));
        }
        let min_width = geometry::min_width(&def.outline_mm);
        if min_width.0 > GRIPPER_STROKE_MM {
            return Err(bad(
                "outline_mm",
                format!(
                    "narrowest width {:.1} mm exceeds the gripper stroke {GRIPPER_STROKE_MM} mm",
                    min_width.0
                ),
            ));
        }
        Ok(Self {
            def,
            area_mm2: area,
            min_width,
        })
    }

    /// Part name.
    pub fn name(&self) -> &str {
        &self.def.name
    }

    /// The outline's major axis in the part frame (rad, in (−π/2, π/2]) and its elongation,
    /// the spread along it over that along the minor axis (holes subtract): what a placement
    /// goal's yaw refers to (sim/README.md).
    pub fn principal_axis(&self) -> (f64, f64) {
        geometry::principal_axis(&self.def.outline_mm, &self.def.holes_mm)
    }

    /// Thickness (m).
    pub fn thickness_m(&self) -> f64 {
        self.def.thickness_mm / 1000.0
    }

    /// Area / convex-hull area (1 for convex outlines, ignoring holes).
    pub fn convexity(&self) -> f64 {
        let hull = geometry::convex_hull(&self.def.outline_mm);
        geometry::signed_area(&self.def.outline_mm).abs() / geometry::signed_area(&hull).abs()
    }

    /// Gravity torque of the mass offset about the centroid (N·m).
    pub fn offcentre_torque_nm(&self) -> f64 {
        let e = self.def.com_offset_mm;
        self.def.mass_kg * crate::G_M_S2 * e[0].hypot(e[1]) / 1000.0
    }

    /// Why this part is hard, measured against [`HARDNESS_THRESHOLDS`]; empty for easy parts.
    pub fn hard_reasons(&self) -> Vec<HardReason> {
        let t = &HARDNESS_THRESHOLDS;
        let mut out = Vec::new();
        if self.offcentre_torque_nm() >= t.offcentre_torque_nm {
            out.push(HardReason::HeavyOffCentre);
        }
        if self.def.friction_table < t.low_friction {
            out.push(HardReason::LowFriction);
        }
        if self.def.thickness_mm < t.thin_mm {
            out.push(HardReason::ThinRim);
        }
        if self.convexity() < t.convexity {
            out.push(HardReason::Concave);
        }
        if self.def.appearance.reflectivity >= t.reflectivity {
            out.push(HardReason::Reflective);
        }
        if self.min_width.0 >= t.near_stroke_mm {
            out.push(HardReason::NearStroke);
        }
        out
    }

    /// The outer vertices within [`agile_vision::rim::RIM_TIE`] of the farthest one's distance
    /// from the centroid: the paper's rim anchor on the part alone. The label a frame carries
    /// ([`crate::render::GroundTruth::rim_ties`]) also allows a pixel's footprint of slack and
    /// groups them into corners ([`agile_vision::rim`]).
    pub fn rim_candidates(&self) -> Vec<usize> {
        self.far_vertices(agile_vision::rim::RIM_TIE)
    }

    /// The outer vertices at least `fraction` of the farthest one's distance from the centroid.
    pub fn far_vertices(&self, fraction: f64) -> Vec<usize> {
        let d: Vec<f64> = self
            .def
            .outline_mm
            .iter()
            .map(|p| p[0].hypot(p[1]))
            .collect();
        let max = d.iter().cloned().fold(0.0, f64::max);
        (0..d.len()).filter(|&i| d[i] >= fraction * max).collect()
    }

    /// Unit tangent of the outline at vertex `i` (direction from the previous to the next vertex).
    pub fn tangent_at(&self, i: usize) -> P2 {
        let o = &self.def.outline_mm;
        let n = o.len();
        let (a, b) = (o[(i + n - 1) % n], o[(i + 1) % n]);
        let t = [b[0] - a[0], b[1] - a[1]];
        let l = t[0].hypot(t[1]).max(1e-12);
        [t[0] / l, t[1] / l]
    }

    /// Whether a part-frame point (mm) is on material.
    pub fn contains(&self, p: P2) -> bool {
        geometry::contains(&self.def.outline_mm, &self.def.holes_mm, p)
    }
}
