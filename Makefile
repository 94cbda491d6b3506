# The two commands of the README: `make demo` (set up, build, run the main job on a bundled
# default) and `make test` (set up, then everything CI checks).
CARGO ?= cargo
DEMO_DIR ?= demo-out
BIN := target/release/mpcfolio

.PHONY: setup assets build demo test lint fuzz python-test

setup:
	@bash scripts/setup.sh

assets:
	@bash scripts/fetch-gym-assets.sh

build: setup
	$(CARGO) build --release --locked

demo: build
	@mkdir -p $(DEMO_DIR)
	$(BIN) benchmarks list
	$(BIN) data generate --benchmark cartpole-swingup --trajs 100 --steps 200 --seed 100 -o $(DEMO_DIR)/cartpole.npz
	$(BIN) data generate --benchmark cartpole-swingup --trajs 20 --steps 200 --seed 200 -o $(DEMO_DIR)/cartpole-test.npz
	$(BIN) data info $(DEMO_DIR)/cartpole.npz
	$(BIN) tune model --data $(DEMO_DIR)/cartpole.npz --iters 20 --jobs 2 --timeout 120 --seed 0 \
		--out $(DEMO_DIR)/tune-$$(date +%Y%m%d-%H%M%S)
	$(BIN) model eval --model $$(ls -d $(DEMO_DIR)/tune-* | tail -1) --data $(DEMO_DIR)/cartpole-test.npz
	# The paper's fixed iLQR and cost, planning with the tuned model, scored on the true dynamics.
	$(BIN) control eval --controller examples/controllers/cartpole-paper-ilqr.json \
		--model $$(ls -d $(DEMO_DIR)/tune-* | tail -1) -o $(DEMO_DIR)/paper-ilqr.npz
	# A tuned controller: model, cost weights and optimizer together, warm-started from the
	# paper's iLQR settings, then its closed-loop score.
	$(BIN) tune control --benchmark cartpole-swingup --data $(DEMO_DIR)/cartpole.npz --iters 10 \
		--surrogate-iters 5 --models mlp,sindy --surrogate-models mlp,sindy --optimizers ilqr,mppi \
		--warm-start examples/warm-starts/cartpole-swingup-control.json \
		--jobs 2 --timeout 200 --seed 0 --out $(DEMO_DIR)/control-$$(date +%Y%m%d-%H%M%S)
	$(BIN) control eval --controller $$(ls -d $(DEMO_DIR)/control-* | tail -1)

lint:
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --workspace --all-targets --release --locked -- -D warnings

# Simulation and training code is only meaningful optimised, so tests run in release.
test: setup lint
	$(CARGO) test --workspace --release --locked
	@bash scripts/python-test.sh

# The Python package alone: built into a venv and its pytest suite run (needs the release
# binary, which `cargo test --release` or `make build` makes).
python-test:
	@bash scripts/python-test.sh

# Long: every parser harness for FUZZ_SECONDS (default 600) each; not part of `make test`.
fuzz:
	@bash scripts/fuzz.sh
