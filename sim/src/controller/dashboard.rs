//! The dashboard server (TCP 29999): one command per line, one answer per line, in the words of
//! UR's dashboard server for the commands an operator uses to recover a cell, plus `sim …`
//! commands that only the simulator has (fault injection).

use super::{Fault, Shared};
use agile_shared::rtde::{RobotMode, RuntimeState, SafetyMode};
use std::net::TcpStream;
use std::sync::Arc;

/// Serves one dashboard client until it quits or closes.
pub(crate) fn serve(stream: TcpStream, shared: Arc<Shared>, _id: u64) {
    let greeting = "Connected: Universal Robots Dashboard Server";
    super::line_server::serve(stream, &shared, Some(greeting), |cmd| answer(&shared, cmd));
}

/// The answer to one command, and whether the connection ends.
pub(crate) fn answer(shared: &Shared, cmd: &str) -> (String, bool) {
    if let Some(sim) = cmd.strip_prefix("sim ") {
        return (sim_command(shared, sim), false);
    }
    let mut core = shared.core();
    let a = match cmd {
        "quit" => return ("Disconnected".into(), true),
        "robotmode" => format!("Robotmode: {}", core.robot_mode.name()),
        "safetymode" => format!("Safetymode: {}", core.safety.name()),
        "safetystatus" => format!("Safetystatus: {}", core.safety.name()),
        "programState" => {
            let name = core
                .program
                .as_ref()
                .map_or("<unnamed>", |p| p.name.as_str());
            format!("{} {name}", core.runtime.name())
        }
        "running" => format!("Program running: {}", core.runtime == RuntimeState::Playing),
        "PolyscopeVersion" => {
            let [a, b, c, d] = core.identity.version;
            format!("URSoftware {a}.{b}.{c}.{d} (simulated controller)")
        }
        "get serial number" => core.identity.serial.clone(),
        "is in remote control" => "true".into(),
        "power on" => {
            if core.safety.allows_motion() && core.robot_mode == RobotMode::PowerOff {
                core.robot_mode = RobotMode::Idle;
            }
            "Powering on".into()
        }
        "power off" => {
            core.end_program("power off");
            core.robot_mode = RobotMode::PowerOff;
            "Powering off".into()
        }
        "brake release" => {
            if core.robot_mode == RobotMode::Idle && core.safety.allows_motion() {
                core.robot_mode = RobotMode::Running;
            }
            "Brake releasing".into()
        }
        "unlock protective stop" => {
            if core.safety == SafetyMode::ProtectiveStop {
                if core.time_s - core.safety_since_s < core.identity.unlock_delay_s {
                    return (
                        "Cannot unlock protective stop until 5s after occurrence. Always inspect \
                         cause of protective stop before unlocking"
                            .into(),
                        false,
                    );
                }
                core.world.clear_arm_fault();
                core.set_safety(SafetyMode::Normal, "unlocked");
            }
            "Protective stop releasing".into()
        }
        "close safety popup" => "closing safety popup".into(),
        "close popup" => "closing popup".into(),
        "play" => {
            if core.play() {
                "Starting program".into()
            } else {
                "Failed to execute: play".into()
            }
        }
        "stop" => {
            if core.runtime == RuntimeState::Playing {
                core.end_program("stop on the dashboard");
                "Stopped".into()
            } else {
                "Failed to execute: stop".into()
            }
        }
        other => format!("could not understand: '{other}'"),
    };
    (a, false)
}

fn sim_command(shared: &Shared, cmd: &str) -> String {
    if cmd.trim() == "part" {
        return part_line(&shared.core().world);
    }
    if cmd.trim() == "gripper" {
        let g = shared.core().gripper_status();
        return format!(
            "gripper sta {} pos {} obj {} flt {}",
            g.sta, g.po, g.obj, g.flt
        );
    }
    if let Some(goal) = cmd.trim().strip_prefix("judge") {
        return judge_line(&shared.core().world, goal);
    }
    let mut words = cmd.split_whitespace();
    let fault = match (words.next(), words.next()) {
        (Some("protective_stop"), _) => Fault::ProtectiveStop,
        (Some("estop"), _) => Fault::EmergencyStop,
        (Some("estop_release"), _) => Fault::EmergencyStopRelease,
        (Some("gripper_fault"), code) => {
            match code.map(|c| u8::from_str_radix(c.trim_start_matches("0x"), 16)) {
                Some(Ok(code)) => Fault::GripperFault { code },
                _ => return "sim: gripper_fault needs a hex code (0x0E)".into(),
            }
        }
        (Some("stall"), ms) => match ms.map(str::parse::<u64>) {
            Some(Ok(ms)) if ms <= 60_000 => Fault::Stall { ms },
            _ => return "sim: stall needs milliseconds, at most 60000".into(),
        },
        (Some("drop_connections"), secs) => {
            let refuse_s = secs.and_then(|s| s.parse::<f64>().ok()).unwrap_or(0.0);
            if !(refuse_s.is_finite() && (0.0..=600.0).contains(&refuse_s)) {
                return format!("sim: refusal {refuse_s} s is outside 0..=600");
            }
            Fault::DropConnections { refuse_s }
        }
        _ => {
            return "sim: expected part | gripper | judge <goal x> <goal y> | protective_stop | estop | estop_release | \
                    gripper_fault <hex> | stall <ms> | drop_connections [seconds]"
                .into()
        }
    };
    shared.inject(fault);
    "sim: ok".into()
}

/// `sim part`: the part on the table as the simulator knows it (ground truth, for the
/// operator's eyes and evaluation scripts, never for the agent): name, centroid, yaw, face up;
/// `held` while the fingers hold it.
pub(crate) fn part_line(world: &crate::world::World) -> String {
    let name = world.part().name();
    match world.resting_pose() {
        Some(p) => format!(
            "part {name} x {:.4} y {:.4} yaw {:.4} face {}",
            p.x_m,
            p.y_m,
            p.yaw_rad,
            match p.face {
                agile_shared::Face::Front => "front",
                agile_shared::Face::Back => "back",
            }
        ),
        None => format!("part {name} held"),
    }
}

/// `sim judge X Y`: the judge's verdict on the episode so far, for a goal at (X, Y) m with any
/// yaw — the same fixed criteria as the in-process episodes.
fn judge_line(world: &crate::world::World, goal: &str) -> String {
    use crate::judge::{judge, Goal, CRITERIA};
    let xy: Vec<f64> = goal
        .split_whitespace()
        .filter_map(|v| v.parse().ok())
        .collect();
    let [x, y] = xy.as_slice() else {
        return "sim: judge needs the goal's x and y (m)".into();
    };
    let goal = Goal {
        xy_m: [*x, *y],
        yaw_rad: None,
        yaw_period_rad: crate::scene::yaw_period(world.part()),
    };
    let v = judge(&CRITERIA, &goal, &world.episode_log());
    let outcome = serde_json::to_string(&v.outcome).unwrap_or_default();
    format!("judge {} {}", outcome.trim_matches('"'), v.reason)
}
