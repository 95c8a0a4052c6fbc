# agvsmc: every install step lives here and in pyproject.toml.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
OUT    ?= results

.PHONY: reproduce test wheel-check bench clean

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

# pytest keeps its rewritten test modules (and Python the package's bytecode) in
# __pycache__ even where the environment says PYTHONDONTWRITEBYTECODE (as container
# images often do): rewriting every test module again costs each worker about 6 s.
test: $(VENV)/.installed-test
	$(BIN)/ruff check src tests benchmarks scripts/agvsmc
	$(BIN)/ruff format --check --quiet src tests benchmarks scripts/agvsmc
	$(BIN)/mypy
	env -u PYTHONDONTWRITEBYTECODE MPLBACKEND=Agg $(BIN)/python -m pytest -q -m "not slow" -n auto --dist loadfile

# The wheel as a user gets it (.ci/run runs this after make test): built without its
# dependencies (from a copy of what goes into it, so that setuptools writes no build/ or
# egg-info here), installed with the core ones only (no extra) in a fresh venv, and run
# from a folder outside the source tree by .ci/wheel-smoke (the copy without the
# bytecode that make test leaves). Its temporary folders are removed.
WHEEL_INPUTS := pyproject.toml README.md LICENSE scripts src

wheel-check:
	@set -eu; start=$$(date +%s); tmp=$$(mktemp -d); \
	trap 'code=$$?; rm -rf "$$tmp"; [ $$code = 0 ] && r=passed || r=FAILED; \
	      echo "wheel-check: $$r in $$(($$(date +%s) - start)) s"' EXIT; \
	mkdir "$$tmp/tree" && cp -R $(WHEEL_INPUTS) "$$tmp/tree"; \
	rm -rf "$$tmp"/tree/src/*.egg-info; find "$$tmp/tree" -name __pycache__ -prune -exec rm -rf {} +; \
	$(PYTHON) -m venv "$$tmp/venv"; \
	pip() { "$$tmp/venv/bin/python" -m pip --quiet --disable-pip-version-check "$$@"; }; \
	pip wheel --no-deps --wheel-dir "$$tmp/dist" "$$tmp/tree"; \
	pip install "$$tmp"/dist/agvsmc-*.whl; \
	.ci/wheel-smoke "$$tmp/venv" "$$tmp/run"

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
	find src tests benchmarks -name __pycache__ -prune -exec rm -rf {} +
