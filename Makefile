# Agile-VLA entry points: `make demo` (the main job) and `make test` (what CI runs).
# Compiled output lives outside the work tree so clones and CI on one machine share it.
export CARGO_TARGET_DIR ?= /var/tmp/agile-vla-target

.PHONY: demo test lint deps onnxruntime venv chromium

demo: onnxruntime
	cargo run --bin agile -- demo --out out/demo

test: deps
	cargo test --workspace --all-targets

lint:
	cargo fmt --all --check
	cargo clippy --workspace --all-targets -- -D warnings

deps: onnxruntime venv chromium

# ONNX Runtime 1.31.1 from the PyPI wheel into third_party/onnxruntime/ (idempotent).
onnxruntime:
	./scripts/fetch-onnxruntime.sh

# Debian chromium + chromium-driver for the labeling page's browser test (idempotent).
chromium:
	./scripts/setup-chromium.sh

# .venv with the Python checkers the tests use (onnx, mcap, rerun-sdk), idempotent.
venv:
	./scripts/setup-venv.sh
