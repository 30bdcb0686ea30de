//! How a session file ended, and whether one is still being written: what `agile-station
//! sessions` tells apart.
//!
//! A closed file says why in its `agile.session` metadata (`end`). A file without it was never
//! closed: while a recorder still holds it, it is being written (the writer keeps an exclusive
//! `flock` on it for its lifetime, which the kernel drops when the process dies, however it
//! dies); otherwise its recorder was killed or lost its disk, and it is cut short.

use std::fs::File;
use std::path::Path;

/// Metadata key of the reason a closed session ended.
pub const END_KEY: &str = "end";

/// Why a recorder closed a session file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SessionEnd {
    /// The robot announced it was going offline (its `shutdown` event), then its token went.
    RobotShutdown,
    /// The robot's token went without a `shutdown` event: the edge died, or the network
    /// between it and the station did for longer than Zenoh's lease.
    RobotLost,
    /// The station stopped (SIGTERM, SIGINT, the end of its run).
    StationStopped,
    /// The file reached `rotate_minutes` or `rotate_mib`; the session goes on in the next.
    Rotated,
    /// A task's own file (`split = "task"`) ended with the task's outcome.
    TaskEnded,
    /// Written by `sessions --repair` from a file cut short.
    Repaired,
}

impl SessionEnd {
    /// Every way a session ends.
    pub const ALL: [SessionEnd; 6] = [
        SessionEnd::RobotShutdown,
        SessionEnd::RobotLost,
        SessionEnd::StationStopped,
        SessionEnd::Rotated,
        SessionEnd::TaskEnded,
        SessionEnd::Repaired,
    ];

    /// The metadata value.
    pub fn as_str(self) -> &'static str {
        match self {
            SessionEnd::RobotShutdown => "robot_shutdown",
            SessionEnd::RobotLost => "robot_lost",
            SessionEnd::StationStopped => "station_stopped",
            SessionEnd::Rotated => "rotated",
            SessionEnd::TaskEnded => "task_ended",
            SessionEnd::Repaired => "repaired",
        }
    }

    /// From the metadata value; `None` for one this build does not know.
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|e| e.as_str() == s)
    }

    /// What a listing says.
    pub fn describe(self) -> &'static str {
        match self {
            SessionEnd::RobotShutdown => "closed: robot shut down",
            SessionEnd::RobotLost => "closed: robot lost (no shutdown)",
            SessionEnd::StationStopped => "closed: station stopped",
            SessionEnd::Rotated => "closed: rotated",
            SessionEnd::TaskEnded => "closed: task ended",
            SessionEnd::Repaired => "repaired after being cut short",
        }
    }
}

/// Takes the writer's lock on `file` (a handle on the session file); `false` when another
/// holder has it.
pub(crate) fn lock_for_writing(file: &File) -> std::io::Result<bool> {
    match file.try_lock() {
        Ok(()) => Ok(true),
        Err(std::fs::TryLockError::WouldBlock) => Ok(false),
        Err(std::fs::TryLockError::Error(e)) => Err(e),
    }
}

/// Whether a recorder holds `path` open for writing now.
pub fn being_written(path: &Path) -> std::io::Result<bool> {
    let f = File::open(path)?;
    match f.try_lock_shared() {
        Ok(()) => Ok(false),
        Err(std::fs::TryLockError::WouldBlock) => Ok(true),
        Err(std::fs::TryLockError::Error(e)) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // tests may panic
    use super::*;

    #[test]
    fn every_end_parses_back_from_its_metadata_value() {
        for e in SessionEnd::ALL {
            assert_eq!(SessionEnd::parse(e.as_str()), Some(e));
        }
        assert_eq!(SessionEnd::parse("exploded"), None);
    }

    #[test]
    fn a_file_is_being_written_while_a_writer_holds_its_lock_and_not_after() {
        let dir = std::env::temp_dir().join(format!("agile-end-lock-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("s.mcap");
        std::fs::write(&path, b"x").unwrap();
        assert!(!being_written(&path).unwrap());
        let w = File::open(&path).unwrap();
        assert!(lock_for_writing(&w).unwrap());
        assert!(being_written(&path).unwrap());
        // A second writer does not get it.
        assert!(!lock_for_writing(&File::open(&path).unwrap()).unwrap());
        drop(w);
        assert!(!being_written(&path).unwrap());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
