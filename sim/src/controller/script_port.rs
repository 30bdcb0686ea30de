//! The script ports (30001 primary, 30002 secondary, 30003 real-time): a client sends URScript
//! text and closes (or pauses); a primary program replaces the running one.

use super::program::{self, Script};
use super::Shared;
use agile_shared::rtde::TextLevel;
use std::io::Read;
use std::net::TcpStream;
use std::sync::Arc;
use std::time::Duration;

/// The largest script accepted (bytes): UR's own control scripts are ~40 KiB.
const MAX_SCRIPT: usize = 1 << 20;

/// Reads one script from a client: until it closes, or 200 ms pass without a byte.
pub(crate) fn serve(mut stream: TcpStream, shared: Arc<Shared>, _id: u64) {
    let _ = stream.set_read_timeout(Some(Duration::from_millis(200)));
    let mut text = Vec::new();
    let mut chunk = [0u8; 8192];
    loop {
        match stream.read(&mut chunk) {
            Ok(0) => break,
            Ok(n) => {
                text.extend_from_slice(&chunk[..n]);
                if text.len() > MAX_SCRIPT {
                    shared
                        .core()
                        .say(TextLevel::Error, "script over 1 MiB refused");
                    return;
                }
            }
            Err(_) => break,
        }
    }
    let text = String::from_utf8_lossy(&text);
    let mut core = shared.core();
    match program::parse(&text) {
        Ok(Script::Primary(p)) => core.run_program(p),
        Ok(Script::Secondary(name)) => {
            core.say(TextLevel::Info, format!("secondary program {name} ignored"))
        }
        Err(e) => core.say(TextLevel::Error, format!("script not run: {e}")),
    }
}
