"""pymodbus (an independent Modbus implementation) as the 2F-85's master, over RTU framing on
the simulated controller's tool bridge: reset, activate, close to position 128.

Usage: robotiq_modbus_client.py HOST PORT
Prints one JSON object; the Rust test asserts on it.
"""
import json
import sys
import time

from pymodbus import FramerType
from pymodbus.client import ModbusTcpClient

host, port = sys.argv[1], int(sys.argv[2])
c = ModbusTcpClient(host, port=port, framer=FramerType.RTU, timeout=2)
assert c.connect(), "connect"
out = {}


def status():
    rr = c.read_input_registers(0x07D0, count=3, slave=9)
    assert not rr.isError(), rr
    r = rr.registers
    return {"sta": (r[0] >> 12) & 3, "act": (r[0] >> 8) & 1, "obj": (r[0] >> 14) & 3,
            "flt": (r[1] >> 8) & 0x0F, "gpr": r[1] & 0xFF, "po": r[2] >> 8}


wr = c.write_registers(0x03E8, [0, 0, 0], slave=9)
assert not wr.isError(), wr
out["after_reset"] = status()
c.write_registers(0x03E8, [0x0100, 0, 0], slave=9)
t0 = time.time()
while status()["sta"] != 3 and time.time() - t0 < 5:
    time.sleep(0.05)
out["activation_s"] = time.time() - t0
out["activated"] = status()
# rACT + rGTO, rPR = 128, rSP = rFR = 255.
c.write_registers(0x03E8, [0x0900, 0x0080, 0xFFFF], slave=9)
t0 = time.time()
while status()["obj"] == 0 and time.time() - t0 < 5:
    time.sleep(0.02)
out["moved"] = status()
# An address outside the gripper's registers is an exception.
bad = c.read_input_registers(0x0100, count=1, slave=9)
out["bad_address_exception"] = getattr(bad, "exception_code", None)
c.close()
print(json.dumps(out))
