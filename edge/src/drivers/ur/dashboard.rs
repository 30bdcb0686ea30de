//! A client of the controller's dashboard server (TCP 29999): one line out, one line back.
//! Recovery (unlock a protective stop, power on, release the brakes, play) goes through here,
//! and only on an operator's command: the driver never recovers a safety stop by itself.

use super::UrError;
use std::io::{BufRead, BufReader, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::time::Duration;

/// The operator commands the edge forwards to the dashboard server.
pub const RECOVERY_COMMANDS: [&str; 5] = [
    "unlock protective stop",
    "close safety popup",
    "power on",
    "brake release",
    "play",
];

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
