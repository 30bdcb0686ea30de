"""ur_rtde (SDU's C++ RTDE client, PyPI ur-rtde) against the simulated controller.

Usage: ur_rtde_client.py HOST
Prints one JSON object with what the foreign client saw. The Rust test asserts on it.
"""
import json
import sys
import time

import rtde_control
import rtde_io
import rtde_receive

host = sys.argv[1]
out = {}

# Receive interface, default recipe: every field ur_rtde asks a 5.11 controller for.
r = rtde_receive.RTDEReceiveInterface(host)
t0 = r.getTimestamp()
q0 = r.getActualQ()
stamps = []
for _ in range(200):
    stamps.append(r.getTimestamp())
    time.sleep(0.001)
out["receive"] = {
    "q0": q0,
    "timestamp_advance_s": stamps[-1] - t0,
    "robot_mode": r.getRobotMode(),
    "safety_mode": r.getSafetyMode(),
    "runtime_state": r.getRuntimeState(),
    "tcp_pose": r.getActualTCPPose(),
}

# I/O interface: input registers through its own recipes (18..22 lower range).
io = rtde_io.RTDEIOInterface(host)
io.setInputIntRegister(18, 4242)
io.setInputDoubleRegister(18, 2.5)
time.sleep(0.05)
io.disconnect()

# Control interface: uploads its script, then servoJ at 500 Hz for 1 s on joint 0.
c = rtde_control.RTDEControlInterface(host)
out["control_connected"] = c.isConnected()
q = list(q0)
target = list(q0)
dt = 0.002
# A 1 s ramp, then 0.5 s holding its end (the servo's lookahead lags a moving target).
for i in range(750):
    t_start = c.initPeriod()
    target[0] = q0[0] + 0.1 * min(i + 1, 500) / 500.0
    c.servoJ(target, 0.0, 0.0, dt, 0.1, 300)
    c.waitPeriod(t_start)
out["servo"] = {"target_0": target[0], "actual_0": r.getActualQ()[0]}
c.servoStop()
c.stopScript()
c.disconnect()
time.sleep(0.2)
out["after_stop_runtime_state"] = r.getRuntimeState()
r.disconnect()
print(json.dumps(out))
