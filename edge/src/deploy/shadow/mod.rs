//! Shadow deployment: a checked candidate model runs beside the live one on the same frames,
//! on its own low-priority thread, and never acts. Each frame's comparison goes out on the
//! robot's `shadow` key; once `[deploy.shadow]`'s rule has its frames (and tasks) the candidate
//! is promoted — swapped in as a deployment is, between frames and never during a task — or
//! rolled back. Without a station subscribed to its reports (the evidence would go
//! unrecorded), out of time, or when the live model changes, it is dropped undecided.
//!
//! The perception thread only clones the frame it has just read into a one-place queue while
//! a shadow runs, after the live result is out; the control thread is not involved (except in
//! the synchronous ablation, where it runs perception itself and so also makes that copy).

pub mod rule;

use super::slot::Loaded;
use super::swap::Swapper;
use crate::agent::telemetry::TaskGauge;
use crate::agent::TaskEvent;
use crate::drivers::Capture;
use crate::perception::{AnchorModel, Perception, SessionSettings};
use crate::servo::timing::monotonic_ns;
use crate::servo::DropOldest;
use agile_shared::config::{PerceptionConfig, ShadowConfig};
use agile_shared::wire::{
    AnchorDetection, Header, ShadowMsg, ShadowProgress, ShadowStatus, WireMessage,
};
use agile_vision::camera::MountedCamera;
use rule::{Tally, Verdict};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// One frame for the shadow: what the camera gave and what the live model read of it.
pub struct ShadowJob {
    /// The frame.
    pub capture: Capture,
    /// The live model's detection (what acted).
    pub live: Option<AnchorDetection>,
    /// The live model's version.
    pub live_version: Arc<String>,
}

/// What the perception thread, the link and a shadow's thread share.
pub struct ShadowFeed {
    active: AtomicBool,
    jobs: DropOldest<ShadowJob>,
    reports: DropOldest<ShadowMsg>,
    /// When (ns, monotonic) a station was last seen subscribed to the reports.
    heard_ns: AtomicU64,
    /// The running shadow's latest tally, for the metrics.
    progress: Mutex<Option<ShadowProgress>>,
}

impl Default for ShadowFeed {
    fn default() -> Self {
        Self {
            active: AtomicBool::new(false),
            // One frame: a shadow slower than the stream skips frames, it never queues them.
            jobs: DropOldest::new(1),
            reports: DropOldest::new(64),
            heard_ns: AtomicU64::new(0),
            progress: Mutex::new(None),
        }
    }
}

impl ShadowFeed {
    /// Whether a shadow runs and wants frames (the perception thread asks every frame).
    pub fn active(&self) -> bool {
        self.active.load(Ordering::Acquire)
    }

    /// Hands the shadow a frame (the perception thread, after the live model read it).
    pub fn offer(&self, job: ShadowJob) {
        self.jobs.push(job);
    }

    /// A station is subscribed to the reports now (the link tells, while a shadow runs).
    pub fn heard(&self, now_ns: u64) {
        self.heard_ns.store(now_ns, Ordering::Release);
    }

    /// The next report for the wire (its header is the link's to fill).
    pub fn pop_report(&self) -> Option<ShadowMsg> {
        self.reports.pop()
    }

    /// Reports waiting.
    pub fn reports_waiting(&self) -> usize {
        self.reports.len()
    }

    /// The running shadow's version and tally (`None` when none runs).
    pub fn progress(&self) -> Option<ShadowProgress> {
        self.progress
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }

    fn set_progress(&self, p: Option<ShadowProgress>) {
        *self.progress.lock().unwrap_or_else(|p| p.into_inner()) = p;
    }

    fn set_active(&self, on: bool) {
        self.active.store(on, Ordering::Release);
        if !on {
            while self.jobs.pop().is_some() {}
            self.set_progress(None);
        }
    }
}

/// What a shadow needs besides its model: the frames' calibration and perception settings (the
/// live model's), the rule, the feed, and the task count.
#[derive(Clone)]
pub struct ShadowSetup {
    /// The camera the frames come from.
    pub camera: MountedCamera,
    /// `[perception]`, as the live model runs.
    pub perception: PerceptionConfig,
    /// `[deploy.shadow]`.
    pub rule: ShadowConfig,
    /// Frames in, reports out.
    pub feed: Arc<ShadowFeed>,
    /// Whether a task runs, and how many ended.
    pub tasks: Arc<TaskGauge>,
}

/// A shadow's thread, as the deployer holds it.
pub(crate) struct Running {
    /// The candidate's version.
    pub version: String,
    /// Set with a reason to drop the candidate.
    stop: Arc<Mutex<Option<String>>>,
    handle: JoinHandle<()>,
}

impl Running {
    /// Drops the candidate for `why` (unless its verdict came first) and waits for the thread.
    pub fn end(self, why: &str) {
        *self.stop.lock().unwrap_or_else(|p| p.into_inner()) = Some(why.to_string());
        if self.handle.join().is_err() {
            tracing::error!("the shadow thread of {} panicked", self.version);
        }
    }

    /// Whether the thread has ended (its verdict given).
    pub fn finished(&self) -> bool {
        self.handle.is_finished()
    }
}

/// The candidate as pushed: its bytes (to load it again for the live stream's settings when
/// promoted) and its session loaded for the shadow.
pub(crate) struct Candidate {
    /// The .onnx file.
    pub onnx: Vec<u8>,
    /// Version and the shadow's session.
    pub loaded: Loaded,
    /// Settings the live stream's sessions are made with.
    pub settings: SessionSettings,
}

/// Starts `c` in shadow beside the live model `live`; promotion goes through `swapper`.
pub(crate) fn start(
    setup: &ShadowSetup,
    c: Candidate,
    live: Arc<String>,
    swapper: Arc<Swapper>,
    events: Arc<DropOldest<(u64, TaskEvent)>>,
) -> std::io::Result<Running> {
    let version = c.loaded.version.to_string();
    let stop = Arc::new(Mutex::new(None));
    let mut body = Body {
        setup: setup.clone(),
        stop: stop.clone(),
        live,
        swapper,
        events,
    };
    // Armed before the thread starts, so the first frames are not missed and the grace for a
    // station to subscribe counts from now.
    setup.feed.heard(monotonic_ns());
    setup.feed.set_active(true);
    let handle = std::thread::Builder::new()
        .name("shadow".into())
        .spawn(move || body.run(c));
    match handle {
        Ok(handle) => Ok(Running {
            version,
            stop,
            handle,
        }),
        Err(e) => {
            setup.feed.set_active(false);
            Err(e)
        }
    }
}

struct Body {
    setup: ShadowSetup,
    stop: Arc<Mutex<Option<String>>>,
    live: Arc<String>,
    swapper: Arc<Swapper>,
    events: Arc<DropOldest<(u64, TaskEvent)>>,
}

/// Below the control and perception threads: the shadow takes what CPU is left.
fn lower_priority() {
    #[cfg(target_os = "linux")]
    // SAFETY: setpriority with `who` 0 only changes the calling thread's nice value on Linux.
    unsafe {
        if libc::setpriority(libc::PRIO_PROCESS, 0, 10) != 0 {
            tracing::warn!("the shadow thread runs at normal priority: setpriority refused");
        }
    }
}

impl Body {
    fn run(&mut self, c: Candidate) {
        lower_priority();
        let version = c.loaded.version.clone();
        let (status, detail) = self.judge(c);
        self.setup.feed.set_active(false);
        match status {
            ShadowStatus::Promoted => tracing::info!("shadow of {version}: promoted: {detail}"),
            _ => tracing::warn!("shadow of {version}: {}: {detail}", status.name()),
        }
        self.events.push((
            monotonic_ns(),
            TaskEvent::Shadow {
                version: version.to_string(),
                live_version: self.live.to_string(),
                status,
                detail,
            },
        ));
    }

    fn stopped(&self) -> Option<String> {
        self.stop.lock().unwrap_or_else(|p| p.into_inner()).take()
    }

    /// Runs the candidate until the rule decides, then promotes or rolls it back.
    fn judge(&mut self, c: Candidate) -> (ShadowStatus, String) {
        let Candidate {
            onnx,
            loaded,
            settings,
        } = c;
        let rule = self.setup.rule.clone();
        let feed = self.setup.feed.clone();
        let mut perception =
            Perception::configured(loaded.model, self.setup.camera, &self.setup.perception);
        let started = Instant::now();
        let ended_before = self.setup.tasks.ended();
        let grace_ns = (rule.station_grace_s * 1e9) as u64;
        let mut tally = Tally::default();
        let verdict = loop {
            if let Some(why) = self.stopped() {
                return (ShadowStatus::Dropped, why);
            }
            if started.elapsed().as_secs_f64() > rule.max_duration_s {
                return (
                    ShadowStatus::Dropped,
                    format!(
                        "undecided after {:.0} s (deploy.shadow.max_duration_s): {} of {} counted frames",
                        rule.max_duration_s,
                        tally.to_wire(&rule).counted,
                        rule.frames
                    ),
                );
            }
            let now = monotonic_ns();
            let heard = feed.heard_ns.load(Ordering::Acquire);
            if now.saturating_sub(heard) > grace_ns {
                return (
                    ShadowStatus::Dropped,
                    format!(
                        "no station has recorded the shadow's reports for {:.0} s \
                         (deploy.shadow.station_grace_s): the live model keeps running",
                        rule.station_grace_s
                    ),
                );
            }
            let Some(job) = feed.jobs.pop() else {
                std::thread::sleep(Duration::from_millis(5));
                continue;
            };
            if job.live_version != self.live {
                return (
                    ShadowStatus::Dropped,
                    format!(
                        "the live model changed to {} during the shadow",
                        job.live_version
                    ),
                );
            }
            let perceived = match perception.perceive(&job.capture.rgb, &job.capture.depth) {
                Ok(p) => p,
                Err(e) => {
                    return (
                        ShadowStatus::RolledBack,
                        format!("the candidate failed on a frame: {e}"),
                    )
                }
            };
            let cmp = rule::compare(
                job.live.as_ref(),
                perceived.detection.as_ref(),
                rule.confident,
            );
            tally.add(&cmp);
            tally.set_tasks(self.setup.tasks.ended().saturating_sub(ended_before));
            feed.set_progress(Some(ShadowProgress {
                version: loaded.version.to_string(),
                live_version: self.live.to_string(),
                tally: tally.to_wire(&rule),
            }));
            feed.reports.push(ShadowMsg {
                header: Header {
                    schema: ShadowMsg::SCHEMA,
                    stamp_ns: job.capture.stamp_ns,
                    seq: 0,
                },
                live_version: job.live_version.to_string(),
                candidate_version: loaded.version.to_string(),
                live: job.live,
                candidate: perceived.detection,
                counted: cmp.counted,
                face_agrees: cmp.face_agrees,
                anchor_px: cmp.anchor_px,
                anchor_mm: cmp.anchor_mm,
                candidate_confidence: perceived.raw.confidence,
                candidate_t_inf_us: perceived.t_inf_us,
                tally: tally.to_wire(&rule),
            });
            match tally.judge(&rule) {
                Verdict::Undecided => continue,
                v => break v,
            }
        };
        match verdict {
            Verdict::Pass(figures) => self.promote(&onnx, &loaded.version, &settings, figures),
            Verdict::Fail(why) => (ShadowStatus::RolledBack, why),
            Verdict::Undecided => (ShadowStatus::Dropped, "undecided".into()),
        }
    }

    /// Swaps the candidate in, loaded for the live stream's settings, between tasks: the
    /// stream takes it only while no task runs, and a task that outlasts the swap's timeout
    /// is waited out and the swap offered again.
    fn promote(
        &self,
        onnx: &[u8],
        version: &Arc<String>,
        settings: &SessionSettings,
        figures: String,
    ) -> (ShadowStatus, String) {
        let t0 = Instant::now();
        let model = match AnchorModel::from_bytes(onnx, settings.clone()) {
            Ok(m) => m,
            Err(e) => {
                return (
                    ShadowStatus::Dropped,
                    format!("it passed ({figures}) but did not load for the live stream: {e}"),
                )
            }
        };
        let mut m = Loaded {
            version: version.clone(),
            model,
        };
        let mut waited = false;
        loop {
            // Never mid-task: the task that runs ends with the model it started with.
            while self.setup.tasks.running() {
                if let Some(why) = self.stopped() {
                    return (
                        ShadowStatus::Dropped,
                        format!("{why} (it had passed: {figures})"),
                    );
                }
                waited = true;
                std::thread::sleep(Duration::from_millis(20));
            }
            if *self.swapper.running() != *self.live {
                return (
                    ShadowStatus::Dropped,
                    format!(
                        "it passed ({figures}) but the live model is now {}",
                        self.swapper.running()
                    ),
                );
            }
            match self.swapper.swap_in(m, t0, true) {
                Ok(s) => {
                    let after = if waited {
                        " (swapped after the running task ended)"
                    } else {
                        ""
                    };
                    return (
                        ShadowStatus::Promoted,
                        format!(
                            "{figures}; {} runs, {} kept for rollback{after}",
                            s.version, s.previous
                        ),
                    );
                }
                // A task began before the stream took it: offered again after that task.
                Err((e, back)) if e.check == super::Check::Swap && self.setup.tasks.running() => {
                    m = back;
                    waited = true;
                }
                Err((e, _)) => {
                    return (
                        ShadowStatus::Dropped,
                        format!("it passed ({figures}) but the swap failed: {e}"),
                    )
                }
            }
        }
    }
}
