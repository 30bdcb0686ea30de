//! The URScript program the driver sends to the controller's script port: a command loop over
//! RTDE registers, with the register layout of the open-source ur_rtde control script so the
//! same controller set-up serves both (`input_int_register_0` = command: 0 idle, 11 servoJ,
//! 34 stopJ, 255 end; `input_double_register_0..5` = q, 8 = t, 9 = lookahead, 10 = gain;
//! `output_int_register_0` = 1 ready, 2 done).
//!
//! The RTDE watchdog (`rtde_set_watchdog`) stops the program — and so the arm — when
//! `input_int_register_0` goes unwritten for longer than `periods` control periods.

use agile_shared::rtde::registers::{
    CMD_SERVOJ, CMD_STOPJ, CMD_STOP_SCRIPT, DONE, READY, SERVO_GAIN, SERVO_LOOKAHEAD, SERVO_T,
};

/// The program's name on the controller (`programState` shows it).
pub const NAME: &str = "agile_servo";

/// The program text for a control loop of period `period_s`, whose watchdog allows
/// `periods` missed periods.
pub fn control_program(period_s: f64, periods: f64) -> String {
    // rtde_set_watchdog takes the minimum update frequency (Hz).
    let min_hz = 1.0 / (period_s * periods);
    let q: Vec<String> = (0..6)
        .map(|i| format!("read_input_float_register({i})"))
        .collect();
    format!(
        r#"def {NAME}():
  # Agile-VLA servoJ loop over RTDE registers (ur_rtde register layout).
  textmsg("{NAME}: started")
  rtde_set_watchdog("input_int_register_0", {min_hz:.4}, "stop")
  global servo_q = get_actual_joint_positions()
  global servo_t = {period_s:.6}
  global servo_lookahead = 0.1
  global servo_gain = 300
  global servoing = False
  global servo_thrd = 0
  thread servo_thread():
    while True:
      enter_critical
      q = servo_q
      t = servo_t
      lh = servo_lookahead
      g = servo_gain
      exit_critical
      servoj(q, t=t, lookahead_time=lh, gain=g)
    end
  end
  write_output_integer_register(0, {READY})
  keep_running = True
  while keep_running:
    cmd = read_input_integer_register(0)
    if cmd == {servoj}:
      enter_critical
      servo_q = [{q}]
      servo_t = read_input_float_register({SERVO_T})
      servo_lookahead = read_input_float_register({SERVO_LOOKAHEAD})
      servo_gain = read_input_float_register({SERVO_GAIN})
      exit_critical
      if not servoing:
        servoing = True
        servo_thrd = run servo_thread()
      end
      write_output_integer_register(0, {READY})
    elif cmd == {stopj}:
      if servoing:
        kill servo_thrd
        servoing = False
      end
      stopj(read_input_float_register(0))
      write_output_integer_register(0, {DONE})
    elif cmd == {stop}:
      keep_running = False
    else:
      write_output_integer_register(0, {READY})
    end
    sync()
  end
  if servoing:
    kill servo_thrd
  end
  stopj(4.0)
  textmsg("{NAME}: ended")
end
"#,
        servoj = CMD_SERVOJ,
        stopj = CMD_STOPJ,
        stop = CMD_STOP_SCRIPT,
        q = q.join(", "),
    )
}
