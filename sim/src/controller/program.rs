//! What the simulated controller reads from a URScript program sent to its script port.

use super::core::Watchdog;

/// A primary program: `def name(): … end`.
#[derive(Debug, Clone, PartialEq)]
pub struct Program {
    /// The function name after `def`.
    pub name: String,
    /// The watchdog its first `rtde_set_watchdog` call sets, if any.
    pub watchdog: Option<Watchdog>,
}

/// What the script port received.
#[derive(Debug, Clone, PartialEq)]
pub enum Script {
    /// A primary program (replaces the running one).
    Primary(Program),
    /// A secondary program (`sec …`): runs beside the primary one; the simulator ignores it.
    Secondary(String),
}

/// Why text is not a program the controller runs.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ScriptError {
    /// Nothing arrived.
    #[error("empty script")]
    Empty,
    /// The first statement is neither `def` nor `sec`: a single line of script is not run.
    #[error("the script does not start with `def name():` or `sec name():` (first line {0:?})")]
    NotAProgram(String),
    /// No closing `end`.
    #[error("program {0} has no closing `end`")]
    Unterminated(String),
    /// An `rtde_set_watchdog` call the simulator cannot read.
    #[error("rtde_set_watchdog call not understood: {0}")]
    BadWatchdog(String),
}

/// Reads a script: its kind, name and watchdog.
pub fn parse(text: &str) -> Result<Script, ScriptError> {
    let code: Vec<&str> = text
        .lines()
        .map(|l| l.split('#').next().unwrap_or("").trim())
        .filter(|l| !l.is_empty())
        .collect();
    let first = *code.first().ok_or(ScriptError::Empty)?;
    let (secondary, head) = if let Some(h) = first.strip_prefix("def ") {
        (false, h)
    } else if let Some(h) = first.strip_prefix("sec ") {
        (true, h)
    } else {
        return Err(ScriptError::NotAProgram(first.to_owned()));
    };
    let name = head
        .split('(')
        .next()
        .map(str::trim)
        .filter(|n| !n.is_empty() && n.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'))
        .ok_or_else(|| ScriptError::NotAProgram(first.to_owned()))?
        .to_owned();
    if code.last() != Some(&"end") {
        return Err(ScriptError::Unterminated(name));
    }
    if secondary {
        return Ok(Script::Secondary(name));
    }
    // The first call with a literal frequency sets the watchdog at start; a call whose
    // frequency is a variable (set later by a command, as in ur_rtde's script) is left to the
    // register interpreter's set-watchdog command.
    let mut watchdog = None;
    for args in code
        .iter()
        .filter_map(|l| l.split_once("rtde_set_watchdog(").map(|(_, args)| args))
    {
        if let Some(w) = watchdog_call(args)? {
            watchdog = Some(w);
            break;
        }
    }
    Ok(Script::Primary(Program { name, watchdog }))
}

/// `"input_int_register_N", frequency, "stop" | "pause" | "ignore")`; `None` when the frequency
/// is not a literal.
fn watchdog_call(args: &str) -> Result<Option<Watchdog>, ScriptError> {
    let bad = || ScriptError::BadWatchdog(args.to_owned());
    let inner = args.split(')').next().ok_or_else(bad)?;
    let parts: Vec<&str> = inner.split(',').map(str::trim).collect();
    let [var, freq, action] = parts.as_slice() else {
        return Err(bad());
    };
    let register = var
        .trim_matches('"')
        .strip_prefix("input_int_register_")
        .and_then(|n| n.parse::<usize>().ok())
        .filter(|&n| n < super::core::REGISTERS)
        .ok_or_else(bad)?;
    let Ok(min_hz) = freq.parse::<f64>() else {
        return Ok(None);
    };
    if !(min_hz.is_finite() && min_hz > 0.0) {
        return Err(bad());
    }
    let stops = match action.trim_matches('"') {
        // "pause" pauses the program: for the arm, the same stop.
        "stop" | "pause" => true,
        "ignore" => false,
        _ => return Err(bad()),
    };
    Ok(Some(Watchdog {
        register,
        min_hz,
        stops,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_primary_program_with_a_watchdog_is_read() {
        let text = "def agile_servo():\n  # comment\n  rtde_set_watchdog(\"input_int_register_0\", 16.7, \"stop\")\n  while True:\n    sync()\n  end\nend\n";
        let Script::Primary(p) = parse(text).unwrap() else {
            panic!("not primary");
        };
        assert_eq!(p.name, "agile_servo");
        let w = p.watchdog.unwrap();
        assert_eq!((w.register, w.min_hz, w.stops), (0, 16.7, true));
    }

    #[test]
    fn text_that_is_not_a_program_is_refused() {
        assert_eq!(parse("  \n"), Err(ScriptError::Empty));
        assert!(matches!(
            parse("movej([0,0,0,0,0,0])"),
            Err(ScriptError::NotAProgram(_))
        ));
        assert_eq!(
            parse("def p():\n  sync()\n"),
            Err(ScriptError::Unterminated("p".into()))
        );
        assert!(matches!(
            parse("def p():\n rtde_set_watchdog(\"speed_slider\", 10, \"stop\")\nend"),
            Err(ScriptError::BadWatchdog(_))
        ));
        // A frequency set at run time is not the start-up watchdog.
        let Ok(Script::Primary(p)) = parse(
            "def p():\n if x == 0:\n  rtde_set_watchdog(\"input_int_register_0\", f, \"stop\")\n end\nend",
        ) else {
            panic!("not primary");
        };
        assert_eq!(p.watchdog, None);
        assert_eq!(
            parse("sec s():\n textmsg(1)\nend"),
            Ok(Script::Secondary("s".into()))
        );
    }
}
