//! Which parts are new to a base model: DID-127-sim's held-out split, and every part of a family
//! the base's manifest says it was trained without. Few-shot benchmarks draw their parts here, so
//! that "a part the base never saw" is the manifest's word, not a list in each benchmark; and
//! rehearsal draws its frames from the complement, so that adapting shows the model nothing of
//! a new family but the shots.

use agile_shared::manifest::ModelManifest;
use agile_sim::catalog::{did127, CatalogPart, Split, DID127_SEED};
use agile_sim::workpiece::{Family, UnknownFamily, Workpiece};
use std::str::FromStr;

/// Why the parts could not be chosen.
#[derive(Debug, thiserror::Error)]
pub enum UnseenError {
    /// The manifest names a family this build does not know.
    #[error("model `{version}`'s manifest excludes a family: {source}")]
    UnknownExcluded {
        /// Model version.
        version: String,
        /// The name.
        #[source]
        source: UnknownFamily,
    },
    /// Parts of a family were asked for as new to a base that was trained on some of them.
    #[error("family `{family}` is not new to model `{version}`: its manifest does not exclude it, so it was trained on that family's training parts (train a base with --exclude-family {family})")]
    NotExcluded {
        /// Family asked for.
        family: &'static str,
        /// Model version.
        version: String,
    },
    /// The catalog could not be generated.
    #[error("generating DID-127-sim: {0}")]
    Catalog(#[from] agile_sim::catalog::CatalogError),
}

/// Which unseen parts a benchmark takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PartKind {
    /// Held-out parts without a hardness reason.
    Easy,
    /// Held-out parts with one.
    Hard,
    /// Every held-out part.
    Any,
    /// Every part of a family the base was trained without, both splits.
    Family(Family),
}

/// A kind other than `easy`, `hard`, `any` or `family:NAME`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BadKind {
    /// Not one of the words.
    #[error("part kind `{0}`: expected easy, hard, any or family:NAME (family:ring)")]
    Unknown(String),
    /// `family:` with a name that is not a family.
    #[error("part kind: {0}")]
    Family(#[from] UnknownFamily),
}

impl FromStr for PartKind {
    type Err = BadKind;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "easy" => Ok(PartKind::Easy),
            "hard" => Ok(PartKind::Hard),
            "any" => Ok(PartKind::Any),
            _ => match s.strip_prefix("family:") {
                Some(name) => Ok(PartKind::Family(name.parse()?)),
                None => Err(BadKind::Unknown(s.to_owned())),
            },
        }
    }
}

/// The families `base`'s manifest says it was trained without.
pub fn excluded_families(base: &ModelManifest) -> Result<Vec<Family>, UnseenError> {
    base.training_parts
        .iter()
        .flat_map(|t| &t.excluded_families)
        .map(|f| {
            f.parse().map_err(|source| UnseenError::UnknownExcluded {
                version: base.version.clone(),
                source,
            })
        })
        .collect()
}

/// DID-127-sim's parts of `kind` that `base` never trained on, in catalog order.
pub fn unseen_parts(base: &ModelManifest, kind: PartKind) -> Result<Vec<CatalogPart>, UnseenError> {
    let excluded = excluded_families(base)?;
    if let PartKind::Family(f) = kind {
        if !excluded.contains(&f) {
            return Err(UnseenError::NotExcluded {
                family: f.name(),
                version: base.version.clone(),
            });
        }
    }
    Ok(did127(DID127_SEED)?
        .into_iter()
        .filter(|p| match kind {
            PartKind::Easy => p.split == Split::HeldOut && !p.is_hard(),
            PartKind::Hard => p.split == Split::HeldOut && p.is_hard(),
            PartKind::Any => p.split == Split::HeldOut,
            PartKind::Family(f) => p.part.def.family == f,
        })
        .collect())
}

/// The parts `base` was trained on in DID-127-sim: its training split without the excluded
/// families (rehearsal's parts).
pub fn seen_parts(base: &ModelManifest) -> Result<Vec<Workpiece>, UnseenError> {
    let excluded = excluded_families(base)?;
    Ok(did127(DID127_SEED)?
        .into_iter()
        .filter(|p| p.split == Split::Train && !excluded.contains(&p.part.def.family))
        .map(|p| p.part)
        .collect())
}
