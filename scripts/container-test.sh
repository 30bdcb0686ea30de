#!/usr/bin/env bash
# The deployment, tested for real: builds the router, station and x86 edge images (from the
# binaries this checkout's tests built, on a Debian base made with debootstrap), brings up
# docker/compose.yaml with podman-compose over mutual TLS, checks the router's access policy
# (another cell's certificate cannot command a cell), runs one task on each of two simulated
# cells from the station, stops the stack and reads the station's MCAP recordings
# with PyPI `mcap`. Then the bad cases: a station without its key files (named, bounded
# restarts), a cell whose certificate the router refuses (named in the router's log).
# Lints the Dockerfiles with hadolint first.
#
# Idempotent; run by .ci/run after the test suite. KEEP_STACK=1 leaves the stack and its work
# folder up for inspection. Needs root and Debian's podman, runc,
# podman-compose and debootstrap (installed here when missing): where they cannot be had, it
# says why and exits 0 without testing anything.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-/var/tmp/agile-vla-target}
export AGILE_TOOLS=${AGILE_TOOLS:-/var/tmp/agile-vla-tools}
export CONTAINERS_CONF=$ROOT/docker/podman/containers.conf
ZENOHD_VERSION=1.10.1
PROJECT=agile-vla-ci
t0=$SECONDS
say() { printf '[container-test %4ss] %s\n' $((SECONDS - t0)) "$*"; }

skip() {
  say "SKIPPED: $*"
  exit 0
}

# --- prerequisites -------------------------------------------------------------------------
[ "$(id -u)" -eq 0 ] || skip "needs root (rootless podman is not set up on this machine kind)"
need=()
for tool in podman runc podman-compose debootstrap; do
  command -v "$tool" >/dev/null || need+=("$tool")
done
# Containers find each other by name (the cells and the station dial `router`) through CNI's
# dnsname plugin, which podman only recommends: without it a fresh machine's stack cannot
# resolve the router and every client times out.
[ -x /usr/lib/cni/dnsname ] || need+=("the CNI dnsname plugin")
if [ ${#need[@]} -gt 0 ]; then
  say "installing ${need[*]} from Debian"
  export DEBIAN_FRONTEND=noninteractive
  pkgs=(podman runc podman-compose debootstrap containernetworking-plugins
    golang-github-containernetworking-plugin-dnsname)
  if ! apt-get install -y -q --no-install-recommends "${pkgs[@]}" >/dev/null 2>&1; then
    apt-get update -q >/dev/null 2>&1 || true
    apt-get install -y -q --no-install-recommends "${pkgs[@]}" >/dev/null 2>&1 ||
      skip "could not install ${pkgs[*]} with apt-get"
  fi
fi
podman info >/dev/null 2>&1 || skip "podman is installed but cannot run here: $(podman info 2>&1 | tail -1)"
mkdir -p "$AGILE_TOOLS"

# --- lint ----------------------------------------------------------------------------------
./scripts/setup-venv.sh >/dev/null
.venv/bin/hadolint --no-color docker/*.Dockerfile
say "hadolint: docker/*.Dockerfile clean"

# --- what goes into the images ---------------------------------------------------------------
./scripts/fetch-onnxruntime.sh >/dev/null
# What the test suite built (no-op after `make test`): the binaries CI tested. NO_CARGO=1
# takes the binaries already in $CARGO_TARGET_DIR/debug as they are (iterating on the images).
if [ -z "${NO_CARGO:-}" ]; then
  cargo test --workspace --all-targets --no-run --quiet
fi
ZENOHD=$AGILE_TOOLS/zenohd-$ZENOHD_VERSION/bin/zenohd
if [ ! -x "$ZENOHD" ]; then
  say "building zenohd $ZENOHD_VERSION from crates.io (once per machine)"
  cargo install --quiet --locked zenohd --version "$ZENOHD_VERSION" \
    --root "$AGILE_TOOLS/zenohd-$ZENOHD_VERSION" --target-dir "$CARGO_TARGET_DIR/zenohd"
fi
BASE=$(./scripts/container-base.sh | tail -1)
say "base image $BASE"

WORK=$(mktemp -d /var/tmp/agile-container-test.XXXXXX)
cleanup() {
  if [ -n "${KEEP_STACK:-}" ]; then
    say "KEEP_STACK: left up (project $PROJECT, work folder $WORK)"
    return
  fi
  podman-compose -f docker/compose.yaml -p "$PROJECT" down -v >/dev/null 2>&1 || true
  podman rm -f --ignore "$PROJECT-nokeys" "$PROJECT-rogue" >/dev/null 2>&1 || true
  rm -rf "$WORK"
}
trap cleanup EXIT
cleanup_prior() {
  podman-compose -f docker/compose.yaml -p "$PROJECT" down -v >/dev/null 2>&1 || true
  podman rm -f --ignore "$PROJECT-nokeys" "$PROJECT-rogue" >/dev/null 2>&1 || true
  # `down` leaves the project's network, and one made before the dnsname plugin was
  # installed resolves no names: the stack gets a fresh one.
  podman network rm -f "${PROJECT}_default" >/dev/null 2>&1 || true
}
cleanup_prior

stage() { # stage NAME BIN...
  local dir=$WORK/stage-$1
  shift
  mkdir -p "$dir/bin" "$dir/lib" "$dir/models"
  for b in "$@"; do cp "$b" "$dir/bin/"; done
  cp third_party/onnxruntime/libonnxruntime.so.1.31.1 "$dir/lib/"
  cp models/anchor-base.onnx models/anchor-base.json "$dir/models/"
  echo "$dir"
}
build() { # build IMAGE DOCKERFILE TARGET CONTEXT
  podman build --quiet --format docker --pull=never --build-arg "RUNTIME_IMAGE=$BASE" \
    -f "$2" --target "$3" -t "$1" "$4" >/dev/null
}
build localhost/agile-vla/zenohd:ci docker/zenohd.Dockerfile zenohd-prebuilt "$(stage zenohd "$ZENOHD")"
build localhost/agile-vla/station:ci docker/station.Dockerfile station-prebuilt \
  "$(stage station "$CARGO_TARGET_DIR/debug/agile-station")"
build localhost/agile-vla/edge:ci docker/edge.Dockerfile edge-prebuilt \
  "$(stage edge "$CARGO_TARGET_DIR/debug/agile-edge")"
say "images built: $(podman images --format '{{.Repository}}:{{.Tag}} {{.Size}}' | grep ':ci ' | tr '\n' ';')"

# --- the cell's keys -----------------------------------------------------------------------
STATION=$CARGO_TARGET_DIR/debug/agile-station
KEYS=$WORK/keys
"$STATION" certs init --dir "$KEYS" >/dev/null
"$STATION" certs issue --dir "$KEYS" --router router --san router >/dev/null
"$STATION" certs issue --dir "$KEYS" --station station >/dev/null
for c in cell-1 cell-2; do "$STATION" certs issue --dir "$KEYS" --robot "$c" >/dev/null; done
chown -R 10001:10001 "$KEYS"

# --- the stack -----------------------------------------------------------------------------
PORT=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
export AGILE_KEYS=$KEYS AGILE_ROUTER_PORT=$PORT ZENOH_IMAGE=localhost/agile-vla/zenohd:ci \
  AGILE_STATION_IMAGE=localhost/agile-vla/station:ci AGILE_EDGE_IMAGE=localhost/agile-vla/edge:ci
compose() { podman-compose -f docker/compose.yaml -p "$PROJECT" "$@"; }
ctr() { podman ps -a --filter "label=io.podman.compose.project=$PROJECT" \
  --filter "label=com.docker.compose.service=$1" --format '{{.Names}}' | head -1; }
compose up -d >"$WORK/compose-up.log" 2>&1 || { cat "$WORK/compose-up.log"; exit 1; }
say "stack up: $(podman ps --filter "label=io.podman.compose.project=$PROJECT" --format '{{.Names}}' | tr '\n' ' ')"

fail() {
  say "FAILED: $*"
  for c in $(ctr router) $(ctr station) $(ctr cell-1) $(ctr cell-2) "$PROJECT-nokeys" "$PROJECT-rogue"; do
    podman container exists "$c" || continue
    echo "--- logs of $c"
    podman logs "$c" 2>&1 | grep -v 'ort::logging' | tail -25
  done
  exit 1
}
# Healthy: each cell's liveliness token answers through the router (its image's healthcheck).
for c in cell-1 cell-2; do
  for i in $(seq 1 60); do
    podman healthcheck run "$(ctr "$c")" >/dev/null 2>&1 && break
    [ "$i" -eq 60 ] && fail "$c not healthy after 120 s"
    sleep 2
  done
done
say "both cells healthy (liveliness through the router)"
# The station has joined once its recorder serves (it logs so after subscribing).
for i in $(seq 1 60); do
  # (To a file first: `grep -q` on a pipe exits early, and under pipefail the writer's SIGPIPE
  # fails the pipeline.)
  podman logs "$(ctr station)" >"$WORK/station.log" 2>&1
  grep -q 'station serving' "$WORK/station.log" && break
  [ "$i" -eq 60 ] && fail "the station did not join the router in 60 s"
  sleep 1
done
# A new client in the station's container (its own session, the station's certificate). One
# CI run saw its 30 s connect window pass without reaching the router while the cells were
# connected; retried twice, each failure printed.
for i in 1 2 3; do
  podman exec "$(ctr station)" agile-station status --config /etc/agile/station.toml \
    --listen-s 2 >"$WORK/status.txt" 2>&1 && break
  say "status attempt $i failed: $(tail -1 "$WORK/status.txt")"
  [ "$i" -eq 3 ] && fail "agile-station status in the station container never reached the router"
done
cat "$WORK/status.txt"
grep -q '^cell-1 ' "$WORK/status.txt" && grep -q '^cell-2 ' "$WORK/status.txt" ||
  fail "agile-station status in the station container does not list both cells"

# Another cell's valid certificate cannot command through the router (its access policy):
# the station's image with cell-2's key as its own asks cell-1 for a task, and nobody answers.
podman run --rm --no-healthcheck --network "${PROJECT}_default" \
  -v "$ROOT/docker/config/station.toml:/etc/agile/station.toml:ro" \
  -v "$KEYS/ca.pem:/etc/agile/keys/ca.pem:ro" \
  -v "$KEYS/cell-2.pem:/etc/agile/keys/node.pem:ro" \
  -v "$KEYS/cell-2.key:/etc/agile/keys/node.key:ro" localhost/agile-vla/station:ci \
  task --config /etc/agile/station.toml --robot cell-1 --part did-003 --wait-s 0 \
  >"$WORK/cross.txt" 2>&1 && fail "cell-2's certificate commanded cell-1: $(cat "$WORK/cross.txt")"
grep -q 'no reply on agile/robot/cell-1/cmd' "$WORK/cross.txt" ||
  fail "cell-2 commanding cell-1 did not end in no reply: $(cat "$WORK/cross.txt")"
say "cell-2's certificate cannot command cell-1 through the router"

# One task per cell, commanded by the station, both at once.
pids=()
for c in cell-1 cell-2; do
  podman exec "$(ctr station)" agile-station task --config /etc/agile/station.toml \
    --robot "$c" --part did-003 --wait-s 150 >"$WORK/task-$c.txt" 2>&1 &
  pids+=($!)
done
for i in 0 1; do
  wait "${pids[$i]}" || true
done
for c in cell-1 cell-2; do
  cat "$WORK/task-$c.txt"
  grep -q "ended: " "$WORK/task-$c.txt" || fail "no outcome of the task on $c"
done

# Stopping the stack closes the station's recordings (SIGTERM, then the summary is written).
compose stop >/dev/null 2>&1
VOL=$(podman volume inspect "${PROJECT}_station-data" --format '{{.Mountpoint}}')
.venv/bin/python tests/python/check_recordings.py "$VOL/recordings" | tee "$WORK/recordings.json"
.venv/bin/python - "$WORK/recordings.json" <<'PYEOF'
import json, sys
rec = json.load(open(sys.argv[1]))
for cell in ("cell-1", "cell-2"):
    r = rec.get(cell)
    assert r, f"no recording of {cell}: {sorted(rec)}"
    assert r["closed"] == r["files"], f"{cell}: {r['files'] - r['closed']} file(s) not closed"
    ch = r["channels"]
    for topic, least in (("state", 500), ("anchor", 50), ("event", 3), ("metrics", 5)):
        assert ch.get(topic, 0) >= least, f"{cell}: {ch.get(topic, 0)} {topic} messages (want >= {least})"
    assert len(r["outcomes"]) >= 1, f"{cell}: no task outcome recorded"
    assert r["gaps"] == 0, f"{cell}: {r['gaps']} messages lost between the edge and the recording"
print("recordings: both cells' sessions closed, none lost, with state, anchors, events, metrics and an outcome")
PYEOF
compose down -v >/dev/null 2>&1
say "stack: two cells tasked from the station through the router; MCAP read by PyPI mcap"

# --- bad input: a station without its keys -------------------------------------------------
mkdir -p "$WORK/no-keys"
podman run -d --name "$PROJECT-nokeys" --restart on-failure:3 \
  -v "$ROOT/docker/config/station.toml:/etc/agile/station.toml:ro" \
  -v "$WORK/no-keys:/etc/agile/keys:ro" localhost/agile-vla/station:ci >/dev/null
for i in $(seq 1 60); do
  [ "$(podman inspect -f '{{.State.Status}}' "$PROJECT-nokeys")" = exited ] &&
    [ "$(podman inspect -f '{{.RestartCount}}' "$PROJECT-nokeys")" -ge 3 ] && break
  [ "$i" -eq 60 ] && fail "the station without keys did not stop after its bounded restarts"
  sleep 1
done
podman logs "$PROJECT-nokeys" >"$WORK/nokeys.log" 2>&1
tail -1 "$WORK/nokeys.log"
grep -q '\[zenoh.tls\] ca /etc/agile/keys/ca.pem: cannot be read' "$WORK/nokeys.log" ||
  fail "the station without keys did not name the missing file"
say "no keys: named, $(podman inspect -f '{{.RestartCount}}' "$PROJECT-nokeys") restarts, then stopped"

# --- bad input: a cell whose certificate the router refuses --------------------------------
ROGUE=$WORK/rogue
"$STATION" certs init --dir "$ROGUE" --name rogue-ca >/dev/null
"$STATION" certs issue --dir "$ROGUE" --robot cell-9 >/dev/null
cp "$KEYS/ca.pem" "$ROGUE/cell-ca.pem"
chown -R 10001:10001 "$ROGUE"
compose up -d router >/dev/null 2>&1
podman run -d --name "$PROJECT-rogue" --network "${PROJECT}_default" \
  -v "$ROOT/docker/config/edge.toml:/etc/agile/edge.toml:ro" \
  -v "$ROGUE/cell-ca.pem:/etc/agile/keys/ca.pem:ro" \
  -v "$ROGUE/cell-9.pem:/etc/agile/keys/node.pem:ro" \
  -v "$ROGUE/cell-9.key:/etc/agile/keys/node.key:ro" localhost/agile-vla/edge:ci \
  run --config /etc/agile/edge.toml --set robot_id=cell-9 --set zenoh.connect_timeout_s=5 >/dev/null
podman wait "$PROJECT-rogue" >/dev/null || true
rc=$(podman inspect -f '{{.State.ExitCode}}' "$PROJECT-rogue")
podman logs "$PROJECT-rogue" 2>&1 | tail -1
[ "$rc" -ne 0 ] || fail "the rogue cell joined (exit 0)"
podman logs "$(ctr router)" >"$WORK/router.log" 2>&1
grep -iE 'UnknownIssuer|certificate|tls' "$WORK/router.log" | tail -2
grep -qiE 'UnknownIssuer|BadCertificate|invalid peer certificate' "$WORK/router.log" ||
  fail "the router's log does not name the refused certificate"
say "rogue cell: refused by the router (named in its log), the cell exited $rc"
say "PASSED in $((SECONDS - t0)) s"
