//! The task in flight, on disk: written when a task starts, removed when its outcome is
//! published. An edge that finds one at start was stopped mid-task (killed, crashed, powered
//! off) and reports that task failed before it serves anything else, so no task is left
//! without an outcome (`[task] journal`).

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A task that started and has no outcome yet.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InFlight {
    /// Its id.
    pub task_id: u64,
    /// The part it was on.
    pub part: String,
    /// When it started (ns since the Unix epoch).
    pub started_epoch_ns: u64,
}

/// Why the journal could not be kept.
#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    /// Reading, writing or removing the file failed.
    #[error("task journal {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is not a journal entry (it was removed, so the edge starts clean).
    #[error("task journal {path} is not a task record ({detail}); removed")]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        detail: String,
    },
}

/// The journal at a path, or none.
#[derive(Debug, Clone, Default)]
pub struct Journal {
    path: Option<PathBuf>,
}

impl Journal {
    /// The journal kept at `path` (`None`: none kept).
    pub fn new(path: Option<PathBuf>) -> Self {
        Self { path }
    }

    fn io(path: &Path) -> impl FnOnce(std::io::Error) -> JournalError + '_ {
        move |source| JournalError::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    /// Records `t` as the task in flight (written beside and renamed, so a crash mid-write
    /// leaves the old record or the new, never half of one).
    pub fn begin(&self, t: &InFlight) -> Result<(), JournalError> {
        let Some(path) = &self.path else {
            return Ok(());
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(Self::io(path))?;
        }
        let tmp = path.with_extension("tmp");
        let text = serde_json::to_string(t).map_err(|e| JournalError::Corrupt {
            path: path.clone(),
            detail: e.to_string(),
        })?;
        std::fs::write(&tmp, text).map_err(Self::io(&tmp))?;
        std::fs::rename(&tmp, path).map_err(Self::io(path))
    }

    /// The task in flight has its outcome: nothing is in flight.
    pub fn end(&self) -> Result<(), JournalError> {
        let Some(path) = &self.path else {
            return Ok(());
        };
        match std::fs::remove_file(path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(Self::io(path)(e)),
            _ => Ok(()),
        }
    }

    /// The task an earlier run left in flight, if any; the record is removed.
    pub fn take(&self) -> Result<Option<InFlight>, JournalError> {
        let Some(path) = &self.path else {
            return Ok(None);
        };
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(Self::io(path)(e)),
        };
        self.end()?;
        serde_json::from_str(&text)
            .map(Some)
            .map_err(|e| JournalError::Corrupt {
                path: path.clone(),
                detail: e.to_string(),
            })
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // tests may panic
    use super::*;

    #[test]
    fn a_task_in_flight_is_found_once_and_an_ended_one_never() {
        let dir = std::env::temp_dir().join(format!("agile-journal-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let j = Journal::new(Some(dir.join("sub/task.json")));
        assert_eq!(j.take().unwrap(), None);
        let t = InFlight {
            task_id: 7,
            part: "did-003".into(),
            started_epoch_ns: 1,
        };
        j.begin(&t).unwrap();
        assert_eq!(j.take().unwrap(), Some(t.clone()));
        assert_eq!(j.take().unwrap(), None, "taken once");
        j.begin(&t).unwrap();
        j.end().unwrap();
        assert_eq!(j.take().unwrap(), None);
        j.end().unwrap(); // nothing to end is fine
        std::fs::write(dir.join("sub/task.json"), "{").unwrap();
        let e = j.take().unwrap_err();
        assert!(e.to_string().contains("not a task record"), "{e}");
        assert_eq!(j.take().unwrap(), None, "a corrupt record is removed");
        // No journal configured: nothing is kept.
        let none = Journal::new(None);
        none.begin(&t).unwrap();
        assert_eq!(none.take().unwrap(), None);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
