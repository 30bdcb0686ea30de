//! Deadline loop bookkeeping (no timing assertions: those are the loop_jitter bench's job).

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_edge::servo::timing::{run_deadline_loop, Cycle, PeriodStats};

#[test]
fn percentiles_come_from_the_histogram() {
    let mut s = PeriodStats::new(50.0);
    for us in 0..100u64 {
        s.record(us * 1000, false);
    }
    s.record(30_000_000, true); // 30 ms: overflow bucket
    let sum = s.summary(false);
    assert_eq!(sum.cycles, 101);
    assert_eq!(sum.deadline_misses, 1);
    assert_eq!(sum.period_error_p50_us, 51.0);
    assert_eq!(sum.period_error_max_us, 30_000.0);
    let after = s.summary(true);
    assert_eq!(after.cycles, 101);
    assert_eq!(s.summary(false).period_error_p50_us, 0.0, "window reset");
    assert_eq!(s.summary(false).cycles, 101, "totals keep counting");
}

#[test]
fn no_percentile_is_above_the_maximum_seen() {
    // 14.3 µs lies in the 14..15 µs bucket, whose upper edge is 15: p99 must say 14.3, as max.
    let mut s = PeriodStats::new(50.0);
    for _ in 0..50 {
        s.record(2_000, false);
    }
    s.record(14_300, false);
    let w = s.summary(false);
    assert_eq!(w.period_error_max_us, 14.3);
    assert_eq!(w.period_error_p99_us, 14.3);
    // A percentile is its bucket's upper edge where that is below the maximum: 2 µs → 3.
    assert_eq!(w.period_error_p50_us, 3.0);
    let t = s.total();
    assert!(t.period_error_p99_us <= t.period_error_max_us, "{t:?}");
    assert_eq!(t.period_error_p99_us, 14.3);
}

struct Count(u64, u64);
impl Cycle for Count {
    fn cycle(&mut self, _deadline_ns: u64) -> bool {
        self.0 += 1;
        self.0 < self.1
    }
}

#[test]
fn the_loop_runs_until_the_body_stops_it_and_reports_windows() {
    let mut body = Count(0, 25);
    let mut stats = PeriodStats::new(500.0);
    let mut windows = Vec::new();
    run_deadline_loop(2_000_000, 0, 1000, 10, &mut body, &mut stats, &mut |s| {
        windows.push(s)
    });
    assert_eq!(body.0, 25);
    assert_eq!(windows.len(), 2);
    assert_eq!(windows[1].cycles, 20);
}

struct Slow;
impl Cycle for Slow {
    fn cycle(&mut self, _deadline_ns: u64) -> bool {
        std::thread::sleep(std::time::Duration::from_millis(5));
        true
    }
}

#[test]
fn overruns_are_counted_as_misses() {
    let mut stats = PeriodStats::new(1000.0);
    run_deadline_loop(1_000_000, 0, 5, 100, &mut Slow, &mut stats, &mut |_| {});
    assert_eq!(stats.summary(false).deadline_misses, 5);
}
