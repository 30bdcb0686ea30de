#!/usr/bin/env bash
# What a shadow costs the cell: one simulated edge running tasks back to back (`--auto-task`),
# a recorder, and `agile-station deploy --shadow` of the shipped model under a new version,
# which prints the control loop's deadline misses and the live T_inf over BASELINE_S seconds
# before the push beside those while the shadow ran (FRAMES confident frames). The candidate's
# own T_inf is read back from the recording's `shadow` channel with PyPI `mcap` (the project
# venv). Run after the binaries are built (`cargo build --workspace --bins`).
#
#   scripts/shadow-cost.sh            # BASELINE_S=60 FRAMES=300 PORT=17841
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
bin=${CARGO_TARGET_DIR:-$root/target}/debug
baseline=${BASELINE_S:-60}
frames=${FRAMES:-300}
port=${PORT:-17841}
python=${AGILE_VENV_PYTHON:-$root/.venv/bin/python}
work=$(mktemp -d /tmp/agile-shadow-cost.XXXXXX)
trap 'kill $(jobs -p) 2>/dev/null || true; wait 2>/dev/null || true' EXIT
cat > "$work/station.toml" <<TOML
[zenoh]
connect = ["tcp/127.0.0.1:$port"]
[recorder]
dir = "$work/rec"
[rerun]
mode = "off"
[registry]
dir = "$work/registry"
key_path = "$work/station.ed25519"
TOML
key=$("$bin/agile-station" key --config "$work/station.toml" 2>/dev/null)
cat > "$work/edge.toml" <<TOML
robot_id = "cost-1"
[perception]
model = "$root/models/anchor-base.onnx"
[zenoh]
listen = ["tcp/127.0.0.1:$port"]
[deploy]
trusted_station_keys = ["$key"]
[deploy.shadow]
frames = $frames
max_duration_s = 1800.0
TOML
cp "$root/models/anchor-base.onnx" "$work/candidate.onnx"
"$python" - "$root/models/anchor-base.json" "$work/candidate.json" <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))
m["parent_version"], m["version"] = m["version"], "shadow-cost-1"
json.dump(m, open(sys.argv[2], "w"))
PY
"$bin/agile-edge" run --config "$work/edge.toml" --duration-s 3600 --auto-task \
    >"$work/edge.log" 2>&1 &
"$bin/agile-station" serve --config "$work/station.toml" --duration-s 3600 \
    >"$work/serve.log" 2>&1 &
sleep 10
"$bin/agile-station" deploy --config "$work/station.toml" --model "$work/candidate.onnx" \
    --robot cost-1 --shadow --baseline-s "$baseline" --verdict-timeout-s 1800
kill -INT $(jobs -p) 2>/dev/null || true
wait 2>/dev/null || true
"$python" - "$work/rec" <<'PY'
import glob, json, statistics, sys
from mcap.reader import make_reader
t = []
for f in glob.glob(sys.argv[1] + "/*.mcap"):
    with open(f, "rb") as fh:
        for _, ch, msg in make_reader(fh).iter_messages(topics=["/robot/cost-1/shadow"]):
            t.append(json.loads(msg.data)["candidate_t_inf_us"] / 1000)
t.sort()
if t:
    print(f"candidate T_inf over {len(t)} frames: p50 {statistics.median(t):.1f} ms, "
          f"p99 {t[min(len(t) - 1, int(0.99 * len(t)))]:.1f} ms")
PY
echo "work folder: $work"
