//! The control cycle's building blocks do not allocate in steady state: counted with a global
//! allocator over many cycles after warm-up.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_edge::servo::timing::PeriodStats;
use agile_edge::servo::{DropOldest, Latest, SafetyGate};
use agile_edge::spline::SplineStream;
use agile_shared::config::SafetyConfig;
use agile_shared::kinematics::UR5E;
use agile_sim::arm::{ArmSim, ServoParams};
use nalgebra::{Translation3, Vector3};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;
static ALLOCS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    // Only the cycle's own thread is counted: the test harness's threads allocate when they
    // please (under load they did, failing a cycle that allocated nothing).
    static COUNTED: Cell<bool> = const { Cell::new(false) };
}

// SAFETY: forwards to the system allocator, only counting calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if COUNTED.try_with(Cell::get).unwrap_or(false) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(p, l) }
    }
}

#[global_allocator]
static A: Counting = Counting;

#[derive(Clone, Copy)]
struct Plan {
    offset_m: f64,
}

#[test]
fn a_control_cycle_allocates_nothing_after_warm_up() {
    COUNTED.with(|c| c.set(true));
    let q0 = [
        std::f64::consts::PI,
        -1.2,
        1.6,
        -1.97,
        -std::f64::consts::FRAC_PI_2,
        0.0,
    ];
    let gate = SafetyGate::new(UR5E, 0.174, SafetyConfig::default());
    let tcp0 = gate.tcp(&q0);
    let plan: Latest<Plan> = Latest::default();
    plan.publish(Plan { offset_m: 0.0 });
    let out: DropOldest<[f64; 6]> = DropOldest::new(64);
    let mut stats = PeriodStats::new(50.0);
    let mut spline = SplineStream::new(q0, 0.1);
    let mut arm = ArmSim::new(UR5E, q0);
    let p = ServoParams {
        t_s: 0.02,
        lookahead_s: 0.1,
        gain: 300.0,
    };
    let mut cycle = |k: u64| {
        let offset = plan.load().map(|p| p.offset_m).unwrap_or(0.0);
        let x = offset + 0.03 * ((k as f64) * 0.02).sin();
        let target = Translation3::from(Vector3::new(x, 0.0, 0.0)) * tcp0;
        let q = gate.check(&target, &arm.q(), 0.1).unwrap();
        if k.is_multiple_of(5) && spline.admissible(&q, &[3.0; 6], &[8.0; 6]) {
            spline.set_next(q);
        }
        let s = spline.advance(0.02);
        arm.servo_j(s.q_rad, p).unwrap();
        arm.step(0.02);
        out.push(arm.q());
        let _ = out.pop();
        stats.record(1000 * (k % 7), false);
    };
    for k in 0..50 {
        cycle(k);
    }
    // The counter does see allocations.
    let probe = ALLOCS.load(Ordering::Relaxed);
    drop(std::hint::black_box(vec![1u8; 16]));
    assert!(ALLOCS.load(Ordering::Relaxed) > probe);
    let before = ALLOCS.load(Ordering::Relaxed);
    for k in 50..5050 {
        cycle(k);
    }
    let after = ALLOCS.load(Ordering::Relaxed);
    assert_eq!(
        after - before,
        0,
        "{} allocations in 5000 cycles",
        after - before
    );
}
