//! Control-loop timing benchmark, real time on this machine: the 50 Hz deadline loop runs its
//! full cycle (spline, safety gate with IK, simulated servoJ arm, state hand-off) while a
//! perception thread runs the ONNX model on camera frames at 10 Hz and a telemetry thread
//! JSON-encodes every state message. Prints the control period error p50/p99/max and deadline
//! misses, and T_inf. `cargo run -p agile-edge --example loop_jitter -- --help` lists the flags.

use agile_edge::perception::{AnchorModel, Perception, SessionSettings};
use agile_edge::servo::timing::{
    apply_realtime, monotonic_ns, run_deadline_loop, Cycle, PeriodStats,
};
use agile_edge::servo::{DropOldest, Latest, SafetyGate};
use agile_edge::spline::SplineStream;
use agile_shared::config::SafetyConfig;
use agile_shared::kinematics::{Joints, UR5E};
use agile_shared::wire::{self, GripperState, Header, Pose, RobotMode, StateMsg, Wrench};
use agile_sim::arm::{ArmSim, ServoParams};
use agile_sim::render::Look;
use agile_sim::scene::{cell_camera, cell_renderer, random_pose};
use nalgebra::{Translation3, Vector3};
use rand::SeedableRng;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[derive(Clone, Copy)]
struct Sample {
    stamp_ns: u64,
    q: Joints,
    qd: Joints,
    q_cmd: Joints,
}

struct Body {
    gate: SafetyGate,
    tcp0: nalgebra::Isometry3<f64>,
    target_x: Arc<Latest<f64>>,
    spline: SplineStream,
    arm: ArmSim,
    params: ServoParams,
    out: Arc<DropOldest<Sample>>,
    k: u64,
    period_s: f64,
    faults: u64,
    stop: Arc<AtomicBool>,
}

impl Cycle for Body {
    fn cycle(&mut self, deadline_ns: u64) -> bool {
        let x = self.target_x.load().map(|v| *v).unwrap_or(0.0);
        let target = Translation3::from(Vector3::new(x, 0.0, 0.0)) * self.tcp0;
        // Waypoints at 10 Hz into the spline, spline samples at the loop rate.
        if self.k.is_multiple_of(5) {
            match self.gate.check(&target, &self.spline.last_waypoint(), 0.1) {
                Ok(q) if self.spline.admissible(&q, &[1.0; 6], &[4.0; 6]) => {
                    self.spline.set_next(q)
                }
                _ => self.faults += 1,
            }
        }
        let s = self.spline.advance(self.period_s);
        if self.arm.servo_j(s.q_rad, self.params).is_err() {
            self.faults += 1;
            self.arm.clear_fault();
        }
        self.arm.step(self.period_s);
        self.out.push(Sample {
            stamp_ns: deadline_ns,
            q: self.arm.q(),
            qd: self.arm.qd(),
            q_cmd: s.q_rad,
        });
        self.k += 1;
        !self.stop.load(Ordering::Relaxed)
    }
}

#[path = "common/quantile.rs"]
mod quantile;
use clap::Parser;
use quantile::q;

/// The control loop's period error under perception and telemetry load, in real time.
#[derive(Parser)]
#[command(after_help = "Examples:
  cargo run -p agile-edge --example loop_jitter -- --seconds 600
  cargo run -p agile-edge --example loop_jitter -- --seconds 60 --rate-hz 500 --spin-us 50")]
struct Args {
    /// How long to run (s).
    #[arg(long, default_value_t = 600.0)]
    seconds: f64,
    /// Control rate (Hz).
    #[arg(long, default_value_t = 50.0)]
    rate_hz: f64,
    /// The ONNX anchor model the perception thread runs.
    #[arg(long, default_value = "models/anchor-base.onnx")]
    model: String,
    /// Spin this long before each deadline instead of sleeping (µs).
    #[arg(long, default_value_t = 0.0)]
    spin_us: f64,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a = Args::parse();
    let (seconds, rate_hz, spin_us) = (a.seconds, a.rate_hz, a.spin_us);
    let model_path = a.model.clone();
    let period_ns = (1e9 / rate_hz) as u64;
    let cycles = (seconds * rate_hz) as u64;

    // Camera frames for the perception thread, rendered up front (the camera is hardware).
    let renderer = cell_renderer();
    let cat = agile_sim::catalog::did127(agile_sim::catalog::DID127_SEED)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let frames: Vec<_> = (0..20)
        .map(|i| {
            let look = Look::randomized(&mut rng);
            renderer.render(
                &cat[i * 5].part,
                &random_pose(&mut rng, None),
                &look,
                &mut rng,
            )
        })
        .collect();
    let model = AnchorModel::load(
        std::path::Path::new(&model_path),
        SessionSettings::default(),
    )?;
    let mut perception = Perception::configured(
        model,
        cell_camera(),
        &agile_shared::config::PerceptionConfig::default(),
    );

    let stop = Arc::new(AtomicBool::new(false));
    let target_x: Arc<Latest<f64>> = Arc::new(Latest::default());
    let out: Arc<DropOldest<Sample>> = Arc::new(DropOldest::new(256));

    let perc_stop = stop.clone();
    let perc_target = target_x.clone();
    let perception_thread = std::thread::spawn(move || {
        let mut t_inf = Vec::new();
        let mut next = monotonic_ns();
        let mut i = 0usize;
        while !perc_stop.load(Ordering::Relaxed) {
            agile_edge::servo::timing::sleep_until_ns(next);
            next += 100_000_000;
            let f = &frames[i % frames.len()];
            if let Ok(p) = perception.perceive(&f.color.data, &f.depth.data) {
                t_inf.push(p.t_inf_us as f64 / 1000.0);
            }
            // A slowly moving target, as new anchors would re-target an approach.
            perc_target.publish(0.03 * ((i as f64) * 0.05).sin());
            i += 1;
        }
        t_inf
    });

    let tele_stop = stop.clone();
    let tele_in = out.clone();
    let telemetry_thread = std::thread::spawn(move || {
        let (mut sent, mut bytes, mut seq) = (0u64, 0usize, 0u64);
        while !tele_stop.load(Ordering::Relaxed) || !tele_in.is_empty() {
            match tele_in.pop() {
                Some(s) => {
                    let msg = StateMsg {
                        header: Header {
                            schema: 1,
                            stamp_ns: s.stamp_ns,
                            seq,
                        },
                        q_rad: s.q,
                        qd_rad_s: s.qd,
                        q_cmd_rad: s.q_cmd,
                        tcp: Pose::from(&UR5E.fk(&s.q)),
                        wrench: Wrench::default(),
                        gripper: GripperState {
                            width_mm: 85.0,
                            force_n: 0.0,
                            object_detected: false,
                        },
                        mode: RobotMode::Running,
                    };
                    seq += 1;
                    if let Ok(b) = wire::encode(&msg) {
                        bytes += b.len();
                        sent += 1;
                    }
                }
                None => std::thread::sleep(std::time::Duration::from_millis(2)),
            }
        }
        (sent, bytes)
    });

    let q0 = [
        std::f64::consts::PI,
        -1.2,
        1.6,
        -1.97,
        -std::f64::consts::FRAC_PI_2,
        0.0,
    ];
    let gate = SafetyGate::new(UR5E, 0.174, SafetyConfig::default());
    let tcp0 = gate.tcp(&q0);
    let mut body = Body {
        gate,
        tcp0,
        target_x,
        spline: SplineStream::new(q0, 0.1),
        arm: ArmSim::new(UR5E, q0),
        params: ServoParams {
            t_s: 1.0 / rate_hz,
            lookahead_s: 0.1,
            gain: 300.0,
        },
        out: out.clone(),
        k: 0,
        period_s: 1.0 / rate_hz,
        faults: 0,
        stop: stop.clone(),
    };
    let control = std::thread::spawn(move || {
        let rt = apply_realtime(Some(80), Some(1));
        // One window over the whole run: the percentiles below are of every cycle.
        let mut stats = PeriodStats::new(rate_hz);
        run_deadline_loop(
            period_ns,
            (spin_us * 1000.0) as u64,
            cycles,
            u64::MAX,
            &mut body,
            &mut stats,
            &mut |_| {},
        );
        (rt, stats.summary(false), body.faults)
    });
    let (rt, s, faults) = control.join().map_err(|_| "control thread panicked")?;
    stop.store(true, Ordering::Relaxed);
    let mut t_inf = perception_thread
        .join()
        .map_err(|_| "perception thread panicked")?;
    let (sent, bytes) = telemetry_thread
        .join()
        .map_err(|_| "telemetry thread panicked")?;
    println!("loop_jitter: {seconds} s at {rate_hz} Hz, spin {spin_us} µs, perception 10 Hz (ONNX Runtime) + telemetry encoding on");
    println!(
        "real-time: SCHED_FIFO {:?}, CPU {:?}{}",
        rt.fifo_priority,
        rt.cpu,
        if rt.refused.is_empty() {
            String::new()
        } else {
            format!(", refused: {:?}", rt.refused)
        }
    );
    println!(
        "control period error over {} cycles: p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs; deadline misses {}; safety/servo faults {}",
        s.cycles, s.period_error_p50_us, s.period_error_p99_us, s.period_error_max_us, s.deadline_misses, faults
    );
    println!(
        "perception: {} frames, T_inf p50 {:.2} ms, p99 {:.2} ms; telemetry: {} state messages, {:.0} B each",
        t_inf.len(),
        q(&mut t_inf, 0.5),
        q(&mut t_inf, 0.99),
        sent,
        bytes as f64 / sent.max(1) as f64
    );
    Ok(())
}
