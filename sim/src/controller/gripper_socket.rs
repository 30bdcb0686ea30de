//! The Robotiq URCap's gripper socket (TCP 63352): `GET VAR` answered `VAR value`, `SET VAR
//! value [VAR value …]` answered `ack`, one request per line.

use super::Shared;
use agile_shared::robotiq::Var;
use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

/// Serves one gripper socket client until it closes.
pub(crate) fn serve(stream: TcpStream, shared: Arc<Shared>, _id: u64) {
    let _ = stream.set_read_timeout(Some(Duration::from_millis(200)));
    let _ = stream.set_nodelay(true);
    let Ok(mut out) = stream.try_clone() else {
        return;
    };
    let mut reader = BufReader::new(stream);
    let mut line = String::new();
    while !shared.stop.load(Ordering::Relaxed) {
        match reader.read_line(&mut line) {
            Ok(0) => return,
            Ok(_) if line.ends_with('\n') => {}
            Ok(_) | Err(_) if line.len() < 1024 => continue,
            _ => return,
        }
        let a = answer(&shared, line.trim());
        line.clear();
        if writeln!(out, "{a}").is_err() {
            return;
        }
    }
}

/// The answer to one request line. Anything malformed is answered `?` (the simulator's
/// choice; the URCap's own answer to garbage is not documented).
pub(crate) fn answer(shared: &Shared, line: &str) -> String {
    let mut words = line.split_whitespace();
    let mut core = shared.core();
    match words.next() {
        Some("GET") => match (words.next().and_then(Var::from_name), words.next()) {
            (Some(v), None) => format!("{} {}", v.name(), core.gripper_get(v)),
            _ => "?".into(),
        },
        Some("SET") => {
            let rest: Vec<&str> = words.collect();
            if rest.is_empty() || !rest.len().is_multiple_of(2) {
                return "?".into();
            }
            let mut pairs = Vec::with_capacity(rest.len() / 2);
            for p in rest.chunks(2) {
                match (Var::from_name(p[0]), p[1].parse::<u8>()) {
                    (Some(v), Ok(x)) => pairs.push((v, x)),
                    _ => return "?".into(),
                }
            }
            if core.gripper_set(&pairs) {
                "ack".into()
            } else {
                "?".into()
            }
        }
        _ => "?".into(),
    }
}
