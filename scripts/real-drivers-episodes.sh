#!/usr/bin/env bash
# Closed-loop episodes through the real drivers. For each episode `agile sim-serve` sets the
# simulated cell up as episode i of the in-process `episodes` example with the same --seed (the
# same part, start pose and lighting), `agile-edge run` (backend.kind = "real") runs one task on
# it over RTDE, the Robotiq URCap socket and the Zenoh camera, in real time, as separate
# processes; then the simulator's judge (the same fixed criteria) gives the verdict.
#
# Usage: scripts/real-drivers-episodes.sh [EPISODES=20] [SEED=1] [OUT=out/real-drivers]
# Needs: cargo build --workspace --bins (agile, agile-edge) and ONNX Runtime (make onnxruntime).
# Uses UR's ports on 127.0.0.1 and Zenoh ports 7450/7460: one run at a time.
set -uo pipefail
cd "$(dirname "$0")/.."
N=${1:-20}
SEED=${2:-1}
OUT=${3:-out/real-drivers}
BIN=${CARGO_TARGET_DIR:-/var/tmp/agile-vla-target}/debug
export ORT_DYLIB_PATH=${ORT_DYLIB_PATH:-$PWD/third_party/onnxruntime/libonnxruntime.so.1.31.1}
CONFIG=${CONFIG:-configs/edge-sim-serve.toml} # another edge config: CONFIG=path
GOAL="0.45 0.0" # configs/edge.toml task.goal_xy_m
mkdir -p "$OUT"

# One dashboard command, its one-line answer.
dash() {
  exec 3<>/dev/tcp/127.0.0.1/29999 || return 1
  local greeting line
  read -r greeting <&3
  echo "$1" >&3
  read -r line <&3
  exec 3>&-
  echo "$line"
}

: >"$OUT/verdicts.txt"
for i in $(seq 0 $((N - 1))); do
  "$BIN/agile" sim-serve --seed "$SEED" --episode "$i" --unlock-delay-s 0 --duration-s 150 \
    >"$OUT/serve-$i.log" 2>&1 &
  serve=$!
  for _ in $(seq 100); do dash "sim part" >/dev/null 2>&1 && break; sleep 0.1; done
  start=$(dash "sim part")
  part=$(awk '{print $2}' <<<"$start")
  t0=$SECONDS
  "$BIN/agile-edge" run --config "$CONFIG" --auto-task --part "$part" --max-tasks 1 \
    --duration-s 120 --report "$OUT/edge-$i.json" >"$OUT/edge-$i.log" 2>&1
  rc=$?
  verdict=$(dash "sim judge $GOAL")
  end=$(dash "sim part")
  kill "$serve" 2>/dev/null
  wait "$serve" 2>/dev/null
  steal=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['stalls']['steal_ms'])" \
    "$OUT/edge-$i.json" 2>/dev/null)
  faults=$(sed 's/\x1b\[[0-9;]*m//g' "$OUT/edge-$i.log" | grep -o 'fault [a-z_]*' | sort -u | tr '\n' ' ')
  line="$i | start: ${start#part } | end: ${end#part } | ${verdict#judge } | edge rc $rc, $((SECONDS - t0)) s wall, steal ${steal:-?} ms, ${faults:-no faults}"
  echo "$line" | tee -a "$OUT/verdicts.txt"
done
echo "successes: $(grep -c '| success ' "$OUT/verdicts.txt") of $N (seed $SEED); verdicts in $OUT/verdicts.txt"
