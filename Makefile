# Two commands on a fresh machine (Python 3.11 and make):
#   make run    - set up .venv, build the FMUs, run the paper's cases through the co-simulated FMUs
#   make test   - the same set-up, then the whole test suite
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
FMUS := build/fmus/Engine.fmu build/fmus/Vehicle.fmu build/fmus/Powertrain.fmu
FMU_INPUTS := $(shell find fmu_src data/paper -name "*.py" -o -name "*.toml") harness/fmu/build.py

.PHONY: run test bench fmus setup clean

run: $(FMUS)
	$(BIN)/hdtc paper

test: $(FMUS)
	$(BIN)/python -m pytest -n 2

bench: $(FMUS)
	$(BIN)/python -m pip install --quiet -c requirements.lock pyinstrument
	$(BIN)/python bench/run_benchmarks.py

setup: $(STAMP)

fmus: $(FMUS)

$(STAMP): pyproject.toml requirements.lock
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "Python 3.11 or newer is needed, found " + sys.version.split()[0])'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c requirements.lock -e '.[test]'
	touch $(STAMP)

$(FMUS) &: $(STAMP) $(FMU_INPUTS)
	$(BIN)/python build_fmu.py --container

clean:
	rm -rf build out .pytest_cache
