//! The bench's rows: the system as shipped and each ablation or baseline, as the edge config
//! overrides that make it. A row changes the agent, never the judge or the episode's draw.

use agile_shared::config::Override;
use std::fmt;
use std::str::FromStr;

/// One row of the tables.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Row {
    /// The system as shipped: two decoupled streams.
    Agile,
    /// Perception inside the control loop, trajectory time by the clock: after an inference
    /// stall the next target is where the trajectory should be now.
    Sync,
    /// Perception inside the control loop, the task advanced one period per executed cycle
    /// (the slow-motion variant measured before this bench).
    SyncNominal,
    /// The sync row with 125 ± 12 ms of inference (the paper's RT-1 figure).
    Sync125,
    /// The sync row with 245 ± 18 ms (the paper's Octo-Base figure).
    Sync245,
    /// The sync row with 835 ± 42 ms (the paper's OpenVLA-4bit figure).
    Sync835,
    /// Back parts anchored at the centroid, flipped with the same pivot primitive.
    Center,
    /// Back parts pinched at the rim anchor and turned in the air, without the table's support.
    Direct,
    /// Each flip on the table or in the air, by the pivot's estimated friction demand against
    /// the friction the cell assumes, and in the air after a pivot that let the part fall back.
    Choose,
}

/// Every row, in table order.
pub const ALL: [Row; 9] = [
    Row::Agile,
    Row::Sync,
    Row::SyncNominal,
    Row::Sync125,
    Row::Sync245,
    Row::Sync835,
    Row::Center,
    Row::Direct,
    Row::Choose,
];

/// Why a row name was refused.
#[derive(Debug, thiserror::Error)]
pub enum RowError {
    /// Not a row at all.
    #[error("unknown row `{0}`: known rows are {known}", known = names())]
    Unknown(String),
}

fn names() -> String {
    ALL.iter().map(|r| r.name()).collect::<Vec<_>>().join(", ")
}

impl Row {
    /// As command lines and CSV files spell it.
    pub fn name(self) -> &'static str {
        match self {
            Row::Agile => "agile",
            Row::Sync => "sync",
            Row::SyncNominal => "sync-nominal",
            Row::Sync125 => "sync-125ms",
            Row::Sync245 => "sync-245ms",
            Row::Sync835 => "sync-835ms",
            Row::Center => "center",
            Row::Direct => "direct",
            Row::Choose => "choose",
        }
    }

    /// As the tables label it.
    pub fn label(self) -> &'static str {
        match self {
            Row::Agile => "Agile-VLA (async)",
            Row::Sync => "Sync (trajectory by the clock)",
            Row::SyncNominal => "Sync (one period per cycle)",
            Row::Sync125 => "Sync, latency profile 125 ± 12 ms (RT-1's T_inf)",
            Row::Sync245 => "Sync, latency profile 245 ± 18 ms (Octo-Base's T_inf)",
            Row::Sync835 => "Sync, latency profile 835 ± 42 ms (OpenVLA-4bit's T_inf)",
            Row::Center => "× Center anchor (Back parts flipped about the centroid)",
            Row::Direct => "× Direct flip (Back parts turned in the air, not on the table)",
            Row::Choose => {
                "Feasibility-aware flip (pivot where the friction allows, else in the air)"
            }
        }
    }

    /// The edge config values that make this row (applied after the user's `--set`s, so a row
    /// means the same whatever else was set).
    pub fn overrides(self) -> Vec<Override> {
        let sync = |clock: &str, latency: Option<(f64, f64)>| {
            let mut v = vec![
                "control.synchronous=true".to_string(),
                format!("control.task_clock={clock}"),
            ];
            if let Some((ms, sd)) = latency {
                v.push(format!("perception.virtual_latency_ms={ms}"));
                v.push(format!("perception.virtual_latency_jitter_ms={sd}"));
            }
            v
        };
        let text = match self {
            Row::Agile => vec!["control.synchronous=false".to_string()],
            Row::Sync => sync("elapsed", None),
            Row::SyncNominal => sync("nominal", None),
            Row::Sync125 => sync("elapsed", Some((125.0, 12.0))),
            Row::Sync245 => sync("elapsed", Some((245.0, 18.0))),
            Row::Sync835 => sync("elapsed", Some((835.0, 42.0))),
            Row::Center => vec![
                "control.synchronous=false".to_string(),
                "perception.rim_anchor=centroid".to_string(),
            ],
            Row::Direct => vec![
                "control.synchronous=false".to_string(),
                "primitives.flip_support=air".to_string(),
            ],
            Row::Choose => vec![
                "control.synchronous=false".to_string(),
                "primitives.flip_support=choose".to_string(),
            ],
        };
        text.into_iter().filter_map(|t| t.parse().ok()).collect()
    }
}

impl fmt::Display for Row {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Row {
    type Err = RowError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ALL.iter()
            .copied()
            .find(|r| r.name() == s)
            .ok_or_else(|| RowError::Unknown(s.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_row_parses_back_from_its_name_and_its_overrides_all_parse() {
        for r in ALL {
            assert_eq!(r.name().parse::<Row>().ok(), Some(r));
            let n = match r {
                Row::Agile => 1,
                Row::Sync | Row::SyncNominal | Row::Center | Row::Direct | Row::Choose => 2,
                Row::Sync125 | Row::Sync245 | Row::Sync835 => 4,
            };
            assert_eq!(r.overrides().len(), n, "{r}");
        }
    }

    #[test]
    fn unknown_rows_are_refused_by_name_with_the_known_ones_listed() {
        let e = "fast".parse::<Row>().unwrap_err().to_string();
        assert!(
            e.contains("unknown row `fast`") && e.contains("sync-835ms") && e.contains("direct"),
            "{e}"
        );
    }
}
