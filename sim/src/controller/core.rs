//! The controller's state and its 500 Hz tick: registers, robot / safety / runtime modes, the
//! running program's register interpreter, the RTDE watchdog, and the arm of the world.
//!
//! The interpreter is the command loop of the widely used open-source ur_rtde control script,
//! implemented natively: the simulator cannot run URScript, so a program sent to the script
//! port is parsed only for what the controller itself acts on (its name and an
//! `rtde_set_watchdog` call) and then behaves as that script does on the registers:
//! `input_int_register_0` is the command (0 idle, 11 servoJ, 16 servoStop, 34 stopJ,
//! 35 set watchdog, 255 stop), `input_double_register_0..5` the joint target, 8 / 9 / 10 servoJ's `t`,
//! `lookahead_time` and `gain`, and `output_int_register_0` the answer (1 ready, 2 done).

use super::program::Program;
use super::robotiq::GripperRegisters;
use crate::arm::{ServoParams, TICK_S};
use crate::world::World;
use agile_shared::robotiq::Var;
use agile_shared::rtde::registers::{
    CMD_IDLE, CMD_SERVOJ, CMD_SERVO_STOP, CMD_SET_WATCHDOG, CMD_STOPJ, CMD_STOP_SCRIPT, DONE,
    READY, SERVO_GAIN, SERVO_LOOKAHEAD, SERVO_T,
};
use agile_shared::rtde::{RobotMode, RuntimeState, SafetyMode, TextLevel, TextMessage};

/// Number of integer and of double registers on each side.
pub const REGISTERS: usize = 48;

/// What the controller is, as it reports itself.
#[derive(Debug, Clone, PartialEq)]
pub struct Identity {
    /// Software version (major, minor, bugfix, build): 5.x is an e-Series, 3.x a CB3.
    pub version: [u32; 4],
    /// Serial number the dashboard server reports.
    pub serial: String,
    /// Controller rate (Hz): 500 on an e-Series, 125 on a CB3.
    pub rate_hz: f64,
    /// Seconds a protective stop must last before the dashboard may unlock it (UR: 5 s).
    pub unlock_delay_s: f64,
}

impl Default for Identity {
    fn default() -> Self {
        Self {
            version: [5, 11, 1, 108_318],
            serial: "20205500001".into(),
            rate_hz: 500.0,
            unlock_delay_s: 5.0,
        }
    }
}

/// The general-purpose registers.
#[derive(Debug, Clone, PartialEq)]
pub struct Registers {
    /// `input_int_register_N`.
    pub in_int: [i32; REGISTERS],
    /// `input_double_register_N`.
    pub in_double: [f64; REGISTERS],
    /// Input bit registers 0..=127 (bit N of the pair).
    pub in_bits: [u64; 2],
    /// `output_int_register_N`.
    pub out_int: [i32; REGISTERS],
    /// `output_double_register_N`.
    pub out_double: [f64; REGISTERS],
    /// Output bit registers 0..=127.
    pub out_bits: [u64; 2],
}

impl Default for Registers {
    fn default() -> Self {
        Self {
            in_int: [0; REGISTERS],
            in_double: [0.0; REGISTERS],
            in_bits: [0; 2],
            out_int: [0; REGISTERS],
            out_double: [0.0; REGISTERS],
            out_bits: [0; 2],
        }
    }
}

/// The RTDE watchdog a program set (`rtde_set_watchdog`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Watchdog {
    /// The input integer register watched.
    pub register: usize,
    /// Minimum update frequency (Hz).
    pub min_hz: f64,
    /// Whether a missed update stops the program (`"stop"`) or is only reported (`"ignore"`).
    pub stops: bool,
}

/// The simulated controller.
#[derive(Debug)]
pub struct Core {
    /// The cell whose arm this controller drives.
    pub world: World,
    /// What the controller reports itself as.
    pub identity: Identity,
    /// Controller time since start (s): RTDE's `timestamp`.
    pub time_s: f64,
    /// Registers.
    pub regs: Registers,
    /// Controller time each input integer register was last written (s).
    pub in_int_stamp_s: [f64; REGISTERS],
    /// `robot_mode`.
    pub robot_mode: RobotMode,
    /// `safety_mode`.
    pub safety: SafetyMode,
    /// Controller time the safety mode last changed (s).
    pub safety_since_s: f64,
    /// The loaded program.
    pub program: Option<Program>,
    /// `runtime_state`.
    pub runtime: RuntimeState,
    /// The program's watchdog, while it runs.
    pub watchdog: Option<Watchdog>,
    /// Text messages for RTDE clients; clients keep their own cursor into it.
    pub texts: Vec<TextMessage>,
    /// Text messages dropped from the front of `texts` so far (cursors are absolute).
    pub texts_dropped: usize,
    /// TCP pose `[x, y, z, rx, ry, rz]` (m, rotation vector), after the last tick.
    pub tcp_pose: [f64; 6],
    /// TCP speed (m/s, rad/s), by difference over the last tick.
    pub tcp_speed: [f64; 6],
    /// The 2F-85's registers.
    pub gripper: GripperRegisters,
    servo: Option<Servo>,
    last_cmd: i32,
}

#[derive(Debug, Clone, Copy)]
struct Servo {
    target: [f64; 6],
    params: ServoParams,
    next_s: f64,
}

impl Core {
    /// A controller powered on, brakes released, no program loaded, around `world`.
    pub fn new(world: World, identity: Identity) -> Self {
        let tcp_pose = pose6(&world);
        Self {
            world,
            identity,
            time_s: 0.0,
            regs: Registers::default(),
            in_int_stamp_s: [0.0; REGISTERS],
            robot_mode: RobotMode::Running,
            safety: SafetyMode::Normal,
            safety_since_s: 0.0,
            program: None,
            runtime: RuntimeState::Stopped,
            watchdog: None,
            texts: Vec::new(),
            texts_dropped: 0,
            tcp_pose,
            tcp_speed: [0.0; 6],
            gripper: GripperRegisters::default(),
            servo: None,
            last_cmd: CMD_IDLE,
        }
    }

    /// Queues a text message for the RTDE clients.
    pub fn say(&mut self, level: TextLevel, message: impl Into<String>) {
        let message = message.into();
        match level {
            TextLevel::Info => tracing::info!("controller: {message}"),
            _ => tracing::warn!("controller: {message}"),
        }
        // Bounded: a controller left running for days keeps the last thousand.
        if self.texts.len() >= 1024 {
            self.texts.drain(..512);
            self.texts_dropped += 512;
        }
        self.texts.push(TextMessage {
            message,
            source: "Controller".into(),
            level,
        });
    }

    /// Absolute index the next text message will have (clients start reading here).
    pub fn text_cursor(&self) -> usize {
        self.texts_dropped + self.texts.len()
    }

    /// The messages from absolute index `from` on (those still kept).
    pub fn texts_from(&self, from: usize) -> &[TextMessage] {
        let at = from
            .saturating_sub(self.texts_dropped)
            .min(self.texts.len());
        &self.texts[at..]
    }

    /// Whether the arm may be commanded now.
    pub fn can_move(&self) -> bool {
        self.robot_mode == RobotMode::Running && self.safety.allows_motion()
    }

    /// Loads `program` and runs it, replacing a running one (as a controller does with a
    /// primary program on its script port). Refused, with a text message, while the arm
    /// cannot move.
    pub fn run_program(&mut self, program: Program) {
        if self.runtime == RuntimeState::Playing {
            self.end_program("replaced by a new program");
        }
        let name = program.name.clone();
        let watchdog = program.watchdog;
        self.program = Some(program);
        if !self.can_move() {
            self.say(
                TextLevel::Error,
                format!(
                    "program {name} not started: robot mode {}, safety mode {}",
                    self.robot_mode.name(),
                    self.safety.name()
                ),
            );
            return;
        }
        self.start_loaded(watchdog);
    }

    /// `play` on the dashboard: runs the loaded program again. Returns false when there is none
    /// or the arm cannot move.
    pub fn play(&mut self) -> bool {
        if self.runtime == RuntimeState::Playing {
            return true;
        }
        match &self.program {
            Some(p) if self.can_move() => {
                let w = p.watchdog;
                self.start_loaded(w);
                true
            }
            _ => false,
        }
    }

    fn start_loaded(&mut self, watchdog: Option<Watchdog>) {
        self.runtime = RuntimeState::Playing;
        self.watchdog = watchdog;
        // The watchdog counts from the start, not from the last write of an earlier program.
        self.in_int_stamp_s = [self.time_s; REGISTERS];
        self.servo = None;
        self.last_cmd = CMD_IDLE;
        self.regs.out_int[0] = READY;
        let name = self
            .program
            .as_ref()
            .map_or("?", |p| p.name.as_str())
            .to_owned();
        self.say(TextLevel::Info, format!("program {name} started"));
    }

    /// Stops the running program: the arm decelerates to rest (stopj at the hardware limit).
    pub fn end_program(&mut self, why: &str) {
        if self.runtime != RuntimeState::Playing {
            return;
        }
        self.runtime = RuntimeState::Stopped;
        self.servo = None;
        self.watchdog = None;
        self.regs.out_int[0] = 0;
        self.world.stop_j();
        self.say(TextLevel::Warning, format!("program stopped: {why}"));
    }

    /// Enters `mode`, stopping the program unless the mode allows motion.
    pub fn set_safety(&mut self, mode: SafetyMode, why: &str) {
        if self.safety != mode {
            self.safety = mode;
            self.safety_since_s = self.time_s;
        }
        if !mode.allows_motion() {
            self.world.stop_j();
            self.end_program(&format!("{} ({why})", mode.name()));
        }
    }

    /// Reads a gripper register.
    pub fn gripper_get(&self, v: Var) -> u8 {
        self.gripper.get(v, &self.world)
    }

    /// The gripper's status registers.
    pub fn gripper_status(&self) -> agile_shared::robotiq::Status {
        let g = |v| self.gripper_get(v);
        agile_shared::robotiq::Status {
            act: g(Var::Act) != 0,
            gto: g(Var::Gto) != 0,
            sta: g(Var::Sta),
            obj: g(Var::Obj),
            flt: g(Var::Flt),
            gpr: g(Var::Pre),
            po: g(Var::Pos),
            // Finger current: not modelled.
            cu: 0,
        }
    }

    /// The gripper's request registers as last written.
    pub fn gripper_request(&self) -> agile_shared::robotiq::Request {
        let r = &self.gripper;
        agile_shared::robotiq::Request {
            act: r.act != 0,
            gto: r.gto != 0,
            atr: r.atr != 0,
            ard: r.ard != 0,
            pr: r.pr,
            sp: r.sp,
            fr: r.fr,
        }
    }

    /// Writes gripper registers together (one `SET` line or Modbus write), then acts on them.
    /// False, writing nothing, when one of them is read-only.
    pub fn gripper_set(&mut self, pairs: &[(Var, u8)]) -> bool {
        let before = self.gripper.clone();
        for &(v, x) in pairs {
            if !self.gripper.set(v, x) {
                self.gripper = before;
                return false;
            }
        }
        self.gripper.apply(&mut self.world);
        true
    }

    /// Advances one controller tick (2 ms).
    pub fn tick(&mut self) {
        if self.runtime == RuntimeState::Playing {
            self.check_watchdog();
        }
        if self.runtime == RuntimeState::Playing {
            self.interpret();
        }
        self.gripper.tick(TICK_S, &mut self.world);
        self.world.step(TICK_S);
        self.time_s += TICK_S;
        let pose = pose6(&self.world);
        for i in 0..6 {
            self.tcp_speed[i] = (pose[i] - self.tcp_pose[i]) / TICK_S;
        }
        self.tcp_pose = pose;
        if let Some(f) = self.world.arm_fault() {
            if self.safety != SafetyMode::ProtectiveStop {
                let why = f.to_string();
                self.set_safety(SafetyMode::ProtectiveStop, &why);
            }
        }
    }

    fn check_watchdog(&mut self) {
        let Some(w) = self.watchdog else { return };
        let age_s = self.time_s - self.in_int_stamp_s[w.register];
        // Half a tick of slack: an update due exactly at the limit is on time.
        if age_s > 1.0 / w.min_hz + TICK_S / 2.0 && w.stops {
            let why = format!(
                "RTDE watchdog: input_int_register_{} not updated for {:.0} ms (minimum {:.1} Hz)",
                w.register,
                age_s * 1e3,
                w.min_hz
            );
            self.end_program(&why);
        }
    }

    fn interpret(&mut self) {
        let c = self.regs.in_int[0];
        match c {
            CMD_IDLE => self.regs.out_int[0] = READY,
            CMD_SERVOJ => {
                let d = &self.regs.in_double;
                let target = [d[0], d[1], d[2], d[3], d[4], d[5]];
                let params = ServoParams {
                    t_s: d[SERVO_T],
                    lookahead_s: d[SERVO_LOOKAHEAD],
                    gain: d[SERVO_GAIN],
                };
                let next_s = self.servo.map_or(self.time_s, |s| s.next_s);
                self.servo = Some(Servo {
                    target,
                    params,
                    next_s,
                });
                self.regs.out_int[0] = READY;
            }
            CMD_STOPJ | CMD_SERVO_STOP => {
                if self.last_cmd != CMD_STOPJ {
                    self.servo = None;
                    self.world.stop_j();
                }
                self.regs.out_int[0] = DONE;
            }
            CMD_SET_WATCHDOG => {
                let min_hz = self.regs.in_double[0];
                if min_hz.is_finite() && min_hz > 0.0 {
                    self.watchdog = Some(Watchdog {
                        register: 0,
                        min_hz,
                        stops: true,
                    });
                }
                self.regs.out_int[0] = DONE;
            }
            CMD_STOP_SCRIPT => self.end_program("stop command (255)"),
            other => {
                if other != self.last_cmd {
                    self.say(
                        TextLevel::Warning,
                        format!("command {other} is not implemented by the simulated controller"),
                    );
                }
                self.regs.out_int[0] = DONE;
            }
        }
        self.last_cmd = c;
        self.run_servo();
    }

    /// The script's servo thread: `servoj(target, t)` blocks for `t`, then takes the newest
    /// target; here each call is made when the previous one's `t` has run out.
    fn run_servo(&mut self) {
        let Some(mut s) = self.servo else { return };
        if self.time_s + 1e-9 < s.next_s {
            return;
        }
        match self.world.servo_j(s.target, s.params) {
            Ok(()) => {
                s.next_s = self.time_s + s.params.t_s.max(TICK_S);
                self.servo = Some(s);
            }
            // A protective stop shows in the tick's fault check; a refused parameter is a
            // runtime exception that ends the program, as `servoj` with a bad argument does.
            Err(e) if self.world.arm_fault().is_none() => {
                self.end_program(&format!("servoj: {e}"));
            }
            Err(_) => self.servo = None,
        }
    }
}

/// The world's TCP as UR reports it: position and rotation vector.
fn pose6(world: &World) -> [f64; 6] {
    let tcp = world.tcp();
    let t = tcp.translation.vector;
    let r = tcp.rotation.scaled_axis();
    [t.x, t.y, t.z, r.x, r.y, r.z]
}
