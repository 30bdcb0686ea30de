# Agile-VLA entry points: `make demo` (the main job) and `make test` (what CI runs).
# Compiled output lives outside the work tree so clones and CI on one machine share it.
export CARGO_TARGET_DIR ?= /var/tmp/agile-vla-target

.PHONY: demo test lint

demo:
	cargo run -- sim-show --part 3 --out out/sim-show

test:
	cargo test --workspace --all-targets

lint:
	cargo fmt --all --check
	cargo clippy --workspace --all-targets -- -D warnings
