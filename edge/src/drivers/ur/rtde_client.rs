//! A blocking RTDE v2 client: the handshake, recipes and the data stream, one TCP connection.

use super::UrError;
use agile_shared::rtde::{split, Recipe, Reply, Request, TextLevel, Value, PROTOCOL_VERSION};
use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs};
use std::time::{Duration, Instant};

/// The controller's software version.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ControllerVersion {
    /// Major (3 CB3, 5 e-Series).
    pub major: u32,
    /// Minor.
    pub minor: u32,
    /// Bugfix.
    pub bugfix: u32,
    /// Build.
    pub build: u32,
}

impl ControllerVersion {
    /// The controller's real-time rate (Hz): 125 on a CB3, 500 on an e-Series.
    pub fn rate_hz(&self) -> Result<f64, UrError> {
        match self.major {
            3 => Ok(125.0),
            5 => Ok(500.0),
            major => Err(UrError::UnknownController {
                major,
                minor: self.minor,
            }),
        }
    }
}

/// One RTDE connection.
pub struct RtdeClient {
    stream: TcpStream,
    endpoint: String,
    buf: Vec<u8>,
    out: Vec<u8>,
    /// The controller's last text message.
    pub last_text: Option<String>,
}

impl RtdeClient {
    /// Connects to `host:port` within `timeout`.
    pub fn connect(host: &str, port: u16, timeout: Duration) -> Result<Self, UrError> {
        let endpoint = format!("{host}:{port}");
        let connect_err = |source| UrError::Connect {
            endpoint: endpoint.clone(),
            source,
        };
        let addrs: Vec<SocketAddr> = (host, port)
            .to_socket_addrs()
            .map_err(connect_err)?
            .collect();
        let mut last = std::io::Error::new(ErrorKind::NotFound, "no address");
        for a in addrs {
            match TcpStream::connect_timeout(&a, timeout) {
                Ok(stream) => {
                    stream.set_nodelay(true).map_err(connect_err)?;
                    return Ok(Self {
                        stream,
                        endpoint,
                        buf: Vec::with_capacity(4096),
                        out: Vec::with_capacity(256),
                        last_text: None,
                    });
                }
                Err(e) => last = e,
            }
        }
        Err(connect_err(last))
    }

    /// `host:port`.
    pub fn endpoint(&self) -> &str {
        &self.endpoint
    }

    fn io(&self, source: std::io::Error) -> UrError {
        UrError::Io {
            endpoint: self.endpoint.clone(),
            source,
        }
    }

    /// Sends one package.
    pub fn send(&mut self, r: &Request) -> Result<(), UrError> {
        self.out.clear();
        r.encode(&mut self.out)
            .map_err(|source| UrError::Protocol {
                endpoint: self.endpoint.clone(),
                source,
            })?;
        let out = std::mem::take(&mut self.out);
        let w = self.stream.write_all(&out);
        self.out = out;
        w.map_err(|e| self.io(e))
    }

    /// Sends `values` on input recipe `recipe` (no allocation once the buffer has grown).
    pub fn send_inputs(&mut self, recipe: &Recipe, values: &[Value]) -> Result<(), UrError> {
        self.out.clear();
        // The header first; its size is patched in once the values are packed.
        self.out
            .extend_from_slice(&[0, 0, agile_shared::rtde::DATA_PACKAGE, recipe.id]);
        let mut body = std::mem::take(&mut self.out);
        let packed = recipe.pack(values, &mut body);
        self.out = body;
        packed.map_err(|source| UrError::Protocol {
            endpoint: self.endpoint.clone(),
            source,
        })?;
        // A recipe of at most 48 + 48 registers packs far below 64 KiB.
        let size = self.out.len() as u16;
        self.out[..2].copy_from_slice(&size.to_be_bytes());
        let out = std::mem::take(&mut self.out);
        let w = self.stream.write_all(&out);
        self.out = out;
        w.map_err(|e| self.io(e))
    }

    /// The next package, waiting until `deadline`.
    pub fn recv(&mut self, deadline: Instant, what: &'static str) -> Result<Reply, UrError> {
        let since = Instant::now();
        let mut chunk = [0u8; 4096];
        loop {
            match split(&self.buf) {
                Ok(Some((kind, payload, used))) => {
                    let r = Reply::decode(kind, payload);
                    self.buf.drain(..used);
                    return r.map_err(|source| UrError::Protocol {
                        endpoint: self.endpoint.clone(),
                        source,
                    });
                }
                Ok(None) => {}
                Err(source) => {
                    return Err(UrError::Protocol {
                        endpoint: self.endpoint.clone(),
                        source,
                    })
                }
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(UrError::Timeout {
                    endpoint: self.endpoint.clone(),
                    what,
                    waited_ms: since.elapsed().as_millis() as u64,
                });
            }
            self.stream
                .set_read_timeout(Some(left.max(Duration::from_micros(100))))
                .map_err(|e| self.io(e))?;
            match self.stream.read(&mut chunk) {
                Ok(0) => {
                    return Err(UrError::Closed {
                        endpoint: self.endpoint.clone(),
                        partial: self.buf.len(),
                    })
                }
                Ok(n) => self.buf.extend_from_slice(&chunk[..n]),
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
                Err(e) => return Err(self.io(e)),
            }
        }
    }

    /// The next package that is not a text message (text is logged and kept as `last_text`).
    pub fn recv_reply(&mut self, deadline: Instant, what: &'static str) -> Result<Reply, UrError> {
        loop {
            match self.recv(deadline, what)? {
                Reply::Text(t) => {
                    match t.level {
                        TextLevel::Info => tracing::info!("UR {}: {}", t.source, t.message),
                        _ => tracing::warn!("UR {}: {}", t.source, t.message),
                    }
                    self.last_text = Some(t.message);
                }
                r => return Ok(r),
            }
        }
    }

    fn unexpected(&self, expected: &'static str, got: &Reply) -> UrError {
        let got = match got {
            Reply::ProtocolVersion { .. } => 'V',
            Reply::ControllerVersion { .. } => 'v',
            Reply::SetupOutputs { .. } => 'O',
            Reply::SetupInputs { .. } => 'I',
            Reply::Start { .. } => 'S',
            Reply::Pause { .. } => 'P',
            Reply::Data { .. } => 'U',
            Reply::Text(_) => 'M',
        };
        UrError::Unexpected {
            endpoint: self.endpoint.clone(),
            expected,
            got,
        }
    }

    /// Negotiates protocol version 2 and reads the controller's version.
    pub fn handshake(&mut self, timeout: Duration) -> Result<ControllerVersion, UrError> {
        let deadline = Instant::now() + timeout;
        self.send(&Request::ProtocolVersion(PROTOCOL_VERSION))?;
        match self.recv_reply(deadline, "protocol version answer")? {
            Reply::ProtocolVersion { accepted: true } => {}
            Reply::ProtocolVersion { accepted: false } => {
                return Err(UrError::VersionRefused {
                    endpoint: self.endpoint.clone(),
                    version: PROTOCOL_VERSION,
                })
            }
            other => return Err(self.unexpected("protocol version", &other)),
        }
        self.send(&Request::ControllerVersion)?;
        match self.recv_reply(deadline, "controller version")? {
            Reply::ControllerVersion {
                major,
                minor,
                bugfix,
                build,
            } => Ok(ControllerVersion {
                major,
                minor,
                bugfix,
                build,
            }),
            other => Err(self.unexpected("controller version", &other)),
        }
    }

    fn names(names: &[&str]) -> Vec<String> {
        names.iter().map(|s| (*s).to_owned()).collect()
    }

    /// Sets up the output recipe `names` at `frequency_hz`.
    pub fn setup_outputs(
        &mut self,
        names: &[&str],
        frequency_hz: f64,
        timeout: Duration,
    ) -> Result<Recipe, UrError> {
        let names = Self::names(names);
        self.send(&Request::SetupOutputs {
            frequency_hz,
            names: names.clone(),
        })?;
        match self.recv_reply(Instant::now() + timeout, "output setup answer")? {
            Reply::SetupOutputs { recipe, types } => self.recipe(recipe, &names, &types),
            other => Err(self.unexpected("output setup", &other)),
        }
    }

    /// Sets up an input recipe of `names`.
    pub fn setup_inputs(&mut self, names: &[&str], timeout: Duration) -> Result<Recipe, UrError> {
        let names = Self::names(names);
        self.send(&Request::SetupInputs {
            names: names.clone(),
        })?;
        match self.recv_reply(Instant::now() + timeout, "input setup answer")? {
            Reply::SetupInputs { recipe, types } => self.recipe(recipe, &names, &types),
            other => Err(self.unexpected("input setup", &other)),
        }
    }

    fn recipe(&self, id: u8, names: &[String], types: &[String]) -> Result<Recipe, UrError> {
        Recipe::from_answer(id, names, types).map_err(|source| UrError::Protocol {
            endpoint: self.endpoint.clone(),
            source,
        })
    }

    /// Starts the stream.
    pub fn start(&mut self, timeout: Duration) -> Result<(), UrError> {
        self.send(&Request::Start)?;
        match self.recv_reply(Instant::now() + timeout, "start answer")? {
            Reply::Start { accepted: true } => Ok(()),
            Reply::Start { accepted: false } => Err(UrError::Refused {
                endpoint: self.endpoint.clone(),
                what: "start",
            }),
            other => Err(self.unexpected("start", &other)),
        }
    }

    /// Pauses the stream; data packages already on their way are skipped.
    pub fn pause(&mut self, timeout: Duration) -> Result<(), UrError> {
        self.send(&Request::Pause)?;
        let deadline = Instant::now() + timeout;
        loop {
            match self.recv_reply(deadline, "pause answer")? {
                Reply::Pause { accepted: true } => return Ok(()),
                Reply::Pause { accepted: false } => {
                    return Err(UrError::Refused {
                        endpoint: self.endpoint.clone(),
                        what: "pause",
                    })
                }
                Reply::Data { .. } => continue,
                other => return Err(self.unexpected("pause", &other)),
            }
        }
    }
}
