//! The URCap's gripper socket (TCP 63352 on the UR controller): `GET VAR` → `VAR value`,
//! `SET VAR value …` → `ack`.

use super::{RobotiqError, Transport};
use agile_shared::robotiq::Var;
use std::io::{BufRead, BufReader, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::time::Duration;

/// The socket transport.
pub struct SocketTransport {
    host: String,
    port: u16,
    timeout: Duration,
    conn: Option<BufReader<TcpStream>>,
    line: String,
    out: String,
}

impl SocketTransport {
    /// The URCap socket at `host:port`, each answer awaited at most `timeout`.
    pub fn new(host: impl Into<String>, port: u16, timeout: Duration) -> Self {
        Self {
            host: host.into(),
            port,
            timeout,
            conn: None,
            line: String::new(),
            out: String::new(),
        }
    }

    fn io(&self, source: std::io::Error) -> RobotiqError {
        if matches!(
            source.kind(),
            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
        ) {
            return RobotiqError::Timeout {
                endpoint: self.endpoint(),
                waited_ms: self.timeout.as_millis() as u64,
            };
        }
        RobotiqError::Io {
            endpoint: self.endpoint(),
            source,
        }
    }

    fn exchange(&mut self, lines: usize) -> Result<Vec<String>, RobotiqError> {
        let out = std::mem::take(&mut self.out);
        let conn = self.conn.as_mut().ok_or(RobotiqError::NotConnected)?;
        let w = conn.get_mut().write_all(out.as_bytes());
        self.out = out;
        w.map_err(|e| self.io(e))?;
        let mut answers = Vec::with_capacity(lines);
        for _ in 0..lines {
            self.line.clear();
            let conn = self.conn.as_mut().ok_or(RobotiqError::NotConnected)?;
            match conn.read_line(&mut self.line) {
                Ok(0) => {
                    return Err(RobotiqError::Io {
                        endpoint: self.endpoint(),
                        source: std::io::ErrorKind::UnexpectedEof.into(),
                    })
                }
                Ok(_) => answers.push(self.line.trim().to_owned()),
                Err(e) => return Err(self.io(e)),
            }
        }
        Ok(answers)
    }
}

impl Transport for SocketTransport {
    fn endpoint(&self) -> String {
        format!("{}:{}", self.host, self.port)
    }

    fn open(&mut self) -> Result<(), RobotiqError> {
        let endpoint = self.endpoint();
        let err = |source| RobotiqError::Io {
            endpoint: endpoint.clone(),
            source,
        };
        let addr = (self.host.as_str(), self.port)
            .to_socket_addrs()
            .map_err(err)?
            .next()
            .ok_or_else(|| err(std::io::ErrorKind::NotFound.into()))?;
        let s = TcpStream::connect_timeout(&addr, self.timeout).map_err(err)?;
        s.set_read_timeout(Some(self.timeout)).map_err(err)?;
        s.set_nodelay(true).map_err(err)?;
        self.conn = Some(BufReader::new(s));
        Ok(())
    }

    fn get(&mut self, vars: &[Var], out: &mut [u8]) -> Result<(), RobotiqError> {
        self.out.clear();
        for v in vars {
            self.out.push_str("GET ");
            self.out.push_str(v.name());
            self.out.push('\n');
        }
        let answers = self.exchange(vars.len())?;
        for ((v, a), slot) in vars.iter().zip(&answers).zip(out.iter_mut()) {
            let value =
                a.strip_prefix(v.name())
                    .map(str::trim)
                    .ok_or_else(|| RobotiqError::BadAnswer {
                        endpoint: self.endpoint(),
                        request: format!("GET {}", v.name()),
                        answer: a.clone(),
                    })?;
            // The URCap answers `?` while the gripper cannot be read (an e-stop).
            if value.starts_with('?') {
                return Err(RobotiqError::NotReadable { var: v.name() });
            }
            *slot = value.parse().map_err(|_| RobotiqError::BadAnswer {
                endpoint: self.endpoint(),
                request: format!("GET {}", v.name()),
                answer: a.clone(),
            })?;
        }
        Ok(())
    }

    fn set(&mut self, pairs: &[(Var, u8)]) -> Result<(), RobotiqError> {
        self.out.clear();
        self.out.push_str("SET");
        for (v, x) in pairs {
            self.out.push(' ');
            self.out.push_str(v.name());
            self.out.push(' ');
            self.out.push_str(&x.to_string());
        }
        let request = self.out.clone();
        self.out.push('\n');
        let answers = self.exchange(1)?;
        match answers.first().map(String::as_str) {
            Some("ack") => Ok(()),
            other => Err(RobotiqError::BadAnswer {
                endpoint: self.endpoint(),
                request,
                answer: other.unwrap_or_default().to_owned(),
            }),
        }
    }
}
