"""Reads a folder of station recordings with PyPI `mcap` (not our reader) and prints, per robot,
the messages per channel (by name, without the /robot/<id>/ prefix), the messages the recorder
found missing from the edge's sequence numbers (the session metadata's gaps), the task outcomes in its `event` channel, and whether every file was
closed (a summary section). One JSON object on stdout.

Usage: check_recordings.py DIR
"""

import glob
import json
import os
import sys

from mcap.reader import make_reader


def main() -> None:
    (folder,) = sys.argv[1:2]
    robots: dict = {}
    for path in sorted(glob.glob(os.path.join(folder, "*.mcap"))):
        with open(path, "rb") as f:
            reader = make_reader(f)
            summary = reader.get_summary()
            robot = None
            gaps = 0
            for md in reader.iter_metadata():
                if md.name == "agile.session":
                    robot = md.metadata.get("robot")
                    # Messages missing from the edge's sequence numbers, per wire topic.
                    gaps = sum(int(v) for k, v in md.metadata.items() if k.startswith("gaps."))
            r = robots.setdefault(
                robot or os.path.basename(path),
                {"files": 0, "closed": 0, "channels": {}, "outcomes": [], "gaps": 0},
            )
            r["files"] += 1
            r["gaps"] += gaps
            r["closed"] += summary is not None
            f.seek(0)
            for _schema, channel, message in make_reader(f).iter_messages():
                # Channels are /robot/<id>/<name>; counted by name.
                name = channel.topic.split("/", 3)[-1]
                c = r["channels"]
                c[name] = c.get(name, 0) + 1
                if name == "event":
                    ev = json.loads(message.data)
                    kind = ev.get("event", {})
                    if kind.get("kind") == "outcome":
                        r["outcomes"].append(kind.get("outcome"))
    print(json.dumps(robots, sort_keys=True))


if __name__ == "__main__":
    main()
