//! A user's part files, named by paths or globs (`configs/parts/*.toml`), loaded beside the
//! DID-127-sim catalog: the parts a simulated cell can put down besides its own.
//!
//! A cell runs with exactly the parts its configuration names or not at all: a file that does
//! not load, or a part whose name another file or the catalog already has, is an error naming
//! the file. Only a pattern that matches nothing is let through, with a warning — a folder the
//! user has not filled yet is not a broken one.

use crate::workpiece::{Workpiece, WorkpieceError};
use std::path::PathBuf;

/// The parts a list of patterns named.
#[derive(Debug, Clone, Default)]
pub struct PartFiles {
    /// Each part with the file it came from, in pattern order, files sorted within a pattern.
    pub parts: Vec<(PathBuf, Workpiece)>,
    /// Patterns that matched no file (each already warned about).
    pub unmatched: Vec<String>,
}

impl PartFiles {
    /// The parts alone.
    pub fn workpieces(&self) -> Vec<Workpiece> {
        self.parts.iter().map(|(_, p)| p.clone()).collect()
    }

    /// The parts' names, in order.
    pub fn names(&self) -> Vec<String> {
        self.parts
            .iter()
            .map(|(_, p)| p.name().to_string())
            .collect()
    }
}

/// Why the part files could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum PartFilesError {
    /// A pattern is not a glob.
    #[error("part files: `{pattern}` is not a valid glob: {source}")]
    Pattern {
        /// The pattern.
        pattern: String,
        /// What glob found wrong (names the position).
        #[source]
        source: glob::PatternError,
    },
    /// A path the pattern matched could not be listed.
    #[error("part files: listing `{pattern}`: {source}")]
    List {
        /// The pattern.
        pattern: String,
        /// The OS error with its path.
        #[source]
        source: glob::GlobError,
    },
    /// A file did not load.
    #[error("{}", load_message(.file, .source))]
    Load {
        /// The file.
        file: PathBuf,
        /// Why (boxed: toml's error is large and this path is cold).
        #[source]
        source: Box<WorkpieceError>,
    },
    /// Two parts share a name (names key tasks, episodes and shots).
    #[error("part files {file} and {other} both define a part named `{name}`")]
    Duplicate {
        /// The name.
        name: String,
        /// The later file.
        file: PathBuf,
        /// The file that had it first.
        other: PathBuf,
    },
    /// The catalog whose names are taken could not be drawn.
    #[error("drawing the DID-127-sim catalog: {0}")]
    Catalog(#[from] crate::catalog::CatalogError),
    /// A part takes a name the catalog has.
    #[error("part file {file} defines `{name}`, a DID-127-sim catalog part's name; rename it")]
    CatalogName {
        /// The name.
        name: String,
        /// The file.
        file: PathBuf,
    },
}

/// Io and Parse errors name their file already; a validation error names only the part.
fn load_message(file: &std::path::Path, e: &WorkpieceError) -> String {
    match e {
        WorkpieceError::Invalid { .. } => format!("part file {}: {e}", file.display()),
        _ => e.to_string(),
    }
}

/// Loads every file `patterns` match, refusing names in `taken` (the catalog's).
pub fn load(patterns: &[String], taken: &[&str]) -> Result<PartFiles, PartFilesError> {
    let mut out = PartFiles::default();
    for pattern in patterns {
        let paths = glob::glob(pattern).map_err(|source| PartFilesError::Pattern {
            pattern: pattern.clone(),
            source,
        })?;
        let mut files = Vec::new();
        for p in paths {
            let p = p.map_err(|source| PartFilesError::List {
                pattern: pattern.clone(),
                source,
            })?;
            // A glob over a folder may meet sub-folders; only files are part files.
            if !p.is_dir() {
                files.push(p);
            }
        }
        if files.is_empty() && !pattern.contains(['*', '?', '[']) {
            // A file named outright that is not there is a mistake, not an empty folder.
            let file = PathBuf::from(pattern);
            let source = match Workpiece::load(&file) {
                Err(e) => e,
                Ok(_) => continue, // appeared between the listing and now: next start takes it
            };
            return Err(PartFilesError::Load {
                file,
                source: Box::new(source),
            });
        }
        if files.is_empty() {
            tracing::warn!("part files: `{pattern}` matches no file");
            out.unmatched.push(pattern.clone());
            continue;
        }
        files.sort();
        for file in files {
            // A file two patterns both match is one part, not a clash.
            if out.parts.iter().any(|(f, _)| *f == file) {
                continue;
            }
            let part = Workpiece::load(&file).map_err(|source| PartFilesError::Load {
                file: file.clone(),
                source: Box::new(source),
            })?;
            let name = part.name().to_string();
            if taken.contains(&name.as_str()) {
                return Err(PartFilesError::CatalogName { name, file });
            }
            if let Some((other, _)) = out.parts.iter().find(|(_, p)| p.name() == name) {
                return Err(PartFilesError::Duplicate {
                    name,
                    file,
                    other: other.clone(),
                });
            }
            out.parts.push((file, part));
        }
    }
    Ok(out)
}

/// [`load`] beside DID-127-sim: the catalog's names are taken.
pub fn load_beside_catalog(patterns: &[String]) -> Result<PartFiles, PartFilesError> {
    let catalog = crate::catalog::did127(crate::catalog::DID127_SEED)?;
    let taken: Vec<&str> = catalog.iter().map(|p| p.part.name()).collect();
    load(patterns, &taken)
}
