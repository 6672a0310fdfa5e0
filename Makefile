# Two commands do all the set-up on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= out

.PHONY: demo test lint sysdeps bench clean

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

demo: sysdeps $(STAMP)
	mkdir -p $(OUT)
	$(BIN)/workcell demo --out $(OUT)

lint: $(STAMP)
	$(BIN)/ruff check .

test: sysdeps $(STAMP) lint
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python -m benchmarks.run_all

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache
