//! The controller's states as RTDE reports them: `robot_mode`, `safety_mode`, `runtime_state`
//! and the status bit words (UR's RTDE guide and the client interface's mode tables).

/// An enum of UR codes with their names: `code`, `from_code` and `name` from one table.
macro_rules! coded {
    ($(#[$doc:meta])* $name:ident : $int:ty { $($(#[$vdoc:meta])* $variant:ident = $code:literal $text:literal,)* }) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        pub enum $name {
            $($(#[$vdoc])* $variant,)*
        }

        impl $name {
            /// The RTDE code.
            pub fn code(self) -> $int {
                match self { $($name::$variant => $code,)* }
            }

            /// The value a code stands for.
            pub fn from_code(c: $int) -> Option<Self> {
                match c { $($code => Some($name::$variant),)* _ => None }
            }

            /// The name UR uses (and the dashboard server prints).
            pub fn name(self) -> &'static str {
                match self { $($name::$variant => $text,)* }
            }
        }
    };
}

coded! {
    /// `robot_mode`.
    RobotMode: i32 {
        /// -1.
        NoController = -1 "NO_CONTROLLER",
        /// 0.
        Disconnected = 0 "DISCONNECTED",
        /// 1.
        ConfirmSafety = 1 "CONFIRM_SAFETY",
        /// 2.
        Booting = 2 "BOOTING",
        /// 3.
        PowerOff = 3 "POWER_OFF",
        /// 4.
        PowerOn = 4 "POWER_ON",
        /// 5: powered, brakes engaged.
        Idle = 5 "IDLE",
        /// 6.
        Backdrive = 6 "BACKDRIVE",
        /// 7: brakes released, ready to move.
        Running = 7 "RUNNING",
        /// 8.
        UpdatingFirmware = 8 "UPDATING_FIRMWARE",
    }
}

coded! {
    /// `safety_mode`.
    SafetyMode: i32 {
        /// 1.
        Normal = 1 "NORMAL",
        /// 2.
        Reduced = 2 "REDUCED",
        /// 3: a protective stop (collision, unreachable target, limit).
        ProtectiveStop = 3 "PROTECTIVE_STOP",
        /// 4.
        Recovery = 4 "RECOVERY",
        /// 5.
        SafeguardStop = 5 "SAFEGUARD_STOP",
        /// 6.
        SystemEmergencyStop = 6 "SYSTEM_EMERGENCY_STOP",
        /// 7.
        RobotEmergencyStop = 7 "ROBOT_EMERGENCY_STOP",
        /// 8.
        Violation = 8 "VIOLATION",
        /// 9.
        Fault = 9 "FAULT",
        /// 10.
        ValidateJointId = 10 "VALIDATE_JOINT_ID",
        /// 11.
        Undefined = 11 "UNDEFINED_SAFETY_MODE",
        /// 12.
        AutomaticModeSafeguardStop = 12 "AUTOMATIC_MODE_SAFEGUARD_STOP",
        /// 13.
        SystemThreePositionEnablingStop = 13 "SYSTEM_THREE_POSITION_ENABLING_STOP",
    }
}

impl SafetyMode {
    /// Whether the arm may move (normal or reduced mode).
    pub fn allows_motion(self) -> bool {
        matches!(self, SafetyMode::Normal | SafetyMode::Reduced)
    }

    /// The `safety_status_bits` word of this mode alone.
    pub fn status_bits(self) -> u32 {
        let bit = |b: u32| 1u32 << b;
        match self {
            SafetyMode::Normal => bit(0),
            SafetyMode::Reduced => bit(1),
            SafetyMode::ProtectiveStop => bit(2) | bit(10),
            SafetyMode::Recovery => bit(3),
            SafetyMode::SafeguardStop | SafetyMode::AutomaticModeSafeguardStop => bit(4) | bit(10),
            SafetyMode::SystemEmergencyStop => bit(5) | bit(7) | bit(10),
            SafetyMode::RobotEmergencyStop => bit(6) | bit(7) | bit(10),
            SafetyMode::Violation => bit(8) | bit(10),
            SafetyMode::Fault => bit(9) | bit(10),
            _ => bit(10),
        }
    }
}

coded! {
    /// `runtime_state`: the state of the program on the controller.
    RuntimeState: u32 {
        /// 0.
        Stopping = 0 "STOPPING",
        /// 1.
        Stopped = 1 "STOPPED",
        /// 2: a program is running.
        Playing = 2 "PLAYING",
        /// 3.
        Pausing = 3 "PAUSING",
        /// 4.
        Paused = 4 "PAUSED",
        /// 5.
        Resuming = 5 "RESUMING",
    }
}

/// `robot_status_bits`: bit 0 power on, bit 1 program running.
pub mod robot_status {
    /// Power on.
    pub const POWER_ON: u32 = 1 << 0;
    /// A program is running.
    pub const PROGRAM_RUNNING: u32 = 1 << 1;
    /// The teach button is pressed.
    pub const TEACH_BUTTON: u32 = 1 << 2;
    /// The power button is pressed.
    pub const POWER_BUTTON: u32 = 1 << 3;
}
