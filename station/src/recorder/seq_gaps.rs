//! Messages missing from the edge's per-topic `seq`: what a recorder writes as `gaps.<topic>`.

use std::collections::BTreeMap;

/// The wire topics whose `seq` is counted, by their metadata names.
pub const TOPICS: [&str; 5] = ["state", "anchor", "camera/color", "event", "metrics"];

/// Counts what is missing between consecutive `seq` values of each topic.
#[derive(Debug, Default, Clone)]
pub struct SeqGaps {
    last: BTreeMap<&'static str, u64>,
    gaps: BTreeMap<&'static str, u64>,
}

impl SeqGaps {
    /// Counts what is missing between the previous `seq` of `topic` and this one. A sequence
    /// that goes back is an edge restart: counting starts again.
    pub fn track(&mut self, topic: &'static str, seq: u64) {
        if let Some(&last) = self.last.get(topic) {
            if seq > last + 1 {
                *self.gaps.entry(topic).or_insert(0) += seq - last - 1;
            }
        }
        self.last.insert(topic, seq);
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
            gaps: BTreeMap::new(),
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
}
