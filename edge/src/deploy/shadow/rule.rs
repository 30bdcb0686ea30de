//! The promote rule of `[deploy.shadow]`, on the figures of the frames compared so far: pure
//! arithmetic, so what decides a model's fate can be read and tested on its own.

use agile_shared::config::ShadowConfig;
use agile_shared::wire::{AnchorDetection, ShadowTally};

/// One frame's comparison of the candidate with the live model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Comparison {
    /// The live model was confident: the frame counts.
    pub counted: bool,
    /// Same face read (`None`: the live model read none).
    pub face_agrees: Option<bool>,
    /// Anchor distance (px) where both read the same face.
    pub anchor_px: Option<f64>,
    /// Distance of the deprojected anchors (mm) where both read the same face and were
    /// deprojected.
    pub anchor_mm: Option<f64>,
}

/// Compares what the candidate read with what the live model read on the same frame; `confident`
/// is the live confidence from which the frame counts.
pub fn compare(
    live: Option<&AnchorDetection>,
    candidate: Option<&AnchorDetection>,
    confident: f64,
) -> Comparison {
    let Some(l) = live else {
        return Comparison {
            counted: false,
            face_agrees: None,
            anchor_px: None,
            anchor_mm: None,
        };
    };
    let same = candidate.filter(|c| c.class == l.class);
    let anchor_px =
        same.map(|c| (c.anchor_px[0] - l.anchor_px[0]).hypot(c.anchor_px[1] - l.anchor_px[1]));
    let anchor_mm = same.and_then(|c| {
        let (a, b) = (c.world_point_m?, l.world_point_m?);
        let d = (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt();
        Some(d * 1000.0)
    });
    Comparison {
        counted: l.confidence >= confident,
        // A candidate that sees nothing where the live model is confident disagrees.
        face_agrees: Some(same.is_some()),
        anchor_px,
        anchor_mm,
    }
}

/// The figures the rule reads, accumulated frame by frame.
#[derive(Debug, Clone, Default)]
pub struct Tally {
    frames: u64,
    counted: u64,
    agreed: u64,
    px: Vec<f64>,
    mm: Vec<f64>,
    tasks: u64,
}

/// What the rule says now.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Not enough frames or tasks yet.
    Undecided,
    /// Promote; the words say on what.
    Pass(String),
    /// Roll back; the words say which figure failed.
    Fail(String),
}

fn median(v: &[f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    Some(if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    })
}

impl Tally {
    /// Adds one frame.
    pub fn add(&mut self, c: &Comparison) {
        self.frames += 1;
        if !c.counted {
            return;
        }
        self.counted += 1;
        if c.face_agrees == Some(true) {
            self.agreed += 1;
        }
        self.px.extend(c.anchor_px);
        self.mm.extend(c.anchor_mm);
    }

    /// Sets the tasks ended since the shadow began.
    pub fn set_tasks(&mut self, tasks: u64) {
        self.tasks = tasks;
    }

    /// Fraction of counted frames whose faces agree (0 before any).
    pub fn face_agreement(&self) -> f64 {
        if self.counted == 0 {
            0.0
        } else {
            self.agreed as f64 / self.counted as f64
        }
    }

    /// The tally as the wire reports it, against `rule`'s needs.
    pub fn to_wire(&self, rule: &ShadowConfig) -> ShadowTally {
        ShadowTally {
            frames: self.frames,
            counted: self.counted,
            counted_needed: rule.frames,
            face_agreement: self.face_agreement(),
            anchor_median_px: median(&self.px),
            anchor_median_mm: median(&self.mm),
            tasks: self.tasks,
            tasks_needed: rule.tasks,
        }
    }

    /// The rule's verdict. A candidate that can no longer reach the face agreement even if it
    /// agreed on every frame still to count fails at once: it is not kept running for nothing.
    pub fn judge(&self, rule: &ShadowConfig) -> Verdict {
        let k = rule.frames.max(1);
        let best =
            (self.agreed + k.saturating_sub(self.counted)) as f64 / k.max(self.counted) as f64;
        if best < rule.min_face_agreement {
            return Verdict::Fail(format!(
                "face agreement cannot reach {:.0} %: {} of {} counted frames disagree",
                rule.min_face_agreement * 100.0,
                self.counted - self.agreed,
                self.counted
            ));
        }
        if self.counted < k || self.tasks < rule.tasks {
            return Verdict::Undecided;
        }
        let agreement = self.face_agreement();
        let figures = format!(
            "face agreement {:.1} % on {} frames, anchor median {}",
            agreement * 100.0,
            self.counted,
            median(&self.px).map_or("— (no frame with both faces alike)".into(), |m| format!(
                "{m:.2} px"
            ))
        );
        if agreement < rule.min_face_agreement {
            return Verdict::Fail(format!(
                "{figures}: the face agreement is under {:.0} %",
                rule.min_face_agreement * 100.0
            ));
        }
        match median(&self.px) {
            Some(m) if m <= rule.max_anchor_median_px => Verdict::Pass(figures),
            _ => Verdict::Fail(format!(
                "{figures}: over the {:.1} px the rule allows",
                rule.max_anchor_median_px
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use agile_shared::Face;

    fn det(class: Face, u: f64, confidence: f64) -> AnchorDetection {
        AnchorDetection {
            class,
            anchor_px: [u, 100.0],
            confidence,
            world_point_m: Some([u / 1000.0, 0.0, 0.0]),
            tangent: None,
            yaw_rad: None,
        }
    }

    fn rule() -> ShadowConfig {
        ShadowConfig {
            frames: 20,
            ..ShadowConfig::default()
        }
    }

    #[test]
    fn frames_where_the_live_model_is_unsure_do_not_count() {
        let c = compare(
            Some(&det(Face::Front, 10.0, 0.3)),
            Some(&det(Face::Back, 10.0, 0.9)),
            0.5,
        );
        assert!(!c.counted);
        let mut t = Tally::default();
        t.add(&c);
        assert_eq!((t.frames, t.counted), (1, 0));
        assert_eq!(
            compare(None, Some(&det(Face::Back, 1.0, 0.9)), 0.5).face_agrees,
            None
        );
    }

    #[test]
    fn an_agreeing_candidate_passes_after_k_frames_and_not_before() {
        let mut t = Tally::default();
        for i in 0..20 {
            let c = compare(
                Some(&det(Face::Front, 100.0, 0.9)),
                Some(&det(Face::Front, 101.5, 0.8)),
                0.5,
            );
            assert_eq!(c.anchor_px, Some(1.5));
            assert!((c.anchor_mm.unwrap() - 1.5).abs() < 1e-9);
            if i < 19 {
                t.add(&c);
                assert_eq!(t.judge(&rule()), Verdict::Undecided);
            } else {
                t.add(&c);
            }
        }
        assert!(
            matches!(t.judge(&rule()), Verdict::Pass(_)),
            "{:?}",
            t.judge(&rule())
        );
        let w = t.to_wire(&rule());
        assert_eq!((w.counted, w.counted_needed), (20, 20));
        assert_eq!(w.anchor_median_px, Some(1.5));
    }

    #[test]
    fn a_candidate_that_reads_the_other_face_fails_as_soon_as_it_cannot_reach_the_agreement() {
        let mut t = Tally::default();
        let wrong = compare(
            Some(&det(Face::Front, 100.0, 0.9)),
            Some(&det(Face::Back, 100.0, 0.9)),
            0.5,
        );
        assert_eq!(wrong.face_agrees, Some(false));
        assert_eq!(wrong.anchor_px, None);
        // 95 % of 20 allows one disagreement: the second fails.
        t.add(&wrong);
        assert_eq!(t.judge(&rule()), Verdict::Undecided);
        t.add(&wrong);
        assert!(matches!(t.judge(&rule()), Verdict::Fail(_)));
    }

    #[test]
    fn a_candidate_that_sees_nothing_where_the_live_model_is_confident_disagrees() {
        let c = compare(Some(&det(Face::Back, 100.0, 0.9)), None, 0.5);
        assert_eq!((c.counted, c.face_agrees), (true, Some(false)));
    }

    #[test]
    fn anchors_further_than_the_rule_allows_fail_at_k_frames() {
        let mut t = Tally::default();
        for _ in 0..20 {
            t.add(&compare(
                Some(&det(Face::Front, 100.0, 0.9)),
                Some(&det(Face::Front, 108.0, 0.9)),
                0.5,
            ));
        }
        match t.judge(&rule()) {
            Verdict::Fail(why) => assert!(why.contains("8.00 px"), "{why}"),
            v => panic!("{v:?}"),
        }
    }

    #[test]
    fn the_tasks_the_rule_asks_for_must_end_before_a_pass() {
        let r = ShadowConfig {
            frames: 1,
            tasks: 2,
            ..ShadowConfig::default()
        };
        let mut t = Tally::default();
        t.add(&compare(
            Some(&det(Face::Front, 100.0, 0.9)),
            Some(&det(Face::Front, 100.0, 0.9)),
            0.5,
        ));
        t.set_tasks(1);
        assert_eq!(t.judge(&r), Verdict::Undecided);
        t.set_tasks(2);
        assert!(matches!(t.judge(&r), Verdict::Pass(_)));
    }
}
