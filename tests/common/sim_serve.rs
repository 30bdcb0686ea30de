//! `agile sim-serve` as a test's simulated cell: started on a loopback address of the test's
//! own (UR's fixed port numbers on it), asked over its dashboard.

use super::Killed;
use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// One dashboard command to the simulated controller at `ip`, its one-line answer.
pub fn dashboard(ip: &str, cmd: &str) -> std::io::Result<String> {
    let s = TcpStream::connect((ip, 29999))?;
    s.set_read_timeout(Some(Duration::from_secs(2)))?;
    let mut r = BufReader::new(s.try_clone()?);
    let mut line = String::new();
    r.read_line(&mut line)?;
    writeln!(&s, "{cmd}")?;
    line.clear();
    r.read_line(&mut line)?;
    Ok(line.trim().to_owned())
}

/// Starts `agile sim-serve --ip IP` with its camera on `camera_port` and `args`, logging to
/// `log`, for at most 150 s; returns once its dashboard answers, with the `sim part` line.
pub fn spawn(ip: &str, camera_port: u16, args: &[&str], log: &Path) -> (Killed, String) {
    let serve = Killed(
        Command::new(env!("CARGO_BIN_EXE_agile"))
            .args(["sim-serve", "--ip", ip])
            .args(args)
            .args(["--camera-listen", &format!("tcp/127.0.0.1:{camera_port}")])
            .args(["--duration-s", "150"])
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(log).unwrap())
            .spawn()
            .unwrap(),
    );
    let t0 = Instant::now();
    loop {
        if let Ok(line) = dashboard(ip, "sim part") {
            return (serve, line);
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "sim-serve did not come up"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}
