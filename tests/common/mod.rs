//! Helpers of the system tests that run our binaries as separate processes.

pub mod cell;
#[allow(dead_code)] // only the tests on the real drivers start sim-serve
pub mod sim_serve;

use std::process::{Child, Output};

/// A loopback TCP port free a moment ago.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A child process, killed and reaped when the test ends however it ends.
pub struct Killed(pub Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A finished process's stdout then stderr, for assertions and their messages.
#[allow(dead_code)] // not every test crate that holds this module reads output
pub fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}
