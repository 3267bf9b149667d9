# One environment for everything: .venv, created on first use.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= out

.PHONY: demo test bench lint clean

# The jps extra is installed without JuPedSim's viewer (PySide6, VTK, ~1.2 GB): its
# packages, then jupedsim with --no-deps (the simulation does not need the viewer).
$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "need $(PYTHON) (set PYTHON=...)"; exit 1; }
	test -d $(VENV) || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,eval,web,ros]' 'shapely>=2' 'deprecated>=1.2'
	$(BIN)/python -m pip install --quiet --no-deps 'jupedsim>=1.2'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/aislemind demo -o $(OUT)/demo

# The suite runs in JOBS processes (pytest-xdist, a file to a process so that module fixtures
# are built once); the tests marked serial measure rates or latency and run alone after it.
JOBS ?= 2
test: $(STAMP)
	$(BIN)/python -m pytest -q -n $(JOBS) --dist loadfile -m "not serial"
	$(BIN)/python -m pytest -q -m serial

bench: $(STAMP)
	$(BIN)/python benchmarks/run.py --output benchmarks/results.md

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/python -m mypy

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache
