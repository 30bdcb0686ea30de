//! The simulated controller's own bookkeeping, seen from outside: the dashboard's words and a
//! long-running controller that keeps no descriptor of a closed connection.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use agile_sim::controller::core::Identity;
use agile_sim::controller::{catalog_world, ControllerHandle, Ports};
use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

const HOME: [f64; 6] = [2.802, -1.844, 1.839, -1.566, -1.571, -1.911];

fn ask(s: &TcpStream, r: &mut BufReader<TcpStream>, q: &str) -> String {
    writeln!(&*s, "{q}").unwrap();
    let mut a = String::new();
    r.read_line(&mut a).unwrap();
    a.trim().to_owned()
}

#[test]
fn the_dashboard_answers_in_urs_words_and_closed_connections_are_forgotten() {
    let world = catalog_world(HOME, 5).unwrap();
    let c =
        ControllerHandle::spawn(world, Identity::default(), Ports::ephemeral_loopback()).unwrap();
    for _ in 0..20 {
        let s = TcpStream::connect(c.ports().dashboard).unwrap();
        let mut r = BufReader::new(s.try_clone().unwrap());
        let mut greeting = String::new();
        r.read_line(&mut greeting).unwrap();
        assert_eq!(
            greeting.trim(),
            "Connected: Universal Robots Dashboard Server"
        );
        assert_eq!(ask(&s, &mut r, "robotmode"), "Robotmode: RUNNING");
        assert_eq!(ask(&s, &mut r, "safetystatus"), "Safetystatus: NORMAL");
        assert_eq!(ask(&s, &mut r, "programState"), "STOPPED <unnamed>");
        assert_eq!(
            ask(&s, &mut r, "play"),
            "Failed to execute: play",
            "nothing loaded"
        );
        assert!(ask(&s, &mut r, "PolyscopeVersion").contains("5.11.1.108318"));
        assert!(ask(&s, &mut r, "sim part").starts_with("part did-"));
        assert_eq!(
            ask(&s, &mut r, "sim stall"),
            "sim: stall needs milliseconds, at most 60000"
        );
        assert_eq!(ask(&s, &mut r, "quit"), "Disconnected");
    }
    let t0 = Instant::now();
    while c.connections() > 0 {
        assert!(
            t0.elapsed() < Duration::from_secs(3),
            "{} left open",
            c.connections()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    c.shutdown();
}
