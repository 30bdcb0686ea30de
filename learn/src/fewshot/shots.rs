//! Labeled shots as COCO keypoints JSON — what CVAT and Label Studio export: categories `front`
//! and `back`, one keypoint `anchor` per part instance. Each image `X.png` (8-bit RGB) has its
//! depth beside it as `X.depth.png` (16-bit, camera depth units), as `capture` writes them.
//!
//! Importing checks everything before anything is trained on, and reports every bad entry by
//! image and field at once.

use agile_shared::manifest::ShotRecord;
use agile_shared::signing::sha256_hex;
use agile_shared::Face;
use agile_sim::render::{DepthImage, RgbImage};
use agile_vision::anchor::{self, HEIGHT_SCALE_M, INPUT_H, INPUT_W};
use agile_vision::camera::MountedCamera;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Near the label, at least [`VISIBLE_MIN_CELLS`] model-input cells must stand this high above
/// the table (m) — low enough for 0.8 mm sheet parts. The cells average 4×4 pixels, which
/// brings a D435's ~1.3 mm depth noise at 0.7 m to σ ≈ 0.33 mm, so a cell of bare table
/// passes 0.5 mm (1.5 σ) about once in fifteen…
const VISIBLE_HEIGHT_M: f64 = 0.0005;
/// …and of the 81 cells searched bare table gives about 5 such: 16 (a fifth of the window,
/// 4.7 σ above that) takes a part, which covers half the window even under a rim label.
const VISIBLE_MIN_CELLS: usize = 16;
/// …within this many cells (4 px each) of the label.
const VISIBLE_RADIUS_CELLS: i64 = 4;

/// One labeled frame.
#[derive(Debug, Clone)]
pub struct Shot {
    /// Colour file name, as in the labels.
    pub file: String,
    /// Colour image.
    pub color: RgbImage,
    /// Depth image.
    pub depth: DepthImage,
    /// Labeled face.
    pub class: Face,
    /// Labeled anchor (px).
    pub anchor_px: [f64; 2],
    /// sha256 of the colour file.
    pub sha256: String,
    /// sha256 of the depth file.
    pub depth_sha256: String,
}

impl Shot {
    /// What the model's lineage keeps of it.
    pub fn record(&self) -> ShotRecord {
        ShotRecord {
            file: self.file.clone(),
            sha256: self.sha256.clone(),
            depth_sha256: self.depth_sha256.clone(),
            class: self.class,
            anchor_px: self.anchor_px,
        }
    }
}

/// Why shots could not be imported.
#[derive(Debug, thiserror::Error)]
pub enum ShotsError {
    /// The labels file could not be read.
    #[error("reading {path}: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// OS error.
        #[source]
        source: std::io::Error,
    },
    /// Not COCO JSON.
    #[error("{path} is not COCO keypoints JSON: {detail}")]
    Json {
        /// File.
        path: PathBuf,
        /// serde's reason.
        detail: String,
    },
    /// No labeled image.
    #[error("{0}: no labeled shots (at least one image with an `anchor` keypoint is needed)")]
    Empty(PathBuf),
    /// Entries are wrong; each is named.
    #[error("{path}: {} bad entr{}:\n  {}", problems.len(), if problems.len() == 1 { "y" } else { "ies" }, problems.join("\n  "))]
    Invalid {
        /// File.
        path: PathBuf,
        /// One line per problem: image, field, what is wrong.
        problems: Vec<String>,
    },
    /// Writing shots failed.
    #[error("writing {path}: {detail}")]
    Write {
        /// File.
        path: PathBuf,
        /// Why.
        detail: String,
    },
}

/// COCO image entry.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CocoImage {
    /// Id.
    pub id: u64,
    /// File name relative to the labels file.
    pub file_name: String,
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
}

/// COCO annotation entry (keypoints `[x, y, v]`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CocoAnnotation {
    /// Id.
    pub id: u64,
    /// Image id.
    pub image_id: u64,
    /// Category id.
    pub category_id: u64,
    /// `[x, y, visibility]` per keypoint.
    pub keypoints: Vec<f64>,
    /// Labeled keypoints.
    #[serde(default)]
    pub num_keypoints: u32,
}

/// COCO category entry.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CocoCategory {
    /// Id.
    pub id: u64,
    /// `front` or `back`.
    pub name: String,
    /// Keypoint names (`["anchor"]`).
    #[serde(default)]
    pub keypoints: Vec<String>,
}

/// A COCO keypoints file.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Coco {
    /// Images.
    #[serde(default)]
    pub images: Vec<CocoImage>,
    /// Annotations.
    #[serde(default)]
    pub annotations: Vec<CocoAnnotation>,
    /// Categories.
    #[serde(default)]
    pub categories: Vec<CocoCategory>,
}

impl Coco {
    /// A file with our two categories — `front` (id 1) and `back` (id 2), one `anchor` keypoint
    /// each — and these images, unlabeled.
    pub fn with_face_categories(images: Vec<CocoImage>) -> Self {
        let category = |id, name: &str| CocoCategory {
            id,
            name: name.into(),
            keypoints: vec!["anchor".into()],
        };
        Self {
            images,
            annotations: Vec::new(),
            categories: vec![category(1, "front"), category(2, "back")],
        }
    }

    /// The face each category id stands for (`front` / `back`, any case), and the categories
    /// that are neither.
    pub fn faces_by_category(&self) -> (BTreeMap<u64, Face>, Vec<&CocoCategory>) {
        let mut faces = BTreeMap::new();
        let mut unknown = Vec::new();
        for c in &self.categories {
            match c.name.to_ascii_lowercase().as_str() {
                "front" => faces.insert(c.id, Face::Front),
                "back" => faces.insert(c.id, Face::Back),
                _ => {
                    unknown.push(c);
                    None
                }
            };
        }
        (faces, unknown)
    }

    /// Labels image `image_id` (of a file made by [`Coco::with_face_categories`]) with `face`
    /// and its anchor at `px` (visible).
    pub fn push_anchor(&mut self, image_id: u64, face: Face, px: [f64; 2]) {
        self.annotations.push(CocoAnnotation {
            id: self.annotations.len() as u64 + 1,
            image_id,
            category_id: match face {
                Face::Front => 1,
                Face::Back => 2,
            },
            keypoints: vec![px[0], px[1], 2.0],
            num_keypoints: 1,
        });
    }
}

/// The depth file of colour file `file` (`X.png` → `X.depth.png`).
pub fn depth_name(file: &str) -> String {
    match file.strip_suffix(".png") {
        Some(stem) => format!("{stem}.depth.png"),
        None => format!("{file}.depth.png"),
    }
}

/// Reads and checks `labels` (images resolved beside it) for the camera `camera`.
pub fn import(labels: &Path, camera: &MountedCamera) -> Result<Vec<Shot>, ShotsError> {
    let text = std::fs::read(labels).map_err(|source| ShotsError::Io {
        path: labels.to_path_buf(),
        source,
    })?;
    let coco: Coco = serde_json::from_slice(&text).map_err(|e| ShotsError::Json {
        path: labels.to_path_buf(),
        detail: e.to_string(),
    })?;
    if coco.images.is_empty() || coco.annotations.is_empty() {
        return Err(ShotsError::Empty(labels.to_path_buf()));
    }
    let dir = labels.parent().unwrap_or(Path::new("."));
    let mut problems = Vec::new();
    let (classes, unknown) = coco.faces_by_category();
    for c in unknown {
        problems.push(format!(
            "category {}: name `{}` is neither `front` nor `back`",
            c.id, c.name
        ));
    }
    let images: BTreeMap<u64, &CocoImage> = coco.images.iter().map(|i| (i.id, i)).collect();
    let mut per_image: BTreeMap<u64, Vec<&CocoAnnotation>> = BTreeMap::new();
    for a in &coco.annotations {
        if !images.contains_key(&a.image_id) {
            problems.push(format!(
                "annotation {}: image_id {} is not in `images`",
                a.id, a.image_id
            ));
            continue;
        }
        per_image.entry(a.image_id).or_default().push(a);
    }
    let (w, h) = (camera.intrinsics.width, camera.intrinsics.height);
    let mut shots = Vec::new();
    for (id, anns) in &per_image {
        let img = images[id];
        let name = &img.file_name;
        let mut bad =
            |field: &str, what: String| problems.push(format!("image {name}: {field}: {what}"));
        if anns.len() != 1 {
            bad(
                "annotations",
                format!(
                    "{} part instances; the cell holds one part, label one",
                    anns.len()
                ),
            );
            continue;
        }
        let a = anns[0];
        let Some(&class) = classes.get(&a.category_id) else {
            bad(
                "category_id",
                format!("{} is not a `front` or `back` category", a.category_id),
            );
            continue;
        };
        let (x, y, v) = match a.keypoints.as_slice() {
            [x, y, v, ..] => (*x, *y, *v),
            _ => {
                bad("keypoints", "needs [x, y, visibility] for `anchor`".into());
                continue;
            }
        };
        if v <= 0.0 {
            bad(
                "keypoints",
                "the anchor is marked not labeled (visibility 0)".into(),
            );
            continue;
        }
        if (img.width, img.height) != (w, h) {
            bad(
                "width/height",
                format!("{}×{}, the camera gives {w}×{h}", img.width, img.height),
            );
            continue;
        }
        if !(x.is_finite()
            && y.is_finite()
            && x >= 0.0
            && y >= 0.0
            && x < f64::from(w)
            && y < f64::from(h))
        {
            bad(
                "keypoints",
                format!("({x}, {y}) is outside the {w}×{h} image"),
            );
            continue;
        }
        let color_path = dir.join(name);
        let depth_path = dir.join(depth_name(name));
        let (color_bytes, depth_bytes) =
            match (std::fs::read(&color_path), std::fs::read(&depth_path)) {
                (Ok(c), Ok(d)) => (c, d),
                (Err(e), _) => {
                    bad("file_name", format!("{}: {e}", color_path.display()));
                    continue;
                }
                (_, Err(e)) => {
                    bad(
                        "file_name",
                        format!("its depth {}: {e}", depth_path.display()),
                    );
                    continue;
                }
            };
        let (color, depth) = match (
            RgbImage::load_png(&color_path),
            DepthImage::load_png(&depth_path),
        ) {
            (Ok(c), Ok(d)) => (c, d),
            (Err(e), _) => {
                bad("file_name", format!("not an 8-bit RGB PNG: {e}"));
                continue;
            }
            (_, Err(e)) => {
                bad("file_name", format!("its depth is not a 16-bit PNG: {e}"));
                continue;
            }
        };
        if (color.width, color.height) != (w, h) || (depth.width, depth.height) != (w, h) {
            bad(
                "file_name",
                format!(
                    "the files are {}×{} / {}×{}, the camera gives {w}×{h}",
                    color.width, color.height, depth.width, depth.height
                ),
            );
            continue;
        }
        let shot = Shot {
            file: name.clone(),
            color,
            depth,
            class,
            anchor_px: [x, y],
            sha256: sha256_hex(&color_bytes),
            depth_sha256: sha256_hex(&depth_bytes),
        };
        match label_refusal(&shot.color, &shot.depth, shot.anchor_px, camera) {
            None => shots.push(shot),
            Some(r) => bad(r.field, r.detail),
        }
    }
    if !problems.is_empty() {
        return Err(ShotsError::Invalid {
            path: labels.to_path_buf(),
            problems,
        });
    }
    if shots.is_empty() {
        return Err(ShotsError::Empty(labels.to_path_buf()));
    }
    Ok(shots)
}

/// Why [`import`] would refuse a label on one frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refusal {
    /// The COCO field at fault (`keypoints`: the label; `file_name`: the frame).
    pub field: &'static str,
    /// What is wrong, in the words the importer uses.
    pub detail: String,
}

/// What [`import`] would say about a label at `anchor_px` on this frame — the depth check —
/// or `None` when it takes it: for the labeling page, so a person hears it at the click, not at
/// `adapt`.
pub fn label_refusal(
    color: &RgbImage,
    depth: &DepthImage,
    anchor_px: [f64; 2],
    camera: &MountedCamera,
) -> Option<Refusal> {
    let [x, y] = anchor_px;
    match depth_sees_label(color, depth, anchor_px, camera) {
        Ok(true) => None,
        Ok(false) => Some(Refusal {
            field: "keypoints",
            detail: format!(
                "nothing stands {:.1} mm above the table within {} px of ({x}, {y}) \
                 (fewer than {VISIBLE_MIN_CELLS} depth cells): the camera does not see a part there",
                VISIBLE_HEIGHT_M * 1e3,
                VISIBLE_RADIUS_CELLS * 4
            ),
        }),
        Err(e) => Some(Refusal {
            field: "file_name",
            detail: format!("unusable frame: {e}"),
        }),
    }
}

/// Whether `depth` shows a part standing above the table near the labeled pixel `anchor_px`:
/// the check [`import`] refuses a shot by, for whoever takes shots and would rather put the
/// part down again than have the set refused.
pub fn depth_sees_label(
    color: &RgbImage,
    depth: &DepthImage,
    anchor_px: [f64; 2],
    camera: &MountedCamera,
) -> Result<bool, anchor::PreprocessError> {
    let intr = &camera.intrinsics;
    let input = anchor::preprocess(
        &color.data,
        &depth.data,
        intr.width as usize,
        intr.height as usize,
        intr.depth_unit_m,
    )?;
    let plane = INPUT_H * INPUT_W;
    let height = &input[3 * plane..4 * plane];
    let scale = intr.width as f64 / INPUT_W as f64;
    let (cx, cy) = ((anchor_px[0] / scale) as i64, (anchor_px[1] / scale) as i64);
    let r = VISIBLE_RADIUS_CELLS;
    let mut high = 0;
    for y in (cy - r).max(0)..=(cy + r).min(INPUT_H as i64 - 1) {
        for x in (cx - r).max(0)..=(cx + r).min(INPUT_W as i64 - 1) {
            if f64::from(height[y as usize * INPUT_W + x as usize]) * HEIGHT_SCALE_M
                >= VISIBLE_HEIGHT_M
            {
                high += 1;
            }
        }
    }
    Ok(high >= VISIBLE_MIN_CELLS)
}

/// Writes frames as a shots folder — `<name>.png`, `<name>.depth.png` and `labels.json` (COCO) —
/// what `capture` and the labeling page produce. Returns the labels file.
pub fn write(
    dir: &Path,
    frames: &[(String, &RgbImage, &DepthImage, Face, [f64; 2])],
) -> Result<PathBuf, ShotsError> {
    let err = |path: &Path, detail: String| ShotsError::Write {
        path: path.to_path_buf(),
        detail,
    };
    std::fs::create_dir_all(dir).map_err(|e| err(dir, e.to_string()))?;
    let mut coco = Coco::with_face_categories(Vec::new());
    for (i, (name, color, depth, class, px)) in frames.iter().enumerate() {
        let file = format!("{name}.png");
        let cp = dir.join(&file);
        color.save_png(&cp).map_err(|e| err(&cp, e.to_string()))?;
        let dp = dir.join(depth_name(&file));
        depth.save_png(&dp).map_err(|e| err(&dp, e.to_string()))?;
        let id = i as u64 + 1;
        coco.images.push(CocoImage {
            id,
            file_name: file,
            width: color.width,
            height: color.height,
        });
        coco.push_anchor(id, *class, *px);
    }
    let labels = dir.join("labels.json");
    let json = serde_json::to_vec_pretty(&coco).map_err(|e| err(&labels, e.to_string()))?;
    std::fs::write(&labels, json).map_err(|e| err(&labels, e.to_string()))?;
    Ok(labels)
}

/// `n` shots of `part` rendered by the simulated cell from `seed` (random rest poses and looks,
/// part fully in view), labeled with the renderer's ground truth — what a person clicking the
/// centroid or the rim would produce — written with [`write`]. For benchmarks and tests.
pub fn write_simulated(
    dir: &Path,
    part: &agile_sim::workpiece::Workpiece,
    n: usize,
    seed: u64,
) -> Result<PathBuf, ShotsError> {
    use rand::SeedableRng;
    let renderer = agile_sim::scene::cell_renderer();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut frames = Vec::with_capacity(n);
    // Bounded: a part that never lies fully in view is a catalog bug, not something to loop on.
    for _ in 0..n * 50 {
        if frames.len() == n {
            break;
        }
        let pose = agile_sim::scene::random_pose(&mut rng, None);
        let look = agile_sim::render::Look::randomized(&mut rng);
        let f = renderer.render(part, &pose, &look, &mut rng);
        if f.truth.fully_visible {
            frames.push(f);
        }
    }
    let list: Vec<_> = frames
        .iter()
        .enumerate()
        .map(|(i, f)| {
            (
                format!("shot-{i}"),
                &f.color,
                &f.depth,
                f.truth.face,
                f.truth.anchor_px,
            )
        })
        .collect();
    write(dir, &list)
}
