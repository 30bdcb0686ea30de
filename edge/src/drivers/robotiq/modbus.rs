//! The 2F-85 over Modbus RTU (slave 9): function 04 reads the status registers, function 16
//! writes the request registers. The bytes travel over a serial line (an RS-485 adapter at
//! 115200 8N1) or over TCP to the UR controller's tool-communication bridge.

use super::{RobotiqError, Transport};
use agile_shared::modbus_rtu::{self, READ_INPUT_REGISTERS, WRITE_MULTIPLE_REGISTERS};
use agile_shared::robotiq::{
    Request, Status, Var, MODBUS_REQUEST_REGISTER, MODBUS_SLAVE, MODBUS_STATUS_REGISTER,
};
use std::io::{Read, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// Where the RTU bytes go.
#[derive(Debug, Clone, PartialEq)]
pub enum ModbusLink {
    /// The controller's tool bridge (or any RTU-over-TCP gateway).
    Tcp {
        /// Host.
        host: String,
        /// Port (54321 for UR's RS-485 URCap daemon).
        port: u16,
    },
    /// A serial device.
    Serial {
        /// The device (`/dev/ttyUSB0`).
        path: PathBuf,
        /// Baud rate (the 2F-85's default: 115200).
        baud: u32,
    },
}

trait Stream: Read + Write + Send {}
impl<T: Read + Write + Send> Stream for T {}

/// The Modbus RTU transport.
pub struct ModbusTransport {
    link: ModbusLink,
    timeout: Duration,
    stream: Option<Box<dyn Stream>>,
    /// The request registers as last written: the driver is their only writer, so a `SET` of
    /// some variables keeps the others.
    request: Request,
}

impl ModbusTransport {
    /// A transport on `link`, each answer awaited at most `timeout`.
    pub fn new(link: ModbusLink, timeout: Duration) -> Self {
        Self {
            link,
            timeout,
            stream: None,
            request: Request::default(),
        }
    }

    fn io(&self, source: std::io::Error) -> RobotiqError {
        RobotiqError::Io {
            endpoint: self.endpoint(),
            source,
        }
    }

    fn protocol(&self, e: modbus_rtu::ModbusError) -> RobotiqError {
        RobotiqError::BadAnswer {
            endpoint: self.endpoint(),
            request: "Modbus RTU".into(),
            answer: e.to_string(),
        }
    }

    /// Sends `frame` and reads the answer to `function` (`count` registers for a read).
    fn exchange(
        &mut self,
        frame: &[u8],
        function: u8,
        count: u16,
    ) -> Result<Vec<u8>, RobotiqError> {
        let timeout = self.timeout;
        let endpoint = self.endpoint();
        let s = self.stream.as_mut().ok_or(RobotiqError::NotConnected)?;
        s.write_all(frame).map_err(|source| RobotiqError::Io {
            endpoint: endpoint.clone(),
            source,
        })?;
        let deadline = Instant::now() + timeout;
        let mut answer = Vec::with_capacity(64);
        let mut want = 2;
        let mut chunk = [0u8; 64];
        while answer.len() < want {
            if Instant::now() >= deadline {
                return Err(RobotiqError::Timeout {
                    endpoint,
                    waited_ms: timeout.as_millis() as u64,
                });
            }
            let n = match s.read(&mut chunk[..want - answer.len()]) {
                Ok(0) if answer.is_empty() => 0,
                Ok(0) => {
                    return Err(RobotiqError::Io {
                        endpoint,
                        source: std::io::ErrorKind::UnexpectedEof.into(),
                    })
                }
                Ok(n) => n,
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    0
                }
                Err(source) => return Err(RobotiqError::Io { endpoint, source }),
            };
            answer.extend_from_slice(&chunk[..n]);
            if answer.len() >= 2 && want == 2 {
                want = modbus_rtu::answer_len(function, count, answer[1]);
            }
        }
        Ok(answer)
    }

    fn read_status(&mut self) -> Result<Status, RobotiqError> {
        let req = modbus_rtu::read_input_registers(MODBUS_SLAVE, MODBUS_STATUS_REGISTER, 3)
            .map_err(|e| self.protocol(e))?;
        let a = self.exchange(&req, READ_INPUT_REGISTERS, 3)?;
        let r = modbus_rtu::parse_read_answer(MODBUS_SLAVE, 3, &a).map_err(|e| self.protocol(e))?;
        Ok(Status::from_registers([r[0], r[1], r[2]]))
    }
}

impl Transport for ModbusTransport {
    fn endpoint(&self) -> String {
        match &self.link {
            ModbusLink::Tcp { host, port } => format!("modbus rtu over tcp {host}:{port}"),
            ModbusLink::Serial { path, baud } => format!("modbus rtu {} @ {baud}", path.display()),
        }
    }

    fn open(&mut self) -> Result<(), RobotiqError> {
        let stream: Box<dyn Stream> = match &self.link {
            ModbusLink::Tcp { host, port } => {
                let addr = (host.as_str(), *port)
                    .to_socket_addrs()
                    .map_err(|e| self.io(e))?
                    .next()
                    .ok_or_else(|| self.io(std::io::ErrorKind::NotFound.into()))?;
                let s = TcpStream::connect_timeout(&addr, self.timeout).map_err(|e| self.io(e))?;
                s.set_read_timeout(Some(self.timeout))
                    .and_then(|()| s.set_nodelay(true))
                    .map_err(|e| self.io(e))?;
                Box::new(s)
            }
            ModbusLink::Serial { path, baud } => {
                Box::new(serial::open(path, *baud).map_err(|e| self.io(e))?)
            }
        };
        self.stream = Some(stream);
        Ok(())
    }

    fn get(&mut self, vars: &[Var], out: &mut [u8]) -> Result<(), RobotiqError> {
        let st = self.read_status()?;
        let r = self.request;
        for (v, slot) in vars.iter().zip(out.iter_mut()) {
            *slot = match v {
                Var::Act => u8::from(st.act),
                Var::Gto => u8::from(st.gto),
                Var::Sta => st.sta,
                Var::Obj => st.obj,
                Var::Flt => st.flt,
                Var::Pre => st.gpr,
                Var::Pos => st.po,
                Var::Atr => u8::from(r.atr),
                Var::Ard => u8::from(r.ard),
                Var::Spe => r.sp,
                Var::For => r.fr,
            };
        }
        Ok(())
    }

    fn set(&mut self, pairs: &[(Var, u8)]) -> Result<(), RobotiqError> {
        let mut r = self.request;
        for &(v, x) in pairs {
            match v {
                Var::Act => r.act = x != 0,
                Var::Gto => r.gto = x != 0,
                Var::Atr => r.atr = x != 0,
                Var::Ard => r.ard = x != 0,
                Var::Pos => r.pr = x,
                Var::Spe => r.sp = x,
                Var::For => r.fr = x,
                Var::Sta | Var::Pre | Var::Obj | Var::Flt => {
                    return Err(RobotiqError::BadAnswer {
                        endpoint: self.endpoint(),
                        request: format!("SET {}", v.name()),
                        answer: "a status register cannot be written".into(),
                    })
                }
            }
        }
        let regs = r.to_registers();
        let req =
            modbus_rtu::write_multiple_registers(MODBUS_SLAVE, MODBUS_REQUEST_REGISTER, &regs)
                .map_err(|e| self.protocol(e))?;
        let a = self.exchange(&req, WRITE_MULTIPLE_REGISTERS, 3)?;
        modbus_rtu::parse_write_answer(MODBUS_SLAVE, MODBUS_REQUEST_REGISTER, 3, &a)
            .map_err(|e| self.protocol(e))?;
        self.request = r;
        Ok(())
    }
}

/// A serial device in raw 8N1 mode.
mod serial {
    use std::fs::{File, OpenOptions};
    use std::os::unix::fs::OpenOptionsExt;
    use std::os::unix::io::AsRawFd;
    use std::path::Path;

    /// Opens `path` raw at `baud`, 8 data bits, no parity, one stop bit, reads returning after
    /// 0.1 s of silence.
    pub fn open(path: &Path, baud: u32) -> std::io::Result<File> {
        let speed = match baud {
            9600 => libc::B9600,
            19200 => libc::B19200,
            38400 => libc::B38400,
            57600 => libc::B57600,
            115_200 => libc::B115200,
            _ => {
                return Err(std::io::Error::new(
                    std::io::ErrorKind::InvalidInput,
                    format!("baud {baud} is not one of 9600, 19200, 38400, 57600, 115200"),
                ))
            }
        };
        let f = OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(libc::O_NOCTTY)
            .open(path)?;
        let fd = f.as_raw_fd();
        // SAFETY: `fd` is open for the life of `f`; termios is plain data filled by tcgetattr.
        unsafe {
            let mut t: libc::termios = std::mem::zeroed();
            if libc::tcgetattr(fd, &mut t) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            libc::cfmakeraw(&mut t);
            t.c_cflag |= libc::CLOCAL | libc::CREAD;
            t.c_cflag &= !(libc::PARENB | libc::CSTOPB | libc::CRTSCTS);
            t.c_cc[libc::VMIN] = 0;
            t.c_cc[libc::VTIME] = 1;
            if libc::cfsetispeed(&mut t, speed) != 0
                || libc::cfsetospeed(&mut t, speed) != 0
                || libc::tcsetattr(fd, libc::TCSANOW, &t) != 0
            {
                return Err(std::io::Error::last_os_error());
            }
        }
        Ok(f)
    }
}
