//! Messages missing from the edge's per-topic `seq`: what a recorder writes as `gaps.<topic>`.

use std::collections::BTreeMap;

/// The wire topics whose `seq` is counted, by their metadata names.
pub const TOPICS: [&str; 7] = [
    "state",
    "anchor",
    "camera/color",
    "camera/depth",
    "event",
    "metrics",
    "shadow",
];

/// A sequence going back this often within [`DUPLICATE_WINDOW_NS`] is two publishers, not a
/// restart (an edge restarts once; two edges under one id interleave two sequences, stepping
/// back on almost every message).
pub const DUPLICATE_BACKSTEPS: usize = 3;
/// The window [`DUPLICATE_BACKSTEPS`] is counted over (ns of receive time).
pub const DUPLICATE_WINDOW_NS: u64 = 10_000_000_000;

/// Counts what is missing between consecutive `seq` values of each topic, and notices two
/// publishers under one robot id.
#[derive(Debug, Default, Clone)]
pub struct SeqGaps {
    last: BTreeMap<&'static str, u64>,
    gaps: BTreeMap<&'static str, u64>,
    /// Receive times of the latest steps back, per topic (a restart steps back once on each).
    backsteps: BTreeMap<&'static str, Vec<u64>>,
    duplicate: bool,
}

impl SeqGaps {
    /// Counts what is missing between the previous `seq` of `topic` and this one. A sequence
    /// that goes back is an edge restart: counting starts again.
    pub fn track(&mut self, topic: &'static str, seq: u64) {
        self.track_at(topic, seq, None);
    }

    /// [`SeqGaps::track`] for a message received at `at_ns`, which also watches for a second
    /// publisher ([`SeqGaps::duplicate`]).
    pub fn track_at(&mut self, topic: &'static str, seq: u64, at_ns: Option<u64>) {
        if let Some(&last) = self.last.get(topic) {
            if seq > last + 1 {
                *self.gaps.entry(topic).or_insert(0) += seq - last - 1;
            }
            if let (true, Some(t)) = (seq <= last, at_ns) {
                let steps = self.backsteps.entry(topic).or_default();
                steps.push(t);
                let from = t.saturating_sub(DUPLICATE_WINDOW_NS);
                steps.retain(|&b| b >= from);
                self.duplicate |= steps.len() >= DUPLICATE_BACKSTEPS;
            }
        }
        self.last.insert(topic, seq);
    }

    /// Whether two publishers share this robot id: its sequences went back
    /// [`DUPLICATE_BACKSTEPS`] times within [`DUPLICATE_WINDOW_NS`] (a misconfigured second
    /// edge, or one that got past the liveliness check in a race). Sticky once seen.
    pub fn duplicate(&self) -> bool {
        self.duplicate
    }

    /// Missing messages so far, per topic (topics without any are absent).
    pub fn gaps(&self) -> &BTreeMap<&'static str, u64> {
        &self.gaps
    }

    /// The metadata entries `gaps.<topic>` for every counted topic.
    pub fn metadata(&self) -> impl Iterator<Item = (String, String)> + '_ {
        TOPICS.iter().map(|t| {
            let g = self.gaps.get(t).copied().unwrap_or(0);
            (format!("gaps.{t}"), g.to_string())
        })
    }

    /// The last `seq` of each topic, with no gaps counted yet: where the next file of the same
    /// robot's session continues, so that what was lost between the two files (a link down,
    /// the robot gone a while) is counted in the next one.
    pub fn continued(&self) -> SeqGaps {
        SeqGaps {
            last: self.last.clone(),
            ..SeqGaps::default()
        }
    }

    /// Takes the counts out.
    pub fn take(&mut self) -> BTreeMap<&'static str, u64> {
        std::mem::take(&mut self.gaps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn skipped_sequence_numbers_are_counted_and_a_restart_starts_again() {
        let mut g = SeqGaps::default();
        for s in [1, 2, 5, 6, 2, 3, 9] {
            g.track("state", s);
        }
        // 3, 4 missing; back to 2 is a restart; 4..8 missing.
        assert_eq!(g.gaps().get("state"), Some(&7));
        let md: BTreeMap<String, String> = g.metadata().collect();
        assert_eq!(md["gaps.state"], "7");
        assert_eq!(md["gaps.event"], "0");
        assert_eq!(md.len(), TOPICS.len());
        // The next file counts from where this one ended.
        let mut next = g.continued();
        assert!(next.gaps().is_empty());
        next.track("state", 12);
        assert_eq!(next.gaps().get("state"), Some(&2));
    }

    #[test]
    fn interleaved_sequences_are_two_publishers_and_one_restart_is_not() {
        const S: u64 = 1_000_000_000;
        let mut g = SeqGaps::default();
        // One restart: every topic back to 0 once.
        for (i, s) in [5, 6, 7, 0, 1, 2].into_iter().enumerate() {
            for t in TOPICS {
                g.track_at(t, s, Some(i as u64 * S / 50));
            }
        }
        assert!(!g.duplicate());
        // Two edges: 100, 3, 101, 4, … within a second.
        let mut two = SeqGaps::default();
        for i in 0..8u64 {
            let s = if i % 2 == 0 { 100 + i } else { i };
            two.track_at("state", s, Some(i * S / 100));
        }
        assert!(two.duplicate());
        // Steps back further apart than the window are restarts.
        let mut slow = SeqGaps::default();
        for (i, s) in [9u64, 1, 9, 1, 9, 1].into_iter().enumerate() {
            slow.track_at("state", s, Some(i as u64 * 6 * S));
        }
        assert!(!slow.duplicate());
    }
}
