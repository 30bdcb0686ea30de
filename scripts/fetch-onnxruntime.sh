#!/usr/bin/env bash
# Puts ONNX Runtime 1.31.1 (CPU) into third_party/onnxruntime/, from the PyPI wheel
# onnxruntime==1.31.1: the only download, done here and never at build or run time.
# Idempotent: a present library with the pinned sha256 is kept.
# On a Jetson, point ORT_DYLIB_PATH at JetPack's GPU build instead; it wins over this one.
set -euo pipefail
cd "$(dirname "$0")/.."
VERSION=1.31.1
LIB=libonnxruntime.so.$VERSION
SHA256=fc44112fbe06d7d689c57e11d3862031f64711007e4ee020f8eed5185fd2c1d3
DEST=third_party/onnxruntime
PY=${PYTHON:-python3}

have() { [ -f "$DEST/$LIB" ] && echo "$SHA256  $DEST/$LIB" | sha256sum -c --status; }
if have; then
  echo "onnxruntime $VERSION present: $DEST/$LIB"
  exit 0
fi
case "$(uname -m)" in
  x86_64) PLAT=manylinux_2_28_x86_64 ;;
  *) echo "fetch-onnxruntime: this script pins the x86_64 wheel; on $(uname -m) set ORT_DYLIB_PATH to your ONNX Runtime $VERSION" >&2; exit 1 ;;
esac
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$PY" -m pip download --quiet --no-deps --only-binary=:all: --platform "$PLAT" \
  --python-version 3.11 "onnxruntime==$VERSION" -d "$tmp"
mkdir -p "$DEST"
"$PY" - "$tmp" "$DEST" "$LIB" <<'PYEOF'
import glob, sys, zipfile
tmp, dest, lib = sys.argv[1:]
wheel = glob.glob(f"{tmp}/onnxruntime-*.whl")[0]
with zipfile.ZipFile(wheel) as z:
    data = z.read(f"onnxruntime/capi/{lib}")
with open(f"{dest}/{lib}.part", "wb") as f:
    f.write(data)
PYEOF
mv "$DEST/$LIB.part" "$DEST/$LIB"
if ! have; then
  echo "fetch-onnxruntime: $DEST/$LIB does not match the pinned sha256 $SHA256" >&2
  rm -f "$DEST/$LIB"
  exit 1
fi
echo "onnxruntime $VERSION installed: $DEST/$LIB"
