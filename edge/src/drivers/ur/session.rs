//! One RTDE session with the controller: the recipes the driver uses, the commands it sends
//! on them, the control program's upload and start, and the orderly end.

use super::arm::Sample;
use super::program;
use super::rtde_client::{ControllerVersion, RtdeClient};
use super::{UrError, UrSettings};
use crate::drivers::ServoSettings;
use crate::servo::timing::monotonic_ns;
use agile_shared::kinematics::Joints;
use agile_shared::rtde::registers::{CMD_IDLE, CMD_SERVOJ, CMD_STOPJ, CMD_STOP_SCRIPT, READY};
use agile_shared::rtde::{Recipe, Reply, RuntimeState, Value};
use std::io::Write;
use std::net::TcpStream;
use std::time::{Duration, Instant};

/// The state recipe.
pub(super) const OUTPUTS: [&str; 8] = [
    "timestamp",
    "actual_q",
    "actual_qd",
    "actual_TCP_force",
    "robot_mode",
    "safety_mode",
    "runtime_state",
    "output_int_register_0",
];
const SERVO_INPUTS: [&str; 10] = [
    "input_int_register_0",
    "input_double_register_0",
    "input_double_register_1",
    "input_double_register_2",
    "input_double_register_3",
    "input_double_register_4",
    "input_double_register_5",
    "input_double_register_8",
    "input_double_register_9",
    "input_double_register_10",
];
const STOP_INPUTS: [&str; 2] = ["input_int_register_0", "input_double_register_0"];
const IDLE_INPUTS: [&str; 1] = ["input_int_register_0"];

#[derive(Debug, Clone, Copy)]
pub(super) enum Command {
    Servo { q: Joints, s: ServoSettings },
    Stop,
}

/// One RTDE session with its recipes.
pub(super) struct Link {
    pub(super) client: RtdeClient,
    outputs: Recipe,
    servo: Recipe,
    stop: Recipe,
    idle: Recipe,
    pub(super) version: ControllerVersion,
}

impl Link {
    pub(super) fn open(s: &UrSettings) -> Result<Link, UrError> {
        let timeout = Duration::from_secs_f64(s.timeout_s);
        let mut client = RtdeClient::connect(&s.host, s.rtde_port, timeout)?;
        let version = client.handshake(timeout)?;
        let rate = version.rate_hz()?;
        let outputs = client.setup_outputs(&OUTPUTS, rate, timeout)?;
        let servo = client.setup_inputs(&SERVO_INPUTS, timeout)?;
        let stop = client.setup_inputs(&STOP_INPUTS, timeout)?;
        let idle = client.setup_inputs(&IDLE_INPUTS, timeout)?;
        Ok(Link {
            client,
            outputs,
            servo,
            stop,
            idle,
            version,
        })
    }

    pub(super) fn send(&mut self, c: Option<Command>, s: &UrSettings) -> Result<(), UrError> {
        match c {
            None => self
                .client
                .send_inputs(&self.idle, &[Value::Int32(CMD_IDLE)]),
            Some(Command::Servo { q, s: p }) => {
                let v = [
                    Value::Int32(CMD_SERVOJ),
                    Value::Double(q[0]),
                    Value::Double(q[1]),
                    Value::Double(q[2]),
                    Value::Double(q[3]),
                    Value::Double(q[4]),
                    Value::Double(q[5]),
                    Value::Double(p.t_s),
                    Value::Double(p.lookahead_s),
                    Value::Double(p.gain),
                ];
                self.client.send_inputs(&self.servo, &v)
            }
            Some(Command::Stop) => self.client.send_inputs(
                &self.stop,
                &[
                    Value::Int32(CMD_STOPJ),
                    Value::Double(s.stop_deceleration_rad_s2),
                ],
            ),
        }
    }

    /// The next state sample before `deadline`.
    pub(super) fn sample(
        &mut self,
        deadline: Instant,
        values: &mut Vec<Value>,
    ) -> Result<Sample, UrError> {
        loop {
            if let Reply::Data { recipe, payload } = self.client.recv_reply(deadline, "state")? {
                if recipe != self.outputs.id {
                    continue;
                }
                self.outputs
                    .unpack_into(&payload, values)
                    .map_err(|source| UrError::Protocol {
                        endpoint: self.client.endpoint().to_owned(),
                        source,
                    })?;
                // The recipe's types were checked at set-up, so every value has its type.
                if let Some(s) = Sample::from_values(values, monotonic_ns()) {
                    return Ok(s);
                }
            }
        }
    }

    /// Sends the control program and starts the stream; returns once the program is ready.
    pub(super) fn launch(&mut self, s: &UrSettings) -> Result<Sample, UrError> {
        send_program(s)?;
        self.client.start(Duration::from_secs_f64(s.timeout_s))?;
        self.await_ready(s)
    }

    /// Waits for the program to run and say ready, keeping its watchdog fed meanwhile.
    fn await_ready(&mut self, s: &UrSettings) -> Result<Sample, UrError> {
        let deadline = Instant::now() + Duration::from_secs_f64(s.timeout_s);
        let mut values = Vec::with_capacity(OUTPUTS.len());
        let mut last = None;
        while Instant::now() < deadline {
            let sample = self.sample(deadline, &mut values)?;
            let unsafe_now = sample
                .problem(None)
                .filter(|p| !matches!(p, UrError::ProgramStopped { .. }));
            if let Some(p) = unsafe_now {
                return Err(p);
            }
            if sample.runtime_state == RuntimeState::Playing.code() && sample.ready == READY {
                return Ok(sample);
            }
            self.send(None, s)?;
            last = Some(sample);
        }
        Err(last
            .and_then(|l| l.problem(self.client.last_text.as_deref()))
            .unwrap_or(UrError::Timeout {
                endpoint: self.client.endpoint().to_owned(),
                what: "control program ready",
                waited_ms: (s.timeout_s * 1e3) as u64,
            }))
    }

    /// Stops the arm, ends the program and pauses the stream (best effort: the link may be
    /// the reason for stopping).
    pub(super) fn close(mut self, s: &UrSettings) {
        let _ = self.send(Some(Command::Stop), s);
        let _ = self
            .client
            .send_inputs(&self.idle, &[Value::Int32(CMD_STOP_SCRIPT)]);
        let _ = self.client.pause(Duration::from_millis(500));
    }
}

pub(super) fn send_program(s: &UrSettings) -> Result<(), UrError> {
    let endpoint = format!("{}:{}", s.host, s.script_port);
    let timeout = Duration::from_secs_f64(s.timeout_s);
    let addr = std::net::ToSocketAddrs::to_socket_addrs(&(s.host.as_str(), s.script_port))
        .map_err(|source| UrError::Connect {
            endpoint: endpoint.clone(),
            source,
        })?
        .next()
        .ok_or_else(|| UrError::Connect {
            endpoint: endpoint.clone(),
            source: std::io::ErrorKind::NotFound.into(),
        })?;
    let mut stream =
        TcpStream::connect_timeout(&addr, timeout).map_err(|source| UrError::Connect {
            endpoint: endpoint.clone(),
            source,
        })?;
    let text = program::control_program(s.control_period_s, s.watchdog_periods);
    stream
        .write_all(text.as_bytes())
        .and_then(|()| stream.shutdown(std::net::Shutdown::Write))
        .map_err(|source| UrError::Io { endpoint, source })
}
