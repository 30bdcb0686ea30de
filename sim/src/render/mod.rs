//! The RGB-D renderer of the fixed overhead camera: ray casting against the table plane and the
//! extruded part, Lambert + Blinn–Phong shading with a cast shadow, the stereo depth noise model,
//! depth dropouts on reflective edges, and per-frame ground truth.

mod board;
mod look;
mod noise;
mod truth;

pub use agile_vision::image::{DepthImage, ImageError, RgbImage};
pub use look::Look;
pub use noise::{depth_std_m, standard_normal, value_noise};
pub use truth::GroundTruth;

use crate::geometry;
use crate::pose::PartPose;
use crate::workpiece::{FeatureKind, FeatureShape, Workpiece};
use agile_shared::Face;
use agile_vision::camera::MountedCamera;
use nalgebra::{Point2, Point3, Vector3};
use rand::Rng;
use std::sync::{Arc, Mutex, PoisonError};

/// Table textures kept per renderer: a handful of looks in flight at once (one per episode a
/// thread runs) without the cache growing with every look ever seen.
const TABLE_TEXTURES_KEPT: usize = 4;

/// One rendered frame with its ground truth.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Colour image.
    pub color: RgbImage,
    /// Depth image (camera depth units; 0 = no depth).
    pub depth: DepthImage,
    /// What is really there.
    pub truth: GroundTruth,
}

/// A renderer for one mounted camera; precomputes the per-pixel rays.
pub struct Renderer {
    camera: MountedCamera,
    origin: Point3<f64>,
    rays: Vec<Vector3<f64>>,
    /// Per pixel, the ray's component along the optical axis: depth = t · axial.
    axial: Vec<f64>,
    /// The table's texture gain per pixel for recent looks, newest last: the table and the
    /// camera do not move, so a look's texture is the same in every frame, and computing it
    /// was most of a frame's time.
    table_textures: Mutex<Vec<(TableKey, Arc<Vec<f64>>)>>,
}

/// What the table's texture depends on.
type TableKey = u64;

/// Which surface a pixel's ray hits first.
#[derive(Clone, Copy, PartialEq)]
enum Hit {
    Table,
    Top,
    Side,
}

impl Renderer {
    /// Prepares a renderer for `camera`.
    pub fn new(camera: MountedCamera) -> Self {
        let (w, h) = (camera.intrinsics.width, camera.intrinsics.height);
        let mut rays = Vec::with_capacity(w as usize * h as usize);
        let mut origin = Point3::origin();
        let axis = camera.world_from_camera.rotation * Vector3::z();
        for v in 0..h {
            for u in 0..w {
                let (o, d) = camera.world_ray(&Point2::new(f64::from(u) + 0.5, f64::from(v) + 0.5));
                origin = o;
                rays.push(d);
            }
        }
        let axial = rays.iter().map(|d| d.dot(&axis)).collect();
        Self {
            camera,
            origin,
            rays,
            axial,
            table_textures: Mutex::new(Vec::new()),
        }
    }

    /// The table texture's gain per pixel under `look` (0 where the ray misses the table).
    fn table_texture(&self, look: &Look) -> Arc<Vec<f64>> {
        let key = look.table_seed;
        // A poisoned lock only means another thread panicked mid-push; the list is still valid.
        let mut kept = self
            .table_textures
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        if let Some((_, t)) = kept.iter().find(|(k, _)| *k == key) {
            return t.clone();
        }
        let o = self.origin;
        let gains = self
            .rays
            .iter()
            .map(|d| {
                if d.z >= -1e-9 {
                    return 0.0;
                }
                let p = o + d * (o.z / -d.z);
                let tex = 0.6 * value_noise(p.x * 200.0, p.y * 40.0, look.table_seed)
                    + 0.4 * value_noise(p.x * 900.0, p.y * 900.0, look.table_seed ^ 7);
                0.88 + 0.24 * tex
            })
            .collect::<Vec<_>>();
        let gains = Arc::new(gains);
        if kept.len() >= TABLE_TEXTURES_KEPT {
            kept.remove(0);
        }
        kept.push((key, gains.clone()));
        gains
    }

    /// The camera this renderer images through.
    pub fn camera(&self) -> &MountedCamera {
        &self.camera
    }

    /// Renders `part` at `pose` under `look`; `rng` drives the sensor noise only, so the same
    /// scene, look and seed give the same frame.
    pub fn render(
        &self,
        part: &Workpiece,
        pose: &PartPose,
        look: &Look,
        rng: &mut impl Rng,
    ) -> Frame {
        let intr = &self.camera.intrinsics;
        let (w, h) = (intr.width as usize, intr.height as usize);
        let thick = part.thickness_m();
        let mut color = RgbImage::new(intr.width, intr.height);
        let mut depth = DepthImage {
            width: intr.width,
            height: intr.height,
            data: vec![0; w * h],
        };
        let mut mask = vec![0u8; w * h];
        let bbox = self.part_bbox(part, pose);
        let shadow_box = self.shadow_bbox(part, pose, look);
        let view_half = |p: &Point3<f64>| (self.origin - p).normalize();
        let o = self.origin;
        let outline = &part.def.outline_mm;
        let holes = &part.def.holes_mm;
        let reflect = part.def.appearance.reflectivity;
        let table_gain = self.table_texture(look);

        for v in 0..h {
            for u in 0..w {
                let i = v * w + u;
                let d = self.rays[i];
                if d.z >= -1e-9 {
                    continue; // looking at or above the horizon: nothing to see
                }
                let inside_box = |b: &Option<[usize; 4]>| {
                    b.is_some_and(|b| u >= b[0] && u <= b[2] && v >= b[1] && v <= b[3])
                };
                let t_table = o.z / -d.z;
                let mut hit = Hit::Table;
                let mut t_hit = t_table;
                let mut part_uv = [0.0, 0.0];
                if inside_box(&bbox) {
                    let t_top = (o.z - thick) / -d.z;
                    let p = o + d * t_top;
                    let uv = pose.world_to_part_mm(p.x, p.y);
                    if part.contains(uv) {
                        hit = Hit::Top;
                        t_hit = t_top;
                        part_uv = uv;
                    } else {
                        let q = o + d * t_table;
                        if part.contains(pose.world_to_part_mm(q.x, q.y)) {
                            // The ray enters the prism through a side wall: bisect for it.
                            let (mut lo, mut hi) = (t_top, t_table);
                            for _ in 0..12 {
                                let mid = 0.5 * (lo + hi);
                                let m = o + d * mid;
                                if part.contains(pose.world_to_part_mm(m.x, m.y)) {
                                    hi = mid;
                                } else {
                                    lo = mid;
                                }
                            }
                            hit = Hit::Side;
                            t_hit = hi;
                        }
                    }
                }
                let p = o + d * t_hit;
                let n = Vector3::z();
                let diffuse = n.dot(&look.to_light).max(0.0);
                let (albedo, spec_gain) = match hit {
                    Hit::Table => {
                        let g = table_gain[i];
                        (look.table_rgb.map(|c| f64::from(c) / 255.0 * g), 0.0)
                    }
                    Hit::Top => {
                        mask[i] = 1;
                        let (a, s) = face_albedo(part, pose.face, part_uv);
                        (gain(a, look.part_albedo_gain), s * reflect.max(0.1))
                    }
                    Hit::Side => {
                        mask[i] = 1;
                        let a = part.def.appearance.side_rgb.map(|c| f64::from(c) / 255.0);
                        (gain(a, look.part_albedo_gain), 0.0)
                    }
                };
                let mut shade = match hit {
                    Hit::Side => look.ambient + 0.5 * look.light,
                    _ => look.ambient + look.light * diffuse,
                };
                if hit == Hit::Table && look.shadows && inside_box(&shadow_box) {
                    // The table point is shadowed if the ray toward the light crosses the top face.
                    let s = thick / look.to_light.z.max(1e-3);
                    let q = p + look.to_light * s;
                    if part.contains(pose.world_to_part_mm(q.x, q.y)) {
                        shade = look.ambient + look.light * diffuse * 0.15;
                    }
                }
                let mut rgb = [0.0; 3];
                let spec = if spec_gain > 0.0 {
                    let half = (look.to_light + view_half(&p)).normalize();
                    spec_gain * look.light * n.dot(&half).max(0.0).powi(60)
                } else {
                    0.0
                };
                for c in 0..3 {
                    let mut x = (albedo[c] * shade + spec) * look.tint[c] * 255.0;
                    if look.color_noise_std > 0.0 {
                        x += look.color_noise_std * noise::gaussian(rng);
                    }
                    rgb[c] = noise::round_half_away(x).clamp(0.0, 255.0);
                }
                color.data[i * 3..i * 3 + 3].copy_from_slice(&rgb.map(|x| x as u8));

                let mut z = t_hit * self.axial[i];
                if look.depth_noise {
                    z += depth_std_m(z, intr.fx) * noise::gaussian(rng);
                }
                let mut valid = true;
                if look.depth_dropouts && hit != Hit::Table && reflect > 0.05 {
                    // Specular metal returns no stereo texture near its edges: dropout probability
                    // grows with reflectivity and falls off over ~3 mm from the boundary.
                    let uv = if hit == Hit::Top {
                        part_uv
                    } else {
                        pose.world_to_part_mm(p.x, p.y)
                    };
                    let dist = geometry::dist_to_boundary(outline, holes, uv);
                    let p_drop = reflect * 0.9 * (-dist / 3.0).exp() + reflect * 0.03;
                    valid = rng.gen::<f64>() >= p_drop;
                }
                let raw = noise::round_half_away(z / intr.depth_unit_m);
                depth.data[i] = if valid && raw > 0.0 && raw < f64::from(u16::MAX) {
                    raw as u16
                } else {
                    0
                };
            }
        }
        let truth = GroundTruth::new(part, pose, &self.camera, mask);
        Frame {
            color,
            depth,
            truth,
        }
    }

    /// Pixel box (inclusive) covering the part's top and bottom outlines, or `None` off-image.
    fn part_bbox(&self, part: &Workpiece, pose: &PartPose) -> Option<[usize; 4]> {
        let t = part.thickness_m();
        let pts = part.def.outline_mm.iter().flat_map(|p| {
            let top = pose.top_point_world(*p, t);
            [top, Point3::new(top.x, top.y, 0.0)]
        });
        self.pixel_box(pts, 2.0)
    }

    /// Pixel box of the table area the part's shadow can fall on.
    fn shadow_bbox(&self, part: &Workpiece, pose: &PartPose, look: &Look) -> Option<[usize; 4]> {
        let t = part.thickness_m();
        let s = t / look.to_light.z.max(1e-3);
        let pts = part.def.outline_mm.iter().flat_map(|p| {
            let top = pose.top_point_world(*p, t);
            let base = Point3::new(top.x, top.y, 0.0);
            [base, base - look.to_light * s]
        });
        self.pixel_box(pts, 2.0)
    }

    fn pixel_box(&self, pts: impl Iterator<Item = Point3<f64>>, pad: f64) -> Option<[usize; 4]> {
        let intr = &self.camera.intrinsics;
        let (mut u0, mut v0, mut u1, mut v1) = (
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        );
        for p in pts {
            let px = self.camera.project_world(&p)?;
            u0 = u0.min(px.x);
            v0 = v0.min(px.y);
            u1 = u1.max(px.x);
            v1 = v1.max(px.y);
        }
        let (wmax, hmax) = (f64::from(intr.width) - 1.0, f64::from(intr.height) - 1.0);
        if u1 < 0.0 || v1 < 0.0 || u0 > wmax || v0 > hmax {
            return None;
        }
        Some([
            (u0 - pad).clamp(0.0, wmax) as usize,
            (v0 - pad).clamp(0.0, hmax) as usize,
            (u1 + pad).clamp(0.0, wmax) as usize,
            (v1 + pad).clamp(0.0, hmax) as usize,
        ])
    }
}

fn gain(a: [f64; 3], g: [f64; 3]) -> [f64; 3] {
    [a[0] * g[0], a[1] * g[1], a[2] * g[2]]
}

/// Albedo (0..1) and specular weight of the visible face at part-frame point `uv` (mm).
fn face_albedo(part: &Workpiece, face: Face, uv: [f64; 2]) -> ([f64; 3], f64) {
    let app = &part.def.appearance;
    let to_f = |c: [u8; 3]| c.map(|x| f64::from(x) / 255.0);
    match face {
        Face::Back => {
            // Moulded or brushed back: a faint directional grain, nothing printed.
            let g = 1.0 + 0.03 * (uv[0] * 0.9).sin() * (uv[1] * 0.13).cos();
            (to_f(app.back_rgb).map(|c| c * g), 0.3)
        }
        Face::Front => {
            let mut rgb = to_f(app.front_rgb);
            let mut spec = 0.3;
            for f in &part.def.front_features {
                if !f.contains(uv) {
                    continue;
                }
                rgb = to_f(f.rgb);
                spec = match f.kind {
                    FeatureKind::Pad | FeatureKind::Screen => 1.0,
                    _ => 0.2,
                };
                if f.kind == FeatureKind::Label {
                    if let FeatureShape::Rect {
                        center_mm,
                        size_mm,
                        angle_deg,
                    } = &f.shape
                    {
                        let l = geometry::rotate(
                            [uv[0] - center_mm[0], uv[1] - center_mm[1]],
                            -angle_deg.to_radians(),
                        );
                        let margin = 0.15 * size_mm[0].min(size_mm[1]);
                        let inner = l[0].abs() < size_mm[0] / 2.0 - margin
                            && l[1].abs() < size_mm[1] / 2.0 - margin;
                        let row = (l[1] / 2.4).rem_euclid(1.0) < 0.45;
                        let glyph = (l[0] / 1.3).rem_euclid(1.0) < 0.7;
                        if inner && row && glyph {
                            rgb = rgb.map(|c| c * 0.25);
                        }
                    }
                }
            }
            (rgb, spec)
        }
    }
}
