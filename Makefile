# lierl: `make run` runs the quick default sweep and its report, `make test` every test suite,
# `make bench` the benchmarks. Each does its own set-up (`make setup`): the Rust build (honouring
# CARGO_TARGET_DIR), a .venv with the pinned Python dependencies, the orientation wheel and the
# worker package installed into it. A second `make setup` is a quick no-op.

SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := help

PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
TARGET_DIR := $(or $(CARGO_TARGET_DIR),$(CURDIR)/target)
LIERL := $(TARGET_DIR)/debug/lierl
# The demo runs in bfloat16 where AMX multiplies it (~3× faster than float32: ~8 min of sweep on 2 Xeon
# cores). Elsewhere it runs quick.toml's pairs in float32 with 80 minibatches of 512 per training call
# (quick_float32.toml): ~8 min on 2 AVX512-BF16 EPYC cores, where the bfloat16 demo took ~11, and about as
# long on 2 AVX2 cores, where torch emulates bfloat16, slower than float32.
DEMO_BF16 := $(shell grep -qw amx_bf16 /proc/cpuinfo 2>/dev/null && echo yes)
GRID ?= $(if $(DEMO_BF16),experiments/quick.toml,experiments/quick_float32.toml)
# The demo's learning curves: its four representations (another GRID: CURVES= for the report's default).
CURVES ?= --curves tangent,matrix,quat,euler
# The single-node Slurm that the Slurm backend's tests run against (tests/slurm/up.sh).
SLURM_DIR ?= $(HOME)/.cache/lierl/slurm

# A set-up step that says what it cost as it ends: $(TIMED) "what" command args...
TIMED = sh -c 'start=$$(date +%s); "$$@"; rc=$$?; echo "set-up: $$0 took $$(( $$(date +%s) - start )) s"; exit $$rc'

ORIENTATION_SRC := $(shell find python_workers/orientation -type f \( -name '*.rs' -o -name '*.toml' -o -name '*.py' -o -name '*.pyi' \) 2>/dev/null)

.PHONY: help setup build build-bin browser tensorboard run test test-rust test-slurm test-python bench figures clean FORCE

help:
	@echo "make run    - set up, run the quick default sweep ($(GRID)) and write its report to results/figures/"
	@echo "make test   - set up and run every test suite (cargo test incl. a real single-node Slurm, pytest)"
	@echo "make setup  - build lierl, create $(VENV), build and install the orientation wheel"
	@echo "make bench  - run the benchmarks and write their tables under python_workers/benchmarks/results/"
	@echo "make figures - regenerate figures/ from the committed results (what tests/reproduction.rs checks)"

# The Rust build and the venv's downloads side by side (the one mostly compiles, the other mostly
# waits on the network and the disk), then the wheel and the worker, which need the venv.
setup:
	$(MAKE) --no-print-directory -j2 build $(VENV)/.deps
	$(MAKE) --no-print-directory $(VENV)/.lierl-worker

build:
	@$(TIMED) "cargo build (lierl and every test binary)" cargo build --workspace --all-targets

# `make run` and `make figures` need the binary alone, not every test binary (each links polars).
build-bin:
	@$(TIMED) "cargo build (the lierl binary)" cargo build --bin lierl

$(VENV)/.deps: python_workers/requirements.lock
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@$(TIMED) "the venv's Python packages (torch, SB3, MuJoCo, ...)" $(PY) -m pip install --quiet -r python_workers/requirements.lock
	touch $@

# The wheel records the git tree of its sources and whether they had uncommitted changes
# (lierl_orientation.BUILD, for each job's provenance): rebuild it when either changes, e.g. when
# changes it was built with are committed, not only when a source file's mtime moves.
$(VENV)/.orientation-source: FORCE
	@mkdir -p $(VENV); \
	state="$$(git rev-parse HEAD:python_workers/orientation 2>/dev/null) $$(git status --porcelain --untracked-files=no -- python_workers/orientation 2>/dev/null | cksum)"; \
	if [ "$$(cat $@ 2>/dev/null)" != "$$state" ]; then echo "$$state" > $@; fi

FORCE:

$(VENV)/.orientation: $(VENV)/.deps $(ORIENTATION_SRC) Cargo.toml $(VENV)/.orientation-source
	rm -rf $(TARGET_DIR)/wheels
	cd python_workers/orientation && $(TIMED) "the orientation wheel (maturin, release)" $(CURDIR)/$(VENV)/bin/maturin build --release --quiet \
		--interpreter $(CURDIR)/$(PY) --out $(TARGET_DIR)/wheels
	$(PY) -m pip install --quiet --force-reinstall --no-deps $(TARGET_DIR)/wheels/lierl_orientation-*.whl
	touch $@

$(VENV)/.lierl-worker: $(VENV)/.orientation python_workers/pyproject.toml
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e python_workers
	touch $@

run:
	$(MAKE) --no-print-directory -j2 build-bin $(VENV)/.deps
	$(MAKE) --no-print-directory $(VENV)/.lierl-worker
	$(LIERL) run $(GRID) --cores-per-worker 1
	$(LIERL) report $(GRID) --out results/figures $(CURVES)

# Brings up the test Slurm (installing it with apt where it is missing and the machine allows it),
# runs every suite against it, and stops the daemons it started, pass or fail.
test: setup browser tensorboard
	tests/slurm/up.sh $(SLURM_DIR)
	trap 'tests/slurm/down.sh $(SLURM_DIR)' EXIT; \
		env SLURM_CONF=$(SLURM_DIR)/slurm.conf LIERL_SLURM_DIR=$(SLURM_DIR) $(MAKE) --no-print-directory test-rust test-slurm test-python

# TensorBoard event files are opt-in (`lierl run --tensorboard`): their packages, pinned, on request.
tensorboard: $(VENV)/.tensorboard
$(VENV)/.tensorboard: python_workers/requirements-tensorboard.lock $(VENV)/.deps
	$(PY) -m pip install --quiet -r python_workers/requirements-tensorboard.lock
	touch $@

# Headless Chromium for the report page's browser test (tests/index_html.rs): Debian's package, where
# it is missing and the machine allows it (root, apt-get; ~30 s); otherwise the test says why it cannot.
browser:
	@if command -v chromium >/dev/null || command -v chromium-browser >/dev/null || command -v google-chrome >/dev/null; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
		echo "browser: installing chromium (apt-get) for the report page's browser test"; \
		(apt-get install -y --no-install-recommends chromium >/dev/null 2>&1 || \
		 (apt-get update >/dev/null 2>&1 && apt-get install -y --no-install-recommends chromium >/dev/null 2>&1)) || \
		echo "browser: apt-get could not install chromium; tests/index_html.rs will fail and say so"; \
	else echo "browser: no chromium, and not root with apt-get: the browser test says it cannot run"; fi

# The Slurm backend's tests (ignored by a plain `cargo test`), against the cluster tests/slurm/up.sh started.
test-slurm:
	@status=$$(cat $(SLURM_DIR)/status 2>/dev/null || echo "unavailable: tests/slurm/up.sh $(SLURM_DIR) has not run"); \
	if [ "$$status" = ready ]; then \
		echo "Slurm tests: on the test cluster in $(SLURM_DIR)"; \
		env SLURM_CONF=$(SLURM_DIR)/slurm.conf LIERL_SLURM_DIR=$(SLURM_DIR) cargo test --test slurm -- --include-ignored; \
	else echo "Slurm tests: SKIPPED ($$status)"; fi

test-rust:
	cargo test --workspace

test-python:
	$(PY) -m pytest python_workers/tests -q

bench: setup
	# An OPENBLAS_CORETYPE set for old OpenBLAS builds slows the numpy baselines: unset for the bench only.
	env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE $(PY) python_workers/benchmarks/run_all.py

# The committed figures, from exactly what is committed of experiments/results (a running study's
# unfinished jobs are not): every sweep's report, and the comparisons (A:B, B's settings against A's
# in the cells both ran: the precision control, the box-bound tangent scale, TD3, and the same jobs
# again on the AMD EPYC: what a CPU's rounding alone does) once B has committed jobs.
COMPARISONS := study_direct:precision_direct study_direct:study_direct_rel_scale study_direct:study_direct_box_bound study_direct:study_direct_quat_sign study_direct:study_direct_td3 study_direct:study_direct_time_avx2 study_direct_time_avx2:study_direct_time_avx2_rerun
figures: build-bin
	rm -rf $(TARGET_DIR)/committed && mkdir -p $(TARGET_DIR)/committed
	git archive HEAD experiments/results | tar -x -C $(TARGET_DIR)/committed
	$(LIERL) report $(TARGET_DIR)/committed/experiments/results --out figures
	for pair in $(COMPARISONS); do \
		if [ -z "$$(find $(TARGET_DIR)/committed/experiments/results/$${pair##*:} -name DONE -print -quit 2>/dev/null)" ]; then \
			echo "figures: $${pair##*:} has no committed jobs yet; its comparison waits"; continue; fi; \
		$(LIERL) report $(TARGET_DIR)/committed/experiments/results --out figures --compare $${pair%%:*} $${pair##*:} || exit 1; \
	done
	python3 experiments/study_status.py $(LIERL) $(TARGET_DIR)/committed/experiments/results figures REPRODUCTION.md

clean:
	rm -rf $(VENV) results
