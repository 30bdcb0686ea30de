//! The Robotiq 2F-85 driver: activation, go-to requests and status polling over either of the
//! gripper's transports ([`SocketTransport`]: the URCap socket; [`ModbusTransport`]: Modbus
//! RTU on a serial line or the controller's tool bridge), with an I/O thread so the control
//! thread never waits on the bus.

mod modbus;
mod socket;

pub use modbus::{ModbusLink, ModbusTransport};
pub use socket::SocketTransport;

use super::{Device, DriverError, Gripper, GripperState, Lifecycle};
use crate::servo::timing::monotonic_ns;
use agile_shared::robotiq::{
    fault_name, force_byte, position_byte, speed_byte, width_mm, ObjectStatus, Var, STA_ACTIVATED,
};
use agile_shared::tool::{FORCE_N, SPEED_MM_S, STROKE_MM};
use crossbeam_queue::ArrayQueue;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How the driver reaches the gripper's registers.
pub trait Transport: Send + 'static {
    /// `host:port` or the serial device, for messages.
    fn endpoint(&self) -> String;
    /// Opens the connection.
    fn open(&mut self) -> Result<(), RobotiqError>;
    /// Reads `vars` into `out`, in order.
    fn get(&mut self, vars: &[Var], out: &mut [u8]) -> Result<(), RobotiqError>;
    /// Writes `pairs` in one request.
    fn set(&mut self, pairs: &[(Var, u8)]) -> Result<(), RobotiqError>;
}

impl Transport for Box<dyn Transport> {
    fn endpoint(&self) -> String {
        (**self).endpoint()
    }
    fn open(&mut self) -> Result<(), RobotiqError> {
        (**self).open()
    }
    fn get(&mut self, vars: &[Var], out: &mut [u8]) -> Result<(), RobotiqError> {
        (**self).get(vars, out)
    }
    fn set(&mut self, pairs: &[(Var, u8)]) -> Result<(), RobotiqError> {
        (**self).set(pairs)
    }
}

/// A gripper failure.
#[derive(Debug, thiserror::Error)]
pub enum RobotiqError {
    /// A request before `open`.
    #[error("the gripper transport is not open")]
    NotConnected,
    /// The connection failed.
    #[error("{endpoint}: {source}")]
    Io {
        /// Where.
        endpoint: String,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// No answer in time.
    #[error("{endpoint}: no answer within {waited_ms} ms")]
    Timeout {
        /// Where.
        endpoint: String,
        /// How long (ms).
        waited_ms: u64,
    },
    /// An answer that does not fit the request.
    #[error("{endpoint}: {request:?} answered {answer:?}")]
    BadAnswer {
        /// Where.
        endpoint: String,
        /// The request.
        request: String,
        /// The answer.
        answer: String,
    },
    /// The gripper cannot be read in its current state (the URCap answers `?` during an
    /// emergency stop).
    #[error("gripper {var} cannot be read now (emergency stop active?)")]
    NotReadable {
        /// The variable.
        var: &'static str,
    },
    /// Activation did not complete.
    #[error("the gripper did not activate within {waited_ms} ms (gSTA = {sta}{})", fault_name(*.flt).map(|f| format!(", fault 0x{:02X}: {f}", .flt)).unwrap_or_default())]
    NeverActivated {
        /// How long (ms).
        waited_ms: u64,
        /// gSTA at the end.
        sta: u8,
        /// gFLT at the end.
        flt: u8,
    },
    /// The gripper reports a fault.
    #[error("gripper fault 0x{code:02X}: {}", fault_name(*.code).unwrap_or("unknown"))]
    Fault {
        /// gFLT.
        code: u8,
    },
    /// A command outside the gripper's range.
    #[error("gripper {what} = {value} outside {lo}..={hi}")]
    OutOfRange {
        /// What.
        what: &'static str,
        /// Value.
        value: f64,
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// The status stream went quiet.
    #[error("no gripper status for {waited_ms} ms")]
    Stale {
        /// How long (ms).
        waited_ms: u64,
    },
}

/// Timing of the driver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotiqSettings {
    /// Status polling period (s).
    pub poll_period_s: f64,
    /// Time allowed for activation (s).
    pub activation_timeout_s: f64,
    /// Status older than this is an error (s).
    pub stale_after_s: f64,
}

impl Default for RobotiqSettings {
    fn default() -> Self {
        Self {
            poll_period_s: 0.02,
            activation_timeout_s: 5.0,
            stale_after_s: 0.2,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Status {
    pos: u8,
    obj: u8,
    flt: u8,
    at_ns: u64,
}

#[derive(Debug, Clone, Copy)]
struct Request {
    pos: u8,
    spe: u8,
    force: u8,
}

struct IoShared {
    status: ArrayQueue<Status>,
    commands: ArrayQueue<Request>,
    errors: ArrayQueue<String>,
    stop: AtomicBool,
}

/// A 2F-85 over transport `T`.
pub struct Robotiq<T: Transport> {
    transport: Option<T>,
    settings: RobotiqSettings,
    shared: Arc<IoShared>,
    io: Option<JoinHandle<()>>,
    last: Option<Status>,
}

const STATUS_VARS: [Var; 3] = [Var::Pos, Var::Obj, Var::Flt];

impl<T: Transport> Robotiq<T> {
    /// A driver on `transport` (nothing is opened until `connect`).
    pub fn new(transport: T, settings: RobotiqSettings) -> Self {
        Self {
            transport: Some(transport),
            settings,
            shared: Arc::new(IoShared {
                status: ArrayQueue::new(8),
                commands: ArrayQueue::new(1),
                errors: ArrayQueue::new(4),
                stop: AtomicBool::new(false),
            }),
            io: None,
            last: None,
        }
    }

    fn err(e: RobotiqError) -> DriverError {
        DriverError::fault(Device::Gripper, e)
    }

    fn transport(&mut self) -> Result<&mut T, DriverError> {
        self.transport.as_mut().ok_or(DriverError::NotStarted {
            device: Device::Gripper,
        })
    }
}

/// The manual's activation: clear rACT, wait for gSTA 0, set rACT, wait for gSTA 3.
fn activate(t: &mut impl Transport, timeout: Duration) -> Result<(), RobotiqError> {
    let mut v = [0u8; 2];
    t.get(&[Var::Sta, Var::Flt], &mut v)?;
    if v[0] == STA_ACTIVATED && v[1] == 0 {
        return Ok(());
    }
    let t0 = Instant::now();
    let wait = |t: &mut dyn FnMut() -> Result<bool, RobotiqError>| -> Result<bool, RobotiqError> {
        while t0.elapsed() < timeout {
            if t()? {
                return Ok(true);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        Ok(false)
    };
    t.set(&[(Var::Act, 0)])?;
    let mut sta = [0u8; 2];
    let reset = wait(&mut || {
        t.get(&[Var::Sta, Var::Flt], &mut sta)?;
        Ok(sta[0] == 0)
    })?;
    if reset {
        t.set(&[(Var::Act, 1)])?;
        if wait(&mut || {
            t.get(&[Var::Sta, Var::Flt], &mut sta)?;
            Ok(sta[0] == STA_ACTIVATED)
        })? {
            return Ok(());
        }
    }
    Err(RobotiqError::NeverActivated {
        waited_ms: t0.elapsed().as_millis() as u64,
        sta: sta[0],
        flt: sta[1],
    })
}

fn poll(t: &mut impl Transport) -> Result<Status, RobotiqError> {
    let mut v = [0u8; 3];
    t.get(&STATUS_VARS, &mut v)?;
    Ok(Status {
        pos: v[0],
        obj: v[1],
        flt: v[2],
        at_ns: monotonic_ns(),
    })
}

impl<T: Transport> Lifecycle for Robotiq<T> {
    fn connect(&mut self) -> Result<(), DriverError> {
        self.transport()?.open().map_err(Self::err)
    }

    fn start(&mut self) -> Result<(), DriverError> {
        let timeout = Duration::from_secs_f64(self.settings.activation_timeout_s);
        let t = self.transport()?;
        activate(t, timeout).map_err(Self::err)?;
        let first = poll(t).map_err(Self::err)?;
        let mut t = self.transport.take().ok_or(DriverError::NotStarted {
            device: Device::Gripper,
        })?;
        self.last = Some(first);
        let shared = Arc::clone(&self.shared);
        let period = Duration::from_secs_f64(self.settings.poll_period_s);
        self.io = Some(std::thread::spawn(move || {
            let mut next = Instant::now();
            while !shared.stop.load(Ordering::Acquire) {
                next += period;
                if let Some(r) = shared.commands.pop() {
                    let set = [
                        (Var::Pos, r.pos),
                        (Var::Spe, r.spe),
                        (Var::For, r.force),
                        (Var::Gto, 1),
                    ];
                    if let Err(e) = t.set(&set) {
                        shared.errors.force_push(e.to_string());
                    }
                }
                match poll(&mut t) {
                    Ok(s) => {
                        shared.status.force_push(s);
                    }
                    Err(e) => {
                        shared.errors.force_push(e.to_string());
                        // A broken link: try to re-open before the next poll.
                        if matches!(e, RobotiqError::Io { .. }) {
                            let _ = t.open();
                        }
                    }
                }
                std::thread::sleep(next.saturating_duration_since(Instant::now()));
            }
        }));
        Ok(())
    }

    fn stop(&mut self) -> Result<(), DriverError> {
        self.shared.stop.store(true, Ordering::Release);
        if let Some(t) = self.io.take() {
            let _ = t.join();
        }
        Ok(())
    }
}

impl<T: Transport> Gripper for Robotiq<T> {
    fn command(&mut self, width: f64, speed: f64, force: f64) -> Result<(), DriverError> {
        let check = |what, value: f64, (lo, hi): (f64, f64)| {
            if value.is_finite() && (lo..=hi).contains(&value) {
                Ok(())
            } else {
                Err(Self::err(RobotiqError::OutOfRange {
                    what,
                    value,
                    lo,
                    hi,
                }))
            }
        };
        check("width_mm", width, (0.0, STROKE_MM))?;
        check("speed_mm_s", speed, SPEED_MM_S)?;
        check("force_n", force, FORCE_N)?;
        if self.io.is_none() {
            return Err(DriverError::NotStarted {
                device: Device::Gripper,
            });
        }
        self.shared.commands.force_push(Request {
            pos: position_byte(width),
            spe: speed_byte(speed),
            force: force_byte(force),
        });
        Ok(())
    }

    fn read(&mut self) -> Result<GripperState, DriverError> {
        while let Some(s) = self.shared.status.pop() {
            self.last = Some(s);
        }
        let last = self.last.ok_or(DriverError::NotStarted {
            device: Device::Gripper,
        })?;
        let age_ns = monotonic_ns().saturating_sub(last.at_ns);
        if age_ns as f64 > self.settings.stale_after_s * 1e9 {
            if let Some(e) = self.shared.errors.pop() {
                tracing::warn!("gripper: {e}");
            }
            return Err(Self::err(RobotiqError::Stale {
                waited_ms: age_ns / 1_000_000,
            }));
        }
        if last.flt != 0 {
            return Err(Self::err(RobotiqError::Fault { code: last.flt }));
        }
        Ok(GripperState {
            width_mm: width_mm(last.pos),
            object: ObjectStatus::from_code(last.obj).object(),
        })
    }
}

impl<T: Transport> Drop for Robotiq<T> {
    fn drop(&mut self) {
        let _ = Lifecycle::stop(self);
    }
}
