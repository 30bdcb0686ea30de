//! A client of the controller's dashboard server (TCP 29999): one line out, one line back.
//! Recovery (unlock a protective stop, power on, release the brakes, play) goes through here,
//! and only on an operator's command: the driver never recovers a safety stop by itself.

use super::UrError;
use crate::drivers::recovery::{CellRecovery, RecoveryError};
use agile_shared::wire::RecoverAction;
use std::io::{BufRead, BufReader, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::time::Duration;

/// One dashboard connection.
pub struct Dashboard {
    reader: BufReader<TcpStream>,
    endpoint: String,
}

impl Dashboard {
    /// Connects and reads the greeting.
    pub fn connect(host: &str, port: u16, timeout: Duration) -> Result<Self, UrError> {
        let endpoint = format!("{host}:{port}");
        let err = |source| UrError::Connect {
            endpoint: endpoint.clone(),
            source,
        };
        let addr = (host, port)
            .to_socket_addrs()
            .map_err(err)?
            .next()
            .ok_or_else(|| err(std::io::ErrorKind::NotFound.into()))?;
        let stream = TcpStream::connect_timeout(&addr, timeout).map_err(err)?;
        stream.set_read_timeout(Some(timeout)).map_err(err)?;
        let mut d = Self {
            reader: BufReader::new(stream),
            endpoint,
        };
        d.line()?;
        Ok(d)
    }

    fn line(&mut self) -> Result<String, UrError> {
        let mut s = String::new();
        match self.reader.read_line(&mut s) {
            Ok(0) => Err(UrError::Closed {
                endpoint: self.endpoint.clone(),
                partial: 0,
            }),
            Ok(_) => Ok(s.trim_end().to_owned()),
            Err(source) => Err(UrError::Io {
                endpoint: self.endpoint.clone(),
                source,
            }),
        }
    }

    /// Sends `command` and returns the controller's answer.
    pub fn command(&mut self, command: &str) -> Result<String, UrError> {
        let io = |source| UrError::Io {
            endpoint: self.endpoint.clone(),
            source,
        };
        writeln!(self.reader.get_mut(), "{command}").map_err(io)?;
        self.line()
    }
}

/// The dashboard as the cell's [`CellRecovery`]: one connection per step (steps are rare and a
/// connection held open across hours would only go stale).
pub struct UrRecovery {
    host: String,
    port: u16,
    timeout: Duration,
}

impl UrRecovery {
    /// Recovery through the dashboard server at `host:port`.
    pub fn new(host: impl Into<String>, port: u16, timeout: Duration) -> Self {
        Self {
            host: host.into(),
            port,
            timeout,
        }
    }
}

impl CellRecovery for UrRecovery {
    fn recover(&mut self, action: RecoverAction) -> Result<String, RecoveryError> {
        let command = action.dashboard_command();
        let answer = Dashboard::connect(&self.host, self.port, self.timeout)
            .and_then(|mut d| d.command(command))
            .map_err(|e| RecoveryError::Unreachable(Box::new(e)))?;
        tracing::warn!("operator recovery: `{command}`: {answer}");
        if answer.starts_with(action.accepted_answer()) {
            Ok(answer)
        } else {
            Err(RecoveryError::Refused { command, answer })
        }
    }
}
