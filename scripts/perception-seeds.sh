#!/usr/bin/env bash
# Perception on held-out parts for several seeds (poses, looks, noise): one table row per seed and
# subset, from `perception_eval` (edge/examples/perception_eval.rs) with the edge's defaults.
#
# Usage: scripts/perception-seeds.sh [MODEL=models/anchor-base.onnx] SEED...
#   e.g. scripts/perception-seeds.sh models/anchor-base.onnx 2026 20261220 11 12 13
# Needs: cargo build -p agile-edge --example perception_eval, and ONNX Runtime (make onnxruntime).
set -euo pipefail
cd "$(dirname "$0")/.."
MODEL=${1:?usage: scripts/perception-seeds.sh MODEL SEED...}
shift
[ $# -gt 0 ] || { echo "usage: scripts/perception-seeds.sh MODEL SEED..." >&2; exit 2; }
EVAL=${CARGO_TARGET_DIR:-/var/tmp/agile-vla-target}/debug/examples/perception_eval
export ORT_DYLIB_PATH=${ORT_DYLIB_PATH:-$PWD/third_party/onnxruntime/libonnxruntime.so.1.31.1}
[ -x "$EVAL" ] || { echo "$EVAL missing: cargo build -p agile-edge --example perception_eval" >&2; exit 1; }
echo "| seed | subset | Front/Back | median px | p95 px | p95 px, any tied corner | Back frames > 8 px (at another tied corner) |"
echo "| --- | --- | --- | --- | --- | --- | --- |"
for seed in "$@"; do
  out=$("$EVAL" --model "$MODEL" --frames 300 --seed "$seed")
  for subset in easy hard; do
    row=$(grep -E "^\| $subset \|" <<<"$out")
    far=$(grep -E "^  $subset: right-class frames > 8 px" <<<"$out" |
      sed -E 's/.* ([0-9]+) back \(([0-9]+) of them.*/\1 (\2)/')
    # The tool's row: | subset | frames | acc | median | p95 | median any | p95 any | miss |
    awk -F'|' -v s="$seed" -v f="$far" '{gsub(/ /,"");
      printf "| %s | %s | %s | %s | %s | %s | %s |\n", s, $2, $4, $5, $6, $8, f}' <<<"$row"
  done
done
