# Two entry points, each sets everything up on a fresh machine (Python >= 3.10 with venv, a C compiler):
#   make run    build the plant FMU and run the default job
#   make test   run the whole test suite
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
OUT    ?= out

.PHONY: run test bench clean

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 10))' || { echo "smarobot needs Python >= 3.10 (found $$($(PYTHON) --version 2>&1))"; exit 1; }
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV) || { echo "python3 -m venv failed: install your distribution's venv package (e.g. python3-venv)"; exit 1; }
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	@touch $@

run: $(STAMP)
	$(BIN)/smarobot export -o build/SoftRobot.fmu
	$(BIN)/smarobot figure stiffness --fmu build/SoftRobot.fmu -o $(OUT)
	$(BIN)/smarobot run scenarios/fig09_step_stiffness.toml -o $(OUT)

test: $(STAMP)
	$(BIN)/python -m pytest -q -n auto --dist worksteal   # one worker per core (pytest-xdist)

bench: $(STAMP)
	$(BIN)/python bench/bench_step.py
	$(BIN)/python bench/bench_cosim.py
	$(BIN)/python bench/bench_loop_fmu.py
	$(BIN)/python bench/bench_tolerance.py
	$(BIN)/python bench/bench_integrator.py
	$(BIN)/python bench/bench_accuracy.py
	$(BIN)/python bench/bench_sweep.py

clean:
	rm -rf build $(OUT) .pytest_cache
