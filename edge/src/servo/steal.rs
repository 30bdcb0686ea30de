//! CPU time the hypervisor took from this virtual machine ("steal" in `/proc/stat`), set beside
//! the control loop's late wake-ups window by window.
//!
//! A control thread with SCHED_FIFO that wakes up tens of milliseconds late, while its cycle
//! takes tens of microseconds, was either preempted inside the guest or not scheduled by the
//! host at all. Steal counts the second: when the late windows are the ones with steal, the
//! lateness is the platform's, and no change to the loop removes it. Read on the telemetry
//! side once per window, never in the control thread (it is file I/O).

use serde::Serialize;

/// Windows later than this are "late" (µs): the edge agent issue's limit on the worst wake-up.
pub const LATE_US: f64 = 1000.0;
/// How many of the latest windows' worst wake-ups the summary lists.
const WORST: usize = 8;

/// Why steal could not be read.
#[derive(Debug, thiserror::Error)]
pub enum StealError {
    /// `/proc/stat` could not be read.
    #[error("reading /proc/stat: {0}")]
    Read(#[from] std::io::Error),
    /// The line of the CPU asked for is not there (or has no steal column: kernels before 2.6.11).
    #[error("/proc/stat has no steal column for {0}")]
    NoLine(String),
}

/// Steal in `stat` (the text of `/proc/stat`) in clock ticks: of CPU `cpu`, or of all CPUs.
pub fn parse_ticks(stat: &str, cpu: Option<usize>) -> Result<u64, StealError> {
    let name = line_name(cpu);
    stat.lines()
        .find_map(|line| {
            let mut fields = line.split_whitespace();
            (fields.next() == Some(name.as_str()))
                // user nice system idle iowait irq softirq steal …
                .then(|| fields.nth(7).and_then(|s| s.parse::<u64>().ok()))
                .flatten()
        })
        .ok_or(StealError::NoLine(name))
}

/// The `/proc/stat` line of CPU `cpu` (`cpuN`), or of all CPUs (`cpu`).
fn line_name(cpu: Option<usize>) -> String {
    cpu.map_or_else(|| "cpu".to_string(), |c| format!("cpu{c}"))
}

/// Steal so far (ms) of CPU `cpu`, or of all CPUs together.
pub fn read_ms(cpu: Option<usize>) -> Result<f64, StealError> {
    let text = std::fs::read_to_string("/proc/stat")?;
    let ticks = parse_ticks(&text, cpu)?;
    Ok(ticks as f64 * 1000.0 / clock_ticks_per_s())
}

fn clock_ticks_per_s() -> f64 {
    // SAFETY: sysconf reads a constant of the running system and touches no memory of ours.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    // USER_HZ is 100 on every Linux build that matters; sysconf fails only on a broken libc.
    if hz > 0 {
        hz as f64
    } else {
        100.0
    }
}

/// One window's worst wake-up and the steal taken while it ran.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Window {
    /// Seconds since the first window.
    pub at_s: f64,
    /// The window's latest wake-up after its deadline (µs).
    pub max_late_us: f64,
    /// Steal during the window (ms).
    pub steal_ms: f64,
}

/// Late windows against windows with steal, over a run.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct StallReport {
    /// Which steal was read: `cpuN` (the control thread's pinned CPU) or `cpu` (all of them).
    pub cpu: String,
    /// Windows seen.
    pub windows: u64,
    /// Windows with any steal.
    pub windows_with_steal: u64,
    /// Windows whose worst wake-up was later than [`LATE_US`].
    pub late: u64,
    /// Late windows with steal.
    pub late_with_steal: u64,
    /// Steal over the run (ms).
    pub steal_ms: f64,
    /// The latest wake-ups, worst first.
    pub worst: Vec<Window>,
}

impl StallReport {
    /// An empty report for steal of `cpu` (`None`: all CPUs).
    pub fn new(cpu: Option<usize>) -> Self {
        Self {
            cpu: line_name(cpu),
            ..Self::default()
        }
    }

    /// Adds one window.
    pub fn add(&mut self, w: Window) {
        self.windows += 1;
        // Steal is counted in whole ticks: any tick is steal.
        let stolen = w.steal_ms > 0.0;
        let late = w.max_late_us > LATE_US;
        self.windows_with_steal += u64::from(stolen);
        self.late += u64::from(late);
        self.late_with_steal += u64::from(late && stolen);
        self.steal_ms += w.steal_ms;
        let at = self
            .worst
            .partition_point(|o| o.max_late_us >= w.max_late_us);
        if at < WORST {
            self.worst.insert(at, w);
            self.worst.truncate(WORST);
        }
    }

    /// Late windows with steal as a share of late windows, against windows with steal as a
    /// share of all: how much likelier steal is where the loop was late (`None` without either).
    pub fn steal_lift(&self) -> Option<f64> {
        if self.late == 0 || self.windows_with_steal == 0 {
            return None;
        }
        let in_late = self.late_with_steal as f64 / self.late as f64;
        let overall = self.windows_with_steal as f64 / self.windows as f64;
        Some(in_late / overall)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const STAT: &str = "cpu  2195590 50 107888 1262533 12410 0 5207 6008 0 0\n\
                        cpu0 1072507 18 51128 661646 4173 0 2285 2985 0 0\n\
                        cpu1 1123083 31 56759 600886 8237 0 2921 3023 0 0\n\
                        intr 15034634 0 0\n";

    #[test]
    fn steal_is_the_eighth_number_of_the_cpus_line() {
        assert_eq!(parse_ticks(STAT, None).unwrap(), 6008);
        assert_eq!(parse_ticks(STAT, Some(0)).unwrap(), 2985);
        assert_eq!(parse_ticks(STAT, Some(1)).unwrap(), 3023);
    }

    #[test]
    fn a_cpu_the_machine_lacks_is_named() {
        let e = parse_ticks(STAT, Some(7)).unwrap_err();
        assert_eq!(e.to_string(), "/proc/stat has no steal column for cpu7");
        // An old kernel's line without the steal column.
        let e = parse_ticks("cpu 1 2 3 4 5 6 7\n", None).unwrap_err();
        assert!(matches!(e, StealError::NoLine(ref n) if n == "cpu"), "{e}");
    }

    #[test]
    fn this_machine_reports_steal() {
        let ms = read_ms(None).unwrap();
        assert!(ms >= 0.0 && ms.is_finite(), "{ms}");
    }

    #[test]
    fn report_counts_late_windows_with_steal_and_keeps_the_worst() {
        let mut r = StallReport::new(Some(1));
        let w = |at_s, max_late_us, steal_ms| Window {
            at_s,
            max_late_us,
            steal_ms,
        };
        r.add(w(0.0, 5.0, 0.0));
        r.add(w(1.0, 31_000.0, 30.0));
        r.add(w(2.0, 2_000.0, 0.0));
        r.add(w(3.0, 40.0, 10.0));
        assert_eq!(r.cpu, "cpu1");
        assert_eq!((r.windows, r.windows_with_steal), (4, 2));
        assert_eq!((r.late, r.late_with_steal), (2, 1));
        assert!((r.steal_ms - 40.0).abs() < 1e-9);
        let order: Vec<f64> = r.worst.iter().map(|w| w.max_late_us).collect();
        assert_eq!(order, vec![31_000.0, 2_000.0, 40.0, 5.0]);
        // Half of the late windows have steal, against half of all windows.
        assert!((r.steal_lift().unwrap() - 1.0).abs() < 1e-9);
        for k in 0..20 {
            r.add(w(4.0 + f64::from(k), 1.0, 0.0));
        }
        assert_eq!(r.worst.len(), WORST);
        assert_eq!(r.worst[0].max_late_us, 31_000.0);
    }

    #[test]
    fn no_lift_without_late_windows() {
        let mut r = StallReport::new(None);
        r.add(Window {
            at_s: 0.0,
            max_late_us: 3.0,
            steal_ms: 10.0,
        });
        assert_eq!(r.steal_lift(), None);
    }
}
