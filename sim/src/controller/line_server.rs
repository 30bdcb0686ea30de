//! The text protocols' one loop: a line in, a line out (the dashboard server, the gripper's
//! URCap socket).

use super::Shared;
use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::sync::atomic::Ordering;
use std::time::Duration;

/// Serves `stream` until the client closes, `answer` says to end (its `bool`), or the
/// controller stops. `greeting` is written first when given. A read timeout mid-line keeps
/// what came; a line over 1 KiB ends the connection (it is not a command).
pub(crate) fn serve(
    stream: TcpStream,
    shared: &Shared,
    greeting: Option<&str>,
    mut answer: impl FnMut(&str) -> (String, bool),
) {
    let _ = stream.set_read_timeout(Some(Duration::from_millis(200)));
    let _ = stream.set_nodelay(true);
    let Ok(mut out) = stream.try_clone() else {
        return;
    };
    if let Some(g) = greeting {
        if writeln!(out, "{g}").is_err() {
            return;
        }
    }
    let mut reader = BufReader::new(stream);
    let mut line = String::new();
    while !shared.stop.load(Ordering::Relaxed) {
        match reader.read_line(&mut line) {
            Ok(0) => return,
            Ok(_) if line.ends_with('\n') => {}
            Ok(_) | Err(_) if line.len() < 1024 => continue,
            _ => return,
        }
        let (a, end) = answer(line.trim());
        line.clear();
        if writeln!(out, "{a}").is_err() || end {
            return;
        }
    }
}
