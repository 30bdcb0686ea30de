#!/usr/bin/env bash
# A project-local Python venv (.venv) with the independent checkers the tests use:
# onnx (checker for our exported models), mcap (reader for our session files), rerun-sdk
# (its `rerun rrd verify/print` reads our .rrd dashboards), selenium (drives Debian chromium
# through chromedriver for the labeling page test). Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
REQ=scripts/requirements-test.txt
STAMP=.venv/.requirements.sha256
want=$(sha256sum "$REQ" | cut -d' ' -f1)
if [ -x .venv/bin/python ] && [ "$(cat "$STAMP" 2>/dev/null)" = "$want" ]; then
  echo "venv up to date: .venv"
  exit 0
fi
"$PY" -m venv .venv
.venv/bin/python -m pip install --quiet --disable-pip-version-check -r "$REQ"
echo "$want" > "$STAMP"
echo "venv ready: .venv"
