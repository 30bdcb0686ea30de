//! `agile-station cmd`: an operator's command to one robot — stop, e-stop, reset, open the
//! gripper, home, or a recovery step on the arm's controller — and the robot's answer.

use super::deploy::{robot, runtime, timeout, RollbackArgs};
use agile_shared::config::StationConfig;
use agile_shared::wire::{Command, RecoverAction};
use agile_station::deploy;
use anyhow::{bail, Result};

/// Arguments of `cmd`.
#[derive(clap::Args)]
pub struct Args {
    /// Robot, config and how long to wait.
    #[command(flatten)]
    to: RollbackArgs,
    /// What to ask.
    #[command(subcommand)]
    what: What,
}

/// The commands an operator sends.
#[derive(clap::Subcommand)]
enum What {
    /// Finish the current motion segment and hold.
    Stop,
    /// Stop the servo within one control period; it holds until `reset`.
    EStop,
    /// Clear a stop and return to idle (a UR's control program is sent again).
    Reset,
    /// Open the gripper, letting go of what it holds (refused while a task runs).
    OpenGripper,
    /// Move the arm home (refused while a task runs or the e-stop holds).
    Home,
    /// A recovery step on the arm controller's dashboard, after inspecting the cell (refused
    /// while a task runs; the controller's refusal is printed in its words).
    Recover {
        /// Which step.
        #[arg(value_enum)]
        action: Recovery,
    },
}

/// The dashboard's recovery steps.
#[derive(Clone, Copy, clap::ValueEnum)]
enum Recovery {
    /// `unlock protective stop` (UR allows it 5 s after the stop).
    UnlockProtectiveStop,
    /// `close safety popup`.
    CloseSafetyPopup,
    /// `power on`.
    PowerOn,
    /// `brake release`.
    BrakeRelease,
    /// `play` (the loaded program).
    Play,
}

impl What {
    fn command(&self) -> Command {
        match self {
            What::Stop => Command::Stop,
            What::EStop => Command::EStop,
            What::Reset => Command::Reset,
            What::OpenGripper => Command::OpenGripper,
            What::Home => Command::Home,
            What::Recover { action } => Command::Recover {
                action: match action {
                    Recovery::UnlockProtectiveStop => RecoverAction::UnlockProtectiveStop,
                    Recovery::CloseSafetyPopup => RecoverAction::CloseSafetyPopup,
                    Recovery::PowerOn => RecoverAction::PowerOn,
                    Recovery::BrakeRelease => RecoverAction::BrakeRelease,
                    Recovery::Play => RecoverAction::Play,
                },
            },
        }
    }
}

/// Sends the command and prints the robot's answer; a refusal is an error (exit 1).
pub fn run(a: &Args) -> Result<()> {
    let cfg = StationConfig::load(&a.to.config)?;
    let robot = robot(&a.to.robot)?;
    let reply = runtime()?.block_on(deploy::command(
        &cfg.zenoh,
        &robot,
        a.what.command(),
        timeout(a.to.timeout_s),
    ))?;
    if reply.ok {
        println!("{robot}: {}", reply.detail);
        Ok(())
    } else {
        bail!("{robot} refused: {}", reply.detail)
    }
}
