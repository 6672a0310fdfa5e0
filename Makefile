# Two commands do all the set-up on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= out

.PHONY: demo test test-fast lint sysdeps bench clean

# check_urdf (Debian liburdfdom-tools) validates the URDF the way ROS does; install it when missing.
sysdeps:
	@command -v check_urdf >/dev/null 2>&1 || { \
	  echo "installing liburdfdom-tools (check_urdf)"; \
	  (apt-get update -qq && apt-get install -y -qq liburdfdom-tools >/dev/null) || \
	  echo "warning: could not install liburdfdom-tools; 'workcell urdf check' will report check_urdf missing"; }

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	# torch first, pinned: this takes the CPU build from local disk; a looser specifier pulls CUDA.
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $(STAMP)

# The main job: an apple and a citrus episode, headless, each with its JSON, an overview picture, the
# annotated camera picture and a video of the arm at work; the summary tables go to the terminal.
demo: sysdeps $(STAMP)
	mkdir -p $(OUT)
	for s in apple citrus; do \
	  $(BIN)/workcell scene $$s --seed 0 --json $(OUT)/$$s-scene.json --image $(OUT)/$$s-scene.png && \
	  $(BIN)/workcell perceive $$s --seed 0 --json $(OUT)/$$s-perceive.json --image $(OUT)/$$s-perceive.png && \
	  $(BIN)/workcell run $$s --seed 0 --json $(OUT)/$$s-run.json --video $(OUT)/$$s.mp4 || exit $$?; \
	done
	@echo "demo outputs in $(OUT)/: *-run.json, *-scene.png, *-perceive.png, *.mp4"

lint: $(STAMP)
	$(BIN)/ruff check .

# The full suite, slow simulation tests included: what CI runs (.ci/run).
test: sysdeps $(STAMP) lint
	$(BIN)/python -m pytest -q

# The edit loop: everything but the tests marked slow (full scenes running episodes or grasps).
test-fast: sysdeps $(STAMP) lint
	$(BIN)/python -m pytest -q -m "not slow"

# Throughput benchmarks (minutes to an hour): episodes over seeds with 2 workers, a report per scenario.
bench: $(STAMP)
	mkdir -p $(OUT)
	for s in apple citrus; do \
	  $(BIN)/workcell bench $$s --episodes 4 --workers 2 --db $(OUT)/$$s-bench.sqlite --report $(OUT)/$$s-report \
	    --json $(OUT)/$$s-bench.json || exit $$?; \
	done

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache
