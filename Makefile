# Set-up and everyday commands. `make test` and `make train` work on a fresh machine.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: train test test-reliability lint bench-sim bench-train clean reference toolchain firmware flash bench-firmware

# torch first and pinned: this release is on the machine's disk as a CPU build,
# a bare `torch` resolved by pip would pull a multi-GB CUDA build.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

# The main job: TD3 on the default config (seed_rip), run dir under outputs/.
train: $(STAMP)
	$(BIN)/rip-train

# The shipped reference policy (INTERFACES.md): TD3 on the default config (plant=seed_rip), seeds 0-3 in one
# process (REFERENCE_SEED=S REFERENCE_SEEDS=K: seeds S..S+K-1), trained into export/reference/training_run (its config, logs
# and actors are shipped, last.pt is not); the actor to ship chosen among every seed's best.pt, final actor and their
# weight average on resets no training evaluated (benchmarks/select_reference.py, docs/evaluation.md); that
# actor refined on the swing-ups a search rescues where it fails (benchmarks/distil_rescues.py: distilled.pt)
# and the selection run again with it as a fourth candidate; the winner exported to export/reference/ (ONNX, int8, C, manifest with parity and closed-loop checks), then
# evaluated by rip-eval under each condition of the goals (the README's table) and flown through the int8
# firmware in QEMU on the realistic model. env.compile_dynamics only makes the env step faster.
# `make reference REFERENCE_PLANT=qube_servo2`: the same flow for that plant into export/reference_qube_servo2/,
# without the distillation (it flies the run's plant, but its search and students were tuned and measured on
# seed_rip only).
REFERENCE_PLANT := seed_rip
REFERENCE_DIR := export/reference$(if $(filter-out seed_rip,$(REFERENCE_PLANT)),_$(REFERENCE_PLANT))
REFERENCE_RUN := $(REFERENCE_DIR)/training_run
REFERENCE_SEED := 0
REFERENCE_SEEDS := 4
SELECTED = $$($(BIN)/python benchmarks/select_reference.py $(REFERENCE_RUN) --selected)
reference: $(STAMP) toolchain
	$(BIN)/rip-train plant=$(REFERENCE_PLANT) seed=$(REFERENCE_SEED) env.compile_dynamics=true \
		train.vectorized_seeds=$(REFERENCE_SEEDS) hydra.run.dir=$(REFERENCE_RUN)
	$(BIN)/python benchmarks/select_reference.py $(REFERENCE_RUN)
ifeq ($(REFERENCE_PLANT),seed_rip)
	$(BIN)/python benchmarks/distil_rescues.py --path $(SELECTED)
	$(BIN)/python benchmarks/select_reference.py $(REFERENCE_RUN)
endif
	$(BIN)/rip-export checkpoint=$(SELECTED) out=$(REFERENCE_DIR)
	$(BIN)/rip-eval plant=$(REFERENCE_PLANT) policy=onnx path=$(REFERENCE_DIR)/actor.onnx \
		hydra.run.dir=$(REFERENCE_DIR)/eval/onnx
	$(BIN)/rip-eval plant=$(REFERENCE_PLANT) policy=c path=$(REFERENCE_DIR)/rip_policy_q8.c plots.animation=false \
		hydra.run.dir=$(REFERENCE_DIR)/eval/c_q8
	$(BIN)/python benchmarks/conditions.py --policy onnx --path $(REFERENCE_DIR)/actor.onnx \
		--plant $(REFERENCE_PLANT) --update $(REFERENCE_DIR)/README.md
	$(BIN)/rip-hil --env sim2real --episodes 20 --precision q8 --policy-dir $(REFERENCE_DIR) \
		--out $(REFERENCE_DIR)/eval/hil_q8_sim2real plant=$(REFERENCE_PLANT)

lint: $(STAMP)
	$(BIN)/ruff check rip_torchrl tests benchmarks examples
	$(BIN)/ruff format --check rip_torchrl tests benchmarks examples

# One pytest-xdist worker per physical core (two here): the tests are single-threaded; a firmware build takes a lock.
test: $(STAMP) toolchain lint
	$(BIN)/python -m pytest -q -n auto

# The slow probes of issue 21 (bad inputs per CLI, kill-and-resume): outside make test.
test-reliability: $(STAMP) toolchain
	$(BIN)/python -m pytest -q -m reliability tests/reliability

# Cross-compiler, newlib, QEMU and the flashing tools (OpenOCD from Debian, pyOCD from PyPI into the venv) for
# the firmware, rip-flash and their tests; installed only when missing (CI runs as root).
toolchain: $(STAMP)
	@if command -v arm-none-eabi-gcc >/dev/null && command -v qemu-system-arm >/dev/null \
		&& command -v openocd >/dev/null; then :; else \
		apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
			gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm openocd; fi
	@test -x $(BIN)/pyocd || $(BIN)/pip install --quiet pyocd

# Firmware images for QEMU and the STM32F4 board, both policy precisions; prints flash/RAM, fails above budget.
firmware: $(STAMP) toolchain
	$(MAKE) -C firmware PYTHON=$(abspath $(BIN)/python) all
	$(MAKE) -C firmware PYTHON=$(abspath $(BIN)/python) PRECISION=q8 all

# Flash/RAM per image and instructions per control step on the Cortex-M4 under QEMU (docs/firmware.md).
bench-firmware: $(STAMP) toolchain
	$(BIN)/python benchmarks/bench_firmware.py --update BENCHMARKS.md

# Build and flash the board (FLASH_ARGS="--tool pyocd", "--dry-run", "--target qemu", ...; see docs/firmware.md).
flash: $(STAMP) toolchain
	$(BIN)/rip-flash $(FLASH_ARGS)

bench-sim: $(STAMP)
	$(BIN)/python benchmarks/bench_sim.py --update BENCHMARKS.md

# ~1 h: TD3 on 3 seeds, DDPG and SAC to 100k frames, then throughput against Stable-Baselines3.
bench-train: $(STAMP)
	$(BIN)/python benchmarks/bench_train.py all --update BENCHMARKS.md

clean:
	rm -rf $(VENV) outputs multirun .pytest_cache .ruff_cache
