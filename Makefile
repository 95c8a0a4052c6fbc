# agvsmc: every install step lives here and in pyproject.toml.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
OUT    ?= results

.PHONY: reproduce test bench clean

# The virtual environment, rebuilt only when pyproject.toml changes
# (the package is installed in editable mode, so source edits need no reinstall).
$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(VENV)/.installed: pyproject.toml scripts/agvsmc | $(BIN)/python
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[studies]'
	touch $@

$(VENV)/.installed-test: pyproject.toml scripts/agvsmc | $(BIN)/python
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[test]'
	touch $@ $(VENV)/.installed

reproduce: $(VENV)/.installed
	$(BIN)/agvsmc reproduce --out $(OUT)
	$(BIN)/agvsmc tune examples/heavy-vehicle.toml --out $(OUT)/heavy-vehicle

test: $(VENV)/.installed-test
	$(BIN)/ruff check src tests benchmarks scripts/agvsmc
	$(BIN)/mypy
	MPLBACKEND=Agg $(BIN)/python -m pytest -q -m "not slow" -n auto --dist loadfile

bench: $(VENV)/.installed-test
	MPLBACKEND=Agg $(BIN)/python -m pytest -q -m slow
	$(BIN)/python benchmarks/bench_reaching.py
	$(BIN)/python benchmarks/bench_controller.py
	$(BIN)/python benchmarks/bench_batch.py
	$(BIN)/python benchmarks/bench_sensing.py
	$(BIN)/python benchmarks/bench_gym.py
	$(BIN)/python benchmarks/bench_sweep.py
	$(BIN)/python benchmarks/bench_parking.py

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache .hypothesis build src/*.egg-info
