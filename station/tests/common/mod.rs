//! Helpers the station's system tests share: child processes that die with the test, free
//! loopback ports, the sibling agile-edge binary.

#![allow(dead_code)] // each test binary uses its own subset

pub mod models;
pub mod proxy;

use std::path::{Path, PathBuf};
use std::process::Child;
use std::time::{Duration, Instant};

/// A child process killed when dropped.
pub struct Proc(pub Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A loopback port nobody listens on now.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// The agile-edge binary `cargo test --workspace` built beside this test.
pub fn edge_binary() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let bin = exe.parent().unwrap().parent().unwrap().join("agile-edge");
    assert!(
        bin.exists(),
        "{} missing: build it first (cargo build -p agile-edge; make test does)",
        bin.display()
    );
    bin
}

/// Waits for `p` to exit, at most `secs`.
pub fn wait_exit(p: &mut Proc, secs: u64) -> std::process::ExitStatus {
    let end = Instant::now() + Duration::from_secs(secs);
    loop {
        if let Some(s) = p.0.try_wait().unwrap() {
            return s;
        }
        assert!(Instant::now() < end, "process did not exit within {secs} s");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Waits for `p` to exit, at most `secs`; `None` when it has not (dropping `p` kills it). For
/// third-party helpers whose shutdown is not what a test checks.
pub fn exited_within(p: &mut Proc, secs: u64) -> Option<std::process::ExitStatus> {
    let end = Instant::now() + Duration::from_secs(secs);
    while Instant::now() < end {
        if let Some(s) = p.0.try_wait().unwrap() {
            return Some(s);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    None
}

/// Writes a text file.
pub fn write(path: &Path, text: &str) {
    std::fs::write(path, text).unwrap();
}

/// SIGINT to `p` (a clean stop).
pub fn interrupt(p: &Proc) {
    // SAFETY: kill(2) on our own child's pid.
    unsafe {
        libc::kill(p.0.id() as i32, libc::SIGINT);
    }
}

/// Sends SIGTERM, what systemd, docker and podman stop a service with.
pub fn terminate(p: &Proc) {
    // SAFETY: kill(2) on our own child's pid.
    unsafe {
        libc::kill(p.0.id() as i32, libc::SIGTERM);
    }
}

/// A fresh folder for one test.
pub fn test_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("agile-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn rerun_cli() -> PathBuf {
    let python = env!("AGILE_VENV_PYTHON");
    let rerun = Path::new(python).with_file_name("rerun");
    assert!(
        rerun.exists(),
        "{} missing: run scripts/setup-venv.sh (make test does)",
        rerun.display()
    );
    rerun
}

/// Checks `rrd` with Rerun's own CLI (PyPI `rerun-sdk`, in the project venv): it verifies, and
/// it holds data for each of `entities` (`/path@Archetype:component` columns).
pub fn check_rrd(rrd: &Path, entities: &[&str]) {
    let verify = std::process::Command::new(rerun_cli())
        .args(["rrd", "verify"])
        .arg(rrd)
        .output()
        .unwrap();
    assert!(
        verify.status.success(),
        "rerun rrd verify {}: {}{}",
        rrd.display(),
        String::from_utf8_lossy(&verify.stdout),
        String::from_utf8_lossy(&verify.stderr)
    );
    check_rrd_columns(rrd, entities);
}

/// Checks that Rerun's CLI reads `rrd` and finds data for each of `entities` — for a stream a
/// receiver wrote, which has no footer to verify when the receiver is interrupted.
pub fn check_rrd_columns(rrd: &Path, entities: &[&str]) {
    let print = std::process::Command::new(rerun_cli())
        .args(["rrd", "print", "-v"])
        .arg(rrd)
        .output()
        .unwrap();
    assert!(print.status.success(), "rerun rrd print {}", rrd.display());
    let listing = String::from_utf8_lossy(&print.stdout);
    for e in entities {
        assert!(
            listing.contains(e),
            "{} has no data for {e}:\n{}",
            rrd.display(),
            &listing[..listing.len().min(4000)]
        );
    }
}
