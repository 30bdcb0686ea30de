"""A foreign Zenoh client (PyPI eclipse-zenoh) on a secured cell: it joins the edge over mutual TLS
with the certificate it is given, counts the robot's state messages for two seconds, then sends
one `open_gripper` command and says whether it was answered. Prints one JSON line.

Usage: zenoh_tls_client.py PORT CA CERT KEY ROBOT
"""

import json
import sys
import time

import zenoh


def main() -> None:
    port, ca, cert, key, robot = sys.argv[1:6]
    conf = zenoh.Config()
    for k, v in [
        ("mode", "peer"),
        ("connect/endpoints", [f"tls/127.0.0.1:{port}"]),
        ("listen/endpoints", []),
        ("scouting/multicast/enabled", False),
        ("transport/link/tls/root_ca_certificate", ca),
        ("transport/link/tls/connect_certificate", cert),
        ("transport/link/tls/connect_private_key", key),
        ("transport/link/tls/enable_mtls", True),
    ]:
        conf.insert_json5(k, json.dumps(v))
    states = 0

    def on_state(_sample: zenoh.Sample) -> None:
        nonlocal states
        states += 1

    with zenoh.open(conf) as session:
        sub = session.declare_subscriber(f"agile/robot/{robot}/state", on_state)
        time.sleep(2.0)
        seen = states
        sub.undeclare()
        # The header's fields sit beside the command (flattened), as every wire message's.
        request = {
            "schema": 1,
            "stamp_ns": 0,
            "seq": 0,
            "command": {"cmd": "open_gripper"},
        }
        answered, detail = None, None
        for reply in session.get(
            f"agile/robot/{robot}/cmd", payload=json.dumps(request), timeout=3.0
        ):
            if reply.ok is not None:
                r = json.loads(reply.ok.payload.to_bytes())
                answered, detail = r["ok"], r["detail"]
            else:
                answered, detail = False, "error: " + reply.err.payload.to_string()
    print(json.dumps({"states": seen, "answered": answered, "detail": detail}))


if __name__ == "__main__":
    main()
