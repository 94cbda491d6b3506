# The two commands of the README: `make demo` (set up, build, run the main job on a bundled
# default) and `make test` (set up, then everything CI checks).
CARGO ?= cargo
DEMO_DIR ?= demo-out
BIN := target/release/mpcfolio

.PHONY: setup build demo test lint

setup:
	@bash scripts/setup.sh

build: setup
	$(CARGO) build --release --locked

demo: build
	@mkdir -p $(DEMO_DIR)
	$(BIN) benchmarks list
	$(BIN) data generate --benchmark cartpole-swingup --trajs 100 --steps 200 --seed 100 -o $(DEMO_DIR)/cartpole.npz
	$(BIN) data info $(DEMO_DIR)/cartpole.npz

lint:
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --workspace --all-targets --release --locked -- -D warnings

# Simulation and training code is only meaningful optimised, so tests run in release.
test: setup lint
	$(CARGO) test --workspace --release --locked
