//! The simulated UR controller as a network peer: RTDE on 30004, the script ports and the
//! dashboard server, around one [`World`] stepped at the controller's rate on the wall clock.
//!
//! A driver for the real controller talks to this exactly as to a UR5e: nothing here is
//! reachable except through the protocols. Fault injection (protective stop, e-stop, dropped
//! connections) is a `sim …` command on the dashboard port or [`ControllerHandle::inject`].

pub mod core;
mod dashboard;
pub mod fields;
mod gripper_modbus;
mod gripper_socket;
mod line_server;
pub mod program;
pub mod robotiq;
mod rtde_server;
mod script_port;

use self::core::{Core, Identity};
use crate::world::World;
use agile_shared::rtde::{RobotMode, SafetyMode, TextLevel};
use std::collections::HashMap;
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Where the controller listens.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ports {
    /// RTDE (UR: 30004).
    pub rtde: SocketAddr,
    /// Secondary script port (UR: 30002); takes a program.
    pub script: SocketAddr,
    /// Real-time script port (UR: 30003; ur_rtde sends its control script here).
    pub realtime_script: SocketAddr,
    /// Dashboard server (UR: 29999).
    pub dashboard: SocketAddr,
    /// The Robotiq URCap's gripper socket (63352).
    pub gripper: SocketAddr,
    /// The tool-communication bridge: the gripper's Modbus RTU on TCP (54321, the port of
    /// UR's RS-485 URCap daemon).
    pub gripper_modbus: SocketAddr,
}

impl Ports {
    /// UR's ports on `ip`.
    pub fn standard(ip: std::net::IpAddr) -> Self {
        Self {
            rtde: SocketAddr::new(ip, 30004),
            script: SocketAddr::new(ip, 30002),
            realtime_script: SocketAddr::new(ip, 30003),
            dashboard: SocketAddr::new(ip, 29999),
            gripper: SocketAddr::new(ip, agile_shared::robotiq::SOCKET_PORT),
            gripper_modbus: SocketAddr::new(ip, 54321),
        }
    }

    /// Ports the operating system picks on loopback (tests).
    pub fn ephemeral_loopback() -> Self {
        let lo = SocketAddr::from(([127, 0, 0, 1], 0));
        Self {
            rtde: lo,
            script: lo,
            realtime_script: lo,
            dashboard: lo,
            gripper: lo,
            gripper_modbus: lo,
        }
    }
}

/// A simulated safety or network event.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fault {
    /// A protective stop (as on a collision): the program stops, the arm decelerates; the
    /// dashboard's `unlock protective stop` clears it.
    ProtectiveStop,
    /// The emergency stop button: the program stops, the arm stops and powers off.
    EmergencyStop,
    /// The button released: safety back to normal; `power on` and `brake release` follow.
    EmergencyStopRelease,
    /// The gripper reports fault `code` (gFLT) and stops moving until reactivated.
    GripperFault {
        /// The fault code (the 2F-85 manual's table).
        code: u8,
    },
    /// The controller stops ticking (and streaming) for `ms` milliseconds, as a controller
    /// starved of its CPU or a congested network would look from the edge.
    Stall {
        /// How long (ms).
        ms: u64,
    },
    /// Every connection is closed, and new ones are refused for `refuse_s` seconds (a cable
    /// pulled and plugged back).
    DropConnections {
        /// Seconds new connections are refused.
        refuse_s: f64,
    },
}

/// An RTDE client's started output stream: what the clock packs for it every `divisor` ticks.
pub(crate) struct Subscriber {
    /// The connection.
    pub conn: u64,
    /// Its output recipe's id.
    pub recipe: u8,
    /// The recipe's fields.
    pub fields: Vec<fields::Out>,
    /// Controller ticks per package.
    pub divisor: u64,
    /// Absolute index of the next text message to forward.
    pub texts: usize,
    /// Packed packages to the connection's writer.
    pub tx: SyncSender<Vec<u8>>,
}

/// State the server threads share.
pub(crate) struct Shared {
    core: Mutex<Core>,
    subscribers: Mutex<Vec<Subscriber>>,
    stop: AtomicBool,
    /// Open connections (by connection id), so a fault or the end can close them all.
    conns: Mutex<Vec<(u64, TcpStream)>>,
    refuse_until: Mutex<Option<Instant>>,
    input_owner: Mutex<HashMap<String, u64>>,
    next_conn: AtomicU64,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Shared {
    /// The state of a controller around `world`, before any thread or port.
    fn new(world: World, identity: Identity) -> Self {
        Shared {
            core: Mutex::new(Core::new(world, identity)),
            subscribers: Mutex::new(Vec::new()),
            stop: AtomicBool::new(false),
            conns: Mutex::new(Vec::new()),
            refuse_until: Mutex::new(None),
            input_owner: Mutex::new(HashMap::new()),
            next_conn: AtomicU64::new(1),
        }
    }

    pub(crate) fn core(&self) -> MutexGuard<'_, Core> {
        lock(&self.core)
    }

    pub(crate) fn subscribe(&self, s: Subscriber) {
        let mut subs = lock(&self.subscribers);
        subs.retain(|x| x.conn != s.conn);
        subs.push(s);
    }

    pub(crate) fn unsubscribe(&self, conn: u64) {
        lock(&self.subscribers).retain(|x| x.conn != conn);
    }

    /// Claims `names` for connection `id`; returns, per name, whether another holds it.
    pub(crate) fn claim_inputs<T>(&self, id: u64, names: &[String], ok: &[Option<T>]) -> Vec<bool> {
        let mut owners = lock(&self.input_owner);
        let in_use: Vec<bool> = names
            .iter()
            .map(|n| owners.get(n).is_some_and(|&o| o != id))
            .collect();
        if !in_use.contains(&true) {
            for (n, r) in names.iter().zip(ok) {
                if r.is_some() {
                    owners.insert(n.clone(), id);
                }
            }
        }
        in_use
    }

    pub(crate) fn release_inputs(&self, id: u64) {
        lock(&self.input_owner).retain(|_, o| *o != id);
    }

    pub(crate) fn inject(&self, fault: Fault) {
        match fault {
            Fault::ProtectiveStop => {
                let mut c = self.core();
                c.world.protective_stop("injected protective stop");
                c.set_safety(SafetyMode::ProtectiveStop, "injected");
            }
            Fault::EmergencyStop => {
                let mut c = self.core();
                c.set_safety(SafetyMode::RobotEmergencyStop, "emergency stop button");
                c.robot_mode = RobotMode::PowerOff;
            }
            Fault::EmergencyStopRelease => {
                let mut c = self.core();
                if matches!(
                    c.safety,
                    SafetyMode::RobotEmergencyStop | SafetyMode::SystemEmergencyStop
                ) {
                    c.set_safety(SafetyMode::Normal, "emergency stop released");
                    c.say(
                        TextLevel::Info,
                        "emergency stop released: power on, then brake release",
                    );
                }
            }
            Fault::GripperFault { code } => {
                let mut c = self.core();
                c.gripper.flt = code;
                let w = c.world.gripper().width_mm();
                // The fingers stop where they are.
                let _ = c.world.grip(
                    w,
                    agile_shared::tool::SPEED_MM_S.1,
                    agile_shared::tool::FORCE_N.0,
                );
            }
            Fault::Stall { ms } => {
                // Holding the core stops the clock's tick and every stream with it.
                let _core = self.core();
                std::thread::sleep(Duration::from_millis(ms.min(60_000)));
            }
            Fault::DropConnections { refuse_s } => {
                *lock(&self.refuse_until) =
                    Some(Instant::now() + Duration::from_secs_f64(refuse_s.max(0.0)));
                for (_, s) in lock(&self.conns).drain(..) {
                    let _ = s.shutdown(Shutdown::Both);
                }
            }
        }
    }
}

/// A running simulated controller. Dropping it stops its threads.
pub struct ControllerHandle {
    shared: Arc<Shared>,
    ports: Ports,
    threads: Vec<JoinHandle<()>>,
}

/// Why the controller could not start.
#[derive(Debug, thiserror::Error)]
pub enum ControllerError {
    /// A port could not be bound.
    #[error("binding the {what} port {addr}: {source}")]
    Bind {
        /// Which port.
        what: &'static str,
        /// The address.
        addr: SocketAddr,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// The part catalog could not be drawn.
    #[error("drawing the part catalog: {0}")]
    Catalog(#[from] crate::catalog::CatalogError),
    /// The catalog drew no parts.
    #[error("the part catalog is empty")]
    EmptyCatalog,
}

type Handler = fn(TcpStream, Arc<Shared>, u64);

impl ControllerHandle {
    /// Starts the controller around `world` on `ports`.
    pub fn spawn(world: World, identity: Identity, ports: Ports) -> Result<Self, ControllerError> {
        let rate_hz = identity.rate_hz;
        let shared = Arc::new(Shared::new(world, identity));
        let bind = |what, addr| {
            TcpListener::bind(addr).map_err(|source| ControllerError::Bind { what, addr, source })
        };
        let listeners: [(&'static str, TcpListener, Handler); 6] = [
            ("RTDE", bind("RTDE", ports.rtde)?, rtde_server::serve),
            ("script", bind("script", ports.script)?, script_port::serve),
            (
                "real-time script",
                bind("real-time script", ports.realtime_script)?,
                script_port::serve,
            ),
            (
                "dashboard",
                bind("dashboard", ports.dashboard)?,
                dashboard::serve,
            ),
            (
                "gripper",
                bind("gripper", ports.gripper)?,
                gripper_socket::serve,
            ),
            (
                "gripper Modbus",
                bind("gripper Modbus", ports.gripper_modbus)?,
                gripper_modbus::serve,
            ),
        ];
        let mut bound = ports;
        let mut threads = Vec::new();
        for (what, l, handler) in listeners {
            let addr = l.local_addr().map_err(|source| ControllerError::Bind {
                what,
                addr: ports.rtde,
                source,
            })?;
            match what {
                "RTDE" => bound.rtde = addr,
                "script" => bound.script = addr,
                "real-time script" => bound.realtime_script = addr,
                "gripper" => bound.gripper = addr,
                "gripper Modbus" => bound.gripper_modbus = addr,
                _ => bound.dashboard = addr,
            }
            let s = Arc::clone(&shared);
            threads.push(std::thread::spawn(move || accept_loop(l, s, handler)));
        }
        let s = Arc::clone(&shared);
        threads.push(std::thread::spawn(move || clock(&s, rate_hz)));
        Ok(Self {
            shared,
            ports: bound,
            threads,
        })
    }

    /// The addresses bound (the ports the system chose, for ephemeral ones).
    pub fn ports(&self) -> Ports {
        self.ports
    }

    /// Injects a fault.
    pub fn inject(&self, fault: Fault) {
        self.shared.inject(fault);
    }

    /// Serves the gripper's Modbus RTU slave on a serial line (the master side of a pty, or a
    /// real port) until it closes.
    pub fn serve_gripper_serial(&self, line: std::fs::File) -> std::io::Result<()> {
        let w = line.try_clone()?;
        let shared = Arc::clone(&self.shared);
        std::thread::spawn(move || gripper_modbus::serve_stream(line, w, &shared));
        Ok(())
    }

    /// Connections open now, on every port.
    pub fn connections(&self) -> usize {
        lock(&self.shared.conns).len()
    }

    /// `sim part`'s line: the part on the table, by ground truth.
    pub fn part_line(&self) -> String {
        dashboard::part_line(&self.shared.core().world)
    }

    /// Reads the controller's state (tests, the serve command's status line).
    pub fn with_core<R>(&self, f: impl FnOnce(&mut Core) -> R) -> R {
        f(&mut self.shared.core())
    }

    /// Stops the threads and closes every connection.
    pub fn shutdown(mut self) {
        self.stop_threads();
    }

    fn stop_threads(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        for (_, s) in lock(&self.shared.conns).drain(..) {
            let _ = s.shutdown(Shutdown::Both);
        }
        lock(&self.shared.subscribers).clear();
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl Drop for ControllerHandle {
    fn drop(&mut self) {
        self.stop_threads();
    }
}

fn accept_loop(l: TcpListener, shared: Arc<Shared>, handler: Handler) {
    // Non-blocking accept, polled, so the loop sees `stop`.
    if l.set_nonblocking(true).is_err() {
        return;
    }
    while !shared.stop.load(Ordering::Relaxed) {
        match l.accept() {
            Ok((stream, _)) => {
                let refused = lock(&shared.refuse_until).is_some_and(|t| Instant::now() < t);
                if refused || stream.set_nonblocking(false).is_err() {
                    let _ = stream.shutdown(Shutdown::Both);
                    continue;
                }
                let id = shared.next_conn.fetch_add(1, Ordering::Relaxed);
                if let Ok(c) = stream.try_clone() {
                    lock(&shared.conns).push((id, c));
                }
                let s = Arc::clone(&shared);
                std::thread::spawn(move || {
                    handler(stream, Arc::clone(&s), id);
                    // Its descriptor goes with it: a long-running controller keeps none.
                    lock(&s.conns).retain(|(c, _)| *c != id);
                });
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(5));
            }
            Err(e) => {
                tracing::warn!("accept: {e}");
                std::thread::sleep(Duration::from_millis(50));
            }
        }
    }
}

/// Steps the controller on absolute deadlines at `rate_hz`, each tick one 2 ms physics step;
/// a CB3's 125 Hz runs four physics ticks per controller tick.
fn clock(shared: &Shared, rate_hz: f64) {
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let substeps = ((1.0 / rate_hz) / crate::arm::TICK_S).round().max(1.0) as usize;
    let mut next = Instant::now() + period;
    let mut seq: u64 = 0;
    while !shared.stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        }
        seq += 1;
        {
            let mut c = shared.core();
            for _ in 0..substeps {
                c.tick();
            }
            publish(&c, &mut lock(&shared.subscribers), seq);
        }
        next += period;
        // Far behind (a suspended process): skip ahead rather than burst.
        if Instant::now() > next + 10 * period {
            next = Instant::now() + period;
        }
    }
}

/// Packs tick `seq`'s packages for every subscriber due (and new text messages for all), in
/// the tick, so a client that reads slowly gets every package late rather than some never.
/// A subscriber whose queue is full loses that package; one whose writer is gone is dropped.
fn publish(core: &Core, subs: &mut Vec<Subscriber>, seq: u64) {
    subs.retain_mut(|s| {
        let mut buf = Vec::new();
        for t in core.texts_from(s.texts) {
            // The controller's own messages are short: always encodable.
            let _ = agile_shared::rtde::Reply::Text(t.clone()).encode(&mut buf);
        }
        s.texts = core.text_cursor();
        if seq.is_multiple_of(s.divisor) {
            let mut payload = Vec::with_capacity(512);
            payload.push(s.recipe);
            for f in &s.fields {
                fields::value(core, *f).pack(&mut payload);
            }
            let size = payload.len() + 3;
            if size <= agile_shared::rtde::MAX_PACKAGE {
                // `size` fits u16 (checked above).
                buf.extend_from_slice(&(size as u16).to_be_bytes());
                buf.push(agile_shared::rtde::DATA_PACKAGE);
                buf.extend_from_slice(&payload);
            }
        }
        if buf.is_empty() {
            return true;
        }
        match s.tx.try_send(buf) {
            Ok(()) => true,
            Err(TrySendError::Full(_)) => {
                tracing::warn!("rtde client {} is not reading: package dropped", s.conn);
                true
            }
            Err(TrySendError::Disconnected(_)) => false,
        }
    });
}

/// A cell for the controller to drive: the UR5e at `home_q` and a catalog part drawn by
/// `seed`, at a pose drawn by it.
pub fn catalog_world(
    home_q: agile_shared::kinematics::Joints,
    seed: u64,
) -> Result<World, ControllerError> {
    use rand::seq::SliceRandom;
    use rand::SeedableRng;
    let parts = crate::catalog::did127(crate::catalog::DID127_SEED)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let part = parts
        .choose(&mut rng)
        .ok_or(ControllerError::EmptyCatalog)?
        .part
        .clone();
    let pose = crate::scene::random_pose(&mut rng, None);
    Ok(World::new(
        agile_shared::kinematics::UR5E,
        home_q,
        part,
        pose,
    ))
}

#[cfg(test)]
mod mutated_lines {
    #![allow(clippy::unwrap_used)] // tests may panic
    //! Issue 31, bad input: the simulated controller's text protocols (dashboard server, the
    //! gripper's URCap socket, the script port's program reader) fed 100,000 mutated inputs
    //! each, against one controller state: no panic, every answer one line.

    use super::*;
    use agile_shared::mutate::Mutator;

    fn shared() -> Shared {
        // Without its threads or ports: the line protocols answer against its state alone.
        Shared::new(
            catalog_world(agile_shared::kinematics::Joints::default(), 3).unwrap(),
            Identity::default(),
        )
    }

    /// `n` mutated inputs, each cut into lines as the line server reads them.
    fn lines(seed: u64, seeds: &[&str], n: usize, mut f: impl FnMut(&str)) {
        let mut m = Mutator::new(seed);
        for i in 0..n {
            let bytes = m.mutate(seeds[i % seeds.len()].as_bytes());
            for line in String::from_utf8_lossy(&bytes).lines() {
                f(line.trim());
            }
        }
    }

    #[test]
    fn mutated_dashboard_commands_are_answered_in_one_line() {
        let s = shared();
        let seeds = [
            "robotmode",
            "safetystatus",
            "programState",
            "power on",
            "brake release",
            "load agile.urp",
            "play",
            "unlock protective stop",
            "close safety popup",
            "sim part",
            "sim gripper",
            "sim judge 0.45 0.0",
            "sim gripper_fault 0x0E",
            // A stall's effect is time (the core held that long): asked without a number.
            "sim stall x",
            "sim drop_connections 0",
            "sim estop_release",
        ];
        let mut ends = 0;
        lines(0xDA5B, &seeds, 100_000, |l| {
            let (a, end) = dashboard::answer(&s, l);
            assert!(!a.contains('\n'), "{l:?} → {a:?}");
            ends += usize::from(end);
        });
        assert!(ends < 100_000);
    }

    #[test]
    fn mutated_gripper_socket_requests_are_answered_in_one_line() {
        let s = shared();
        let seeds = [
            "GET POS",
            "GET STA",
            "SET ACT 1 GTO 1",
            "SET POS 120 SPE 255 FOR 150",
            "GET OBJ",
        ];
        let (mut acks, mut refusals) = (0u32, 0u32);
        lines(0x6A1B, &seeds, 100_000, |l| {
            let a = gripper_socket::answer(&s, l);
            assert!(!a.contains('\n'), "{l:?} → {a:?}");
            acks += u32::from(a == "ack");
            refusals += u32::from(a == "?");
        });
        assert!(
            acks > 100 && refusals > 10_000,
            "{acks} acks, {refusals} refusals"
        );
    }

    #[test]
    fn mutated_scripts_parse_to_a_named_program_or_a_typed_refusal() {
        let text = "def agile_servo():\n  # comment\n  rtde_set_watchdog(\"input_int_register_0\", 16.7, \"stop\")\n  while True:\n    sync()\n  end\nend\n";
        let mut m = Mutator::new(0x5C41);
        let mut read = 0;
        for _ in 0..100_000 {
            let bytes = m.mutate(text.as_bytes());
            match program::parse(&String::from_utf8_lossy(&bytes)) {
                Ok(program::Script::Primary(p)) => {
                    read += 1;
                    assert!(!p.name.is_empty());
                    assert!(p
                        .name
                        .chars()
                        .all(|c| c.is_ascii_alphanumeric() || c == '_'));
                    if let Some(w) = p.watchdog {
                        assert!(w.min_hz.is_finite() && w.min_hz > 0.0);
                        assert!(w.register < core::REGISTERS);
                    }
                }
                Ok(program::Script::Secondary(n)) => assert!(!n.is_empty()),
                Err(e) => assert!(!e.to_string().is_empty()),
            }
        }
        assert!(read > 1_000, "{read} programs read");
    }
}
