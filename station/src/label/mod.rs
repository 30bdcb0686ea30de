//! The labeling page's state: a shots folder's images, each with at most one label (face and
//! anchor pixel), written as COCO keypoints `labels.json` — the file `agile-station adapt`
//! imports — after every change, whole (temporary file + rename), so closing the browser or
//! killing the server loses nothing. A label the importer would refuse (the depth shows no part
//! at the anchor) is taken but carries the importer's words as a warning, so the person clicks
//! again now rather than meeting the refusal at `adapt`. [`server`] serves it on localhost.

pub mod server;

use agile_learn::fewshot::propose::Proposer;
use agile_learn::fewshot::shots::{depth_name, label_refusal, Coco, CocoImage};
use agile_shared::Face;
use agile_sim::render::{DepthImage, RgbImage};
use agile_vision::camera::MountedCamera;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The file the page writes.
pub const LABELS_FILE: &str = "labels.json";
/// The file `agile-station capture` writes (images, no labels yet).
pub const UNLABELED_FILE: &str = "unlabeled.json";

/// Why a folder could not be opened or a label not taken.
#[derive(Debug, thiserror::Error)]
pub enum LabelError {
    /// The folder could not be read.
    #[error("reading {path}: {source}")]
    Io {
        /// What was read.
        path: PathBuf,
        /// Why it failed.
        source: std::io::Error,
    },
    /// An existing COCO file could not be used.
    #[error("{path}: {detail}")]
    Coco {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        detail: String,
    },
    /// An image of the folder is not a readable PNG.
    #[error("{path}: {detail}")]
    Image {
        /// The image.
        path: PathBuf,
        /// What is wrong.
        detail: String,
    },
    /// The folder has no colour images.
    #[error("{0} has no colour images (`*.png` other than `*.depth.png`); capture some with `agile-station capture`")]
    Empty(PathBuf),
    /// The label names an image that is not in the folder.
    #[error("no image `{0}` in this folder")]
    UnknownImage(String),
    /// The anchor is not on the image.
    #[error("anchor ({x}, {y}) is outside the {w}×{h} image `{file}`")]
    OutsideImage {
        /// Image.
        file: String,
        /// Column (px).
        x: f64,
        /// Row (px).
        y: f64,
        /// Width (px).
        w: u32,
        /// Height (px).
        h: u32,
    },
    /// The model could not read an image.
    #[error("no proposal for `{file}`: {detail}")]
    Proposal {
        /// Image.
        file: String,
        /// Why.
        detail: String,
    },
    /// The labels file could not be written.
    #[error("writing {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why it failed.
        source: std::io::Error,
    },
}

/// One label: the face up and the anchor pixel (Front: centroid; Back: the rim point to pivot on).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Label {
    /// The face up.
    pub face: Face,
    /// The anchor (px, column then row).
    pub anchor_px: [f64; 2],
}

/// One image of the folder, with its label if it has one.
#[derive(Debug, Clone, Serialize)]
pub struct Entry {
    /// The colour file's name.
    pub file: String,
    /// Width (px).
    pub width: u32,
    /// Height (px).
    pub height: u32,
    /// The label, once set.
    pub label: Option<Label>,
    /// Why `adapt` would refuse this label (the importer's words), if it would.
    pub warning: Option<String>,
}

/// A model's reading of an image, offered to accept or correct.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Proposal {
    /// The face it reads.
    pub face: Face,
    /// Its anchor (px).
    pub anchor_px: [f64; 2],
    /// Its confidence (0..1).
    pub confidence: f64,
}

/// A shots folder being labeled.
pub struct LabelSet {
    dir: PathBuf,
    camera: MountedCamera,
    images: Vec<CocoImage>,
    labels: BTreeMap<u64, Label>,
    warnings: BTreeMap<u64, String>,
    proposer: Option<Proposer>,
    proposals: BTreeMap<u64, Result<Proposal, String>>,
}

impl std::fmt::Debug for LabelSet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LabelSet")
            .field("dir", &self.dir)
            .field("images", &self.images.len())
            .field("labeled", &self.labels.len())
            .field("refused", &self.warnings.len())
            .field("proposes", &self.proposer.is_some())
            .finish()
    }
}

impl LabelSet {
    /// Opens `dir`: its `labels.json` when there is one (labeling goes on where it stopped), else
    /// the image list of `unlabeled.json` (from `capture`), else every `*.png` but depth images.
    /// Labels are checked as `adapt` will import them with `camera` (the same camera).
    pub fn open(dir: &Path, camera: MountedCamera) -> Result<Self, LabelError> {
        let labeled = dir.join(LABELS_FILE);
        let unlabeled = dir.join(UNLABELED_FILE);
        let (images, labels) = if labeled.exists() {
            read_coco(&labeled)?
        } else if unlabeled.exists() {
            (read_coco(&unlabeled)?.0, BTreeMap::new())
        } else {
            (list_pngs(dir)?, BTreeMap::new())
        };
        if images.is_empty() {
            return Err(LabelError::Empty(dir.to_path_buf()));
        }
        let mut set = Self {
            dir: dir.to_path_buf(),
            camera,
            images,
            labels,
            warnings: BTreeMap::new(),
            proposer: None,
            proposals: BTreeMap::new(),
        };
        let labeled: Vec<u64> = set.labels.keys().copied().collect();
        for id in labeled {
            set.check(id);
        }
        Ok(set)
    }

    /// Proposes labels with `proposer` (the page draws them; one key accepts).
    pub fn with_proposer(mut self, proposer: Proposer) -> Self {
        self.proposer = Some(proposer);
        self
    }

    /// Whether a model proposes labels.
    pub fn proposes(&self) -> bool {
        self.proposer.is_some()
    }

    /// The model's reading of image `file` (computed once, then kept); `Ok(None)` without a
    /// model.
    pub fn proposal(&mut self, file: &str) -> Result<Option<Proposal>, LabelError> {
        let img = self.find(file)?;
        let id = img.id;
        let Some(proposer) = &self.proposer else {
            return Ok(None);
        };
        if !self.proposals.contains_key(&id) {
            let color_path = self.dir.join(&img.file_name);
            let depth_path = self.dir.join(depth_name(&img.file_name));
            let got = match (
                RgbImage::load_png(&color_path),
                DepthImage::load_png(&depth_path),
            ) {
                (Ok(c), Ok(d)) => proposer
                    .propose(&c, &d, self.camera.intrinsics.depth_unit_m)
                    .map(|a| Proposal {
                        face: a.class,
                        anchor_px: a.anchor_px,
                        confidence: a.confidence,
                    })
                    .map_err(|e| e.to_string()),
                (Err(e), _) => Err(format!("{}: {e}", color_path.display())),
                (_, Err(e)) => Err(format!("its depth {}: {e}", depth_path.display())),
            };
            self.proposals.insert(id, got);
        }
        match &self.proposals[&id] {
            Ok(p) => Ok(Some(*p)),
            Err(detail) => Err(LabelError::Proposal {
                file: file.into(),
                detail: detail.clone(),
            }),
        }
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Every image in order, with its label.
    pub fn entries(&self) -> Vec<Entry> {
        self.images
            .iter()
            .map(|i| Entry {
                file: i.file_name.clone(),
                width: i.width,
                height: i.height,
                label: self.labels.get(&i.id).copied(),
                warning: self.warnings.get(&i.id).cloned(),
            })
            .collect()
    }

    /// How many labels `adapt` would refuse.
    pub fn refused(&self) -> usize {
        self.warnings.len()
    }

    /// How many images are labeled.
    pub fn labeled(&self) -> usize {
        self.labels.len()
    }

    /// The path of image `file` when it is one of the folder's images (never anything else).
    pub fn image_path(&self, file: &str) -> Option<PathBuf> {
        self.find(file).ok().map(|i| self.dir.join(&i.file_name))
    }

    /// Sets (or replaces) the label of `file` and writes `labels.json`.
    pub fn set(&mut self, file: &str, label: Label) -> Result<(), LabelError> {
        let img = self.find(file)?;
        let [x, y] = label.anchor_px;
        let inside = x.is_finite()
            && y.is_finite()
            && (0.0..img.width as f64).contains(&x)
            && (0.0..img.height as f64).contains(&y);
        if !inside {
            return Err(LabelError::OutsideImage {
                file: file.into(),
                x,
                y,
                w: img.width,
                h: img.height,
            });
        }
        let id = img.id;
        let before = self.labels.insert(id, label);
        self.save().inspect_err(|_| {
            // What is on disk did not change: neither may what the page is shown.
            match before {
                Some(b) => self.labels.insert(id, b),
                None => self.labels.remove(&id),
            };
        })?;
        self.check(id);
        Ok(())
    }

    /// Removes the label of `file` and writes `labels.json`.
    pub fn clear(&mut self, file: &str) -> Result<(), LabelError> {
        let id = self.find(file)?.id;
        if let Some(before) = self.labels.remove(&id) {
            self.save().inspect_err(|_| {
                self.labels.insert(id, before);
            })?;
            self.warnings.remove(&id);
        }
        Ok(())
    }

    /// The labels as COCO keypoints: every image, an annotation for each labeled one.
    pub fn to_coco(&self) -> Coco {
        let mut coco = Coco::with_face_categories(self.images.clone());
        for (id, l) in &self.labels {
            coco.push_anchor(*id, l.face, l.anchor_px);
        }
        coco
    }

    /// Records why the importer would refuse image `id`'s label, if it would: the frame's files
    /// and size as it reads them, then its depth check.
    fn check(&mut self, id: u64) {
        let (Some(img), Some(label)) = (
            self.images.iter().find(|i| i.id == id),
            self.labels.get(&id),
        ) else {
            return;
        };
        let color_path = self.dir.join(&img.file_name);
        let depth_path = self.dir.join(depth_name(&img.file_name));
        let intr = &self.camera.intrinsics;
        let warning = match (
            RgbImage::load_png(&color_path),
            DepthImage::load_png(&depth_path),
        ) {
            (Err(e), _) => Some(format!("{}: {e}", color_path.display())),
            (_, Err(e)) => Some(format!("its depth {}: {e}", depth_path.display())),
            (Ok(c), Ok(d))
                if (c.width, c.height) != (intr.width, intr.height)
                    || (d.width, d.height) != (intr.width, intr.height) =>
            {
                Some(format!(
                    "the files are {}×{} / {}×{}, the camera gives {}×{}",
                    c.width, c.height, d.width, d.height, intr.width, intr.height
                ))
            }
            (Ok(c), Ok(d)) => {
                label_refusal(&c, &d, label.anchor_px, &self.camera).map(|r| r.detail)
            }
        };
        match warning {
            Some(w) => self
                .warnings
                .insert(id, format!("adapt would refuse this label: {w}")),
            None => self.warnings.remove(&id),
        };
    }

    fn find(&self, file: &str) -> Result<&CocoImage, LabelError> {
        self.images
            .iter()
            .find(|i| i.file_name == file)
            .ok_or_else(|| LabelError::UnknownImage(file.into()))
    }

    fn save(&self) -> Result<(), LabelError> {
        let path = self.dir.join(LABELS_FILE);
        let tmp = self
            .dir
            .join(format!(".{LABELS_FILE}.tmp-{}", std::process::id()));
        let write = |p: &Path| -> Result<(), LabelError> {
            let json =
                serde_json::to_vec_pretty(&self.to_coco()).map_err(|e| LabelError::Write {
                    path: p.to_path_buf(),
                    source: std::io::Error::other(e),
                })?;
            std::fs::write(p, json).map_err(|source| LabelError::Write {
                path: p.to_path_buf(),
                source,
            })
        };
        write(&tmp)?;
        std::fs::rename(&tmp, &path).map_err(|source| {
            let _ = std::fs::remove_file(&tmp);
            LabelError::Write { path, source }
        })
    }
}

/// The images and labels of a COCO file (ours or an exporter's: categories by name).
fn read_coco(path: &Path) -> Result<(Vec<CocoImage>, BTreeMap<u64, Label>), LabelError> {
    let bad = |detail: String| LabelError::Coco {
        path: path.to_path_buf(),
        detail,
    };
    let text = std::fs::read(path).map_err(|source| LabelError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let coco: Coco = serde_json::from_slice(&text).map_err(|e| bad(e.to_string()))?;
    let (faces, _) = coco.faces_by_category();
    let mut labels = BTreeMap::new();
    for a in &coco.annotations {
        let face = faces.get(&a.category_id).ok_or_else(|| {
            bad(format!(
                "annotation {}: category {} is neither `front` nor `back`",
                a.id, a.category_id
            ))
        })?;
        let [x, y, ..] = a.keypoints[..] else {
            return Err(bad(format!("annotation {}: no anchor keypoint", a.id)));
        };
        if !coco.images.iter().any(|i| i.id == a.image_id) {
            return Err(bad(format!(
                "annotation {}: image_id {} is not in `images`",
                a.id, a.image_id
            )));
        }
        if labels
            .insert(
                a.image_id,
                Label {
                    face: *face,
                    anchor_px: [x, y],
                },
            )
            .is_some()
        {
            return Err(bad(format!(
                "image {} has more than one annotation; the page labels one part per image",
                a.image_id
            )));
        }
    }
    Ok((coco.images, labels))
}

/// Every colour PNG of `dir` (not the `*.depth.png` beside them), sorted by name, numbered from 1.
fn list_pngs(dir: &Path) -> Result<Vec<CocoImage>, LabelError> {
    let io = |source| LabelError::Io {
        path: dir.to_path_buf(),
        source,
    };
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .map_err(io)?
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".png") && !n.ends_with(".depth.png"))
        .collect();
    names.sort();
    names
        .into_iter()
        .enumerate()
        .map(|(i, name)| {
            let path = dir.join(&name);
            let img =
                agile_sim::render::RgbImage::load_png(&path).map_err(|e| LabelError::Image {
                    path: path.clone(),
                    detail: e.to_string(),
                })?;
            Ok(CocoImage {
                id: i as u64 + 1,
                file_name: name,
                width: img.width,
                height: img.height,
            })
        })
        .collect()
}
