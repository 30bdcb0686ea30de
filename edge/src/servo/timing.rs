//! Deadline scheduling for the control thread: absolute wake-ups on CLOCK_MONOTONIC
//! (`clock_nanosleep(TIMER_ABSTIME)`, so errors do not accumulate), optional SCHED_FIFO and CPU
//! affinity, and period statistics kept in a fixed histogram (no allocation per cycle).

use agile_shared::wire::ControlStats;

/// Monotonic time (ns).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Wall-clock time, Unix-epoch nanoseconds (0 before 1970): what wire stamps carry.
pub fn epoch_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// Sleeps until the absolute monotonic time `t_ns`, resuming after signals.
pub fn sleep_until_ns(t_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; a null remainder is allowed with TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            break;
        }
    }
}

/// What real-time settings the thread got.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RtReport {
    /// SCHED_FIFO priority in force, if granted.
    pub fifo_priority: Option<u8>,
    /// CPU pinned to, if granted.
    pub cpu: Option<usize>,
    /// Why a request was not granted (for the log).
    pub refused: Vec<String>,
}

/// Applies SCHED_FIFO and CPU affinity to the calling thread where permitted.
pub fn apply_realtime(priority: Option<u8>, cpu: Option<usize>) -> RtReport {
    let mut r = RtReport {
        fifo_priority: None,
        cpu: None,
        refused: Vec::new(),
    };
    if let Some(p) = priority {
        let param = libc::sched_param {
            sched_priority: i32::from(p),
        };
        // SAFETY: valid sched_param for the calling thread (pid 0).
        let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if rc == 0 {
            r.fifo_priority = Some(p);
        } else {
            r.refused.push(format!(
                "SCHED_FIFO {p}: {}",
                std::io::Error::last_os_error()
            ));
        }
    }
    if let Some(c) = cpu {
        // SAFETY: a zeroed cpu_set_t is the empty set; CPU_SET stays within it for c < 1024.
        let rc = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            if c < 1024 {
                libc::CPU_SET(c, &mut set);
            }
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
        };
        if rc == 0 {
            r.cpu = Some(c);
        } else {
            r.refused.push(format!(
                "affinity to CPU {c}: {}",
                std::io::Error::last_os_error()
            ));
        }
    }
    r
}

/// Histogram resolution (µs) and range: 1 µs buckets up to 20 ms, one overflow bucket.
const BUCKETS: usize = 20_000;

/// Period-error statistics of a deadline loop.
pub struct PeriodStats {
    hist: Box<[u32; BUCKETS + 1]>,
    count: u64,
    max_us: f64,
    /// Since start: never reset.
    total_hist: Box<[u32; BUCKETS + 1]>,
    total_max_us: f64,
    misses: u64,
    cycles: u64,
    rate_hz: f64,
}

impl PeriodStats {
    /// Empty statistics for a loop at `rate_hz` (allocates once, here).
    pub fn new(rate_hz: f64) -> Self {
        Self {
            hist: Box::new([0; BUCKETS + 1]),
            count: 0,
            max_us: 0.0,
            total_hist: Box::new([0; BUCKETS + 1]),
            total_max_us: 0.0,
            misses: 0,
            cycles: 0,
            rate_hz,
        }
    }

    /// Records one wake-up `error_ns` after its deadline.
    pub fn record(&mut self, error_ns: u64, missed: bool) {
        let us = error_ns as f64 / 1000.0;
        let b = (us as usize).min(BUCKETS);
        self.hist[b] += 1;
        self.total_hist[b] += 1;
        self.count += 1;
        self.cycles += 1;
        self.max_us = self.max_us.max(us);
        self.total_max_us = self.total_max_us.max(us);
        if missed {
            self.misses += 1;
        }
    }

    /// Percentile (0..1) of the window, in µs (bucket upper edge).
    pub fn percentile_us(&self, p: f64) -> f64 {
        percentile(&self.hist[..], self.count, p, self.max_us)
    }

    /// Every cycle since start as one summary (the window is left alone).
    pub fn total(&self) -> ControlStats {
        ControlStats {
            rate_hz: self.rate_hz,
            period_error_p50_us: percentile(
                &self.total_hist[..],
                self.cycles,
                0.5,
                self.total_max_us,
            ),
            period_error_p99_us: percentile(
                &self.total_hist[..],
                self.cycles,
                0.99,
                self.total_max_us,
            ),
            period_error_max_us: self.total_max_us,
            deadline_misses: self.misses,
            cycles: self.cycles,
        }
    }

    /// The window as a wire summary; `reset` starts a new window (totals keep counting).
    pub fn summary(&mut self, reset: bool) -> ControlStats {
        let s = ControlStats {
            rate_hz: self.rate_hz,
            period_error_p50_us: self.percentile_us(0.5),
            period_error_p99_us: self.percentile_us(0.99),
            period_error_max_us: self.max_us,
            deadline_misses: self.misses,
            cycles: self.cycles,
        };
        if reset {
            self.hist.fill(0);
            self.count = 0;
            self.max_us = 0.0;
        }
        s
    }
}

/// Percentile `p` of a histogram of `count` samples: the bucket's upper edge (µs), never above
/// the maximum seen (the edge of the maximum's own bucket is above it), the maximum for the
/// overflow bucket.
fn percentile(hist: &[u32], count: u64, p: f64, max_us: f64) -> f64 {
    if count == 0 {
        return 0.0;
    }
    let target = ((count as f64) * p).ceil().max(1.0) as u64;
    let mut seen = 0u64;
    for (i, &n) in hist.iter().enumerate() {
        seen += u64::from(n);
        if seen >= target {
            return if i == BUCKETS {
                max_us
            } else {
                ((i + 1) as f64).min(max_us)
            };
        }
    }
    max_us
}

/// A loop body called once per period.
pub trait Cycle {
    /// One cycle's work at deadline `deadline_ns`; return `false` to stop the loop.
    fn cycle(&mut self, deadline_ns: u64) -> bool;
}

/// Sleeps until `spin_ns` before `t_ns`, then spins on the clock until `t_ns`: the kernel's
/// timer wake-up latency (tens of µs on a VM) is paid before the deadline instead of after it.
pub fn wait_until_ns(t_ns: u64, spin_ns: u64) {
    if spin_ns > 0 {
        sleep_until_ns(t_ns.saturating_sub(spin_ns));
        while monotonic_ns() < t_ns {
            std::hint::spin_loop();
        }
    } else {
        sleep_until_ns(t_ns);
    }
}

/// Locks the process's pages in memory (`mlockall`, current and future), so the control thread
/// never waits on a page fault.
pub fn lock_memory() -> Result<(), String> {
    // SAFETY: mlockall takes flags only and touches no Rust-visible memory.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc == 0 {
        Ok(())
    } else {
        Err(format!("mlockall: {}", std::io::Error::last_os_error()))
    }
}

/// Runs `body` every `period_ns` on absolute deadlines (each waited for with
/// [`wait_until_ns`], spinning the last `spin_ns`) until it returns `false` or `max_cycles` have
/// run. A cycle that ends past the next deadline is a miss; the loop then skips to the next
/// deadline still ahead instead of bursting to catch up. `on_window` gets a summary every
/// `window` cycles.
pub fn run_deadline_loop(
    period_ns: u64,
    spin_ns: u64,
    max_cycles: u64,
    window: u64,
    body: &mut dyn Cycle,
    stats: &mut PeriodStats,
    on_window: &mut dyn FnMut(ControlStats),
) {
    let mut deadline = monotonic_ns() + period_ns;
    for k in 0..max_cycles {
        wait_until_ns(deadline, spin_ns);
        let woke = monotonic_ns();
        let go_on = body.cycle(deadline);
        let done = monotonic_ns();
        let mut next = deadline + period_ns;
        let missed = done > next;
        if missed {
            // Skip whole periods so the next deadline lies ahead.
            let behind = (done - next) / period_ns + 1;
            next += behind * period_ns;
        }
        stats.record(woke.saturating_sub(deadline), missed);
        if (k + 1) % window.max(1) == 0 {
            on_window(stats.summary(true));
        }
        if !go_on {
            break;
        }
        deadline = next;
    }
}
