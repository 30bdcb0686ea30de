//! The Robotiq URCap's gripper socket (TCP 63352): `GET VAR` answered `VAR value`, `SET VAR
//! value [VAR value …]` answered `ack`, one request per line.

use super::Shared;
use agile_shared::robotiq::Var;
use std::net::TcpStream;
use std::sync::Arc;

/// Serves one gripper socket client until it closes.
pub(crate) fn serve(stream: TcpStream, shared: Arc<Shared>, _id: u64) {
    super::line_server::serve(stream, &shared, None, |line| (answer(&shared, line), false));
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
