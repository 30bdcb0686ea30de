//! Loop hand-offs: latest-value swap and drop-oldest queue, across threads.

#![allow(clippy::unwrap_used, clippy::expect_used)] // test helpers may panic

use agile_edge::servo::{DropOldest, Latest};
use std::sync::Arc;

#[test]
fn latest_returns_the_newest_value_and_counts_versions() {
    let l: Latest<u32> = Latest::default();
    assert!(l.load().is_none());
    assert_eq!(l.version(), 0);
    l.publish(1);
    l.publish(2);
    assert_eq!(*l.load().unwrap(), 2);
    assert_eq!(l.version(), 2);
}

#[test]
fn drop_oldest_keeps_the_newest_entries_and_counts_drops() {
    let q = DropOldest::new(3);
    for i in 0..10 {
        q.push(i);
    }
    assert_eq!(q.dropped(), 7);
    assert_eq!(
        (q.pop(), q.pop(), q.pop(), q.pop()),
        (Some(7), Some(8), Some(9), None)
    );
}

#[test]
fn a_fast_producer_never_blocks_and_the_consumer_sees_increasing_values() {
    let q = Arc::new(DropOldest::new(8));
    let latest = Arc::new(Latest::default());
    let (qp, lp) = (q.clone(), latest.clone());
    let producer = std::thread::spawn(move || {
        for i in 0..100_000u64 {
            qp.push(i);
            if i.is_multiple_of(100) {
                lp.publish(i);
            }
        }
    });
    let mut last = None;
    let mut seen = 0u64;
    while !producer.is_finished() || !q.is_empty() {
        if let Some(v) = q.pop() {
            assert!(
                last.is_none_or(|l| v > l),
                "out of order: {v} after {last:?}"
            );
            last = Some(v);
            seen += 1;
        }
    }
    producer.join().unwrap();
    assert_eq!(seen + q.dropped(), 100_000);
    assert_eq!(*latest.load().unwrap(), 99_900);
}
