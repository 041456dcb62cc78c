# The two Quickstart commands (README): `make reproduce` and `make test`. Each sets up .venv
# from pyproject.toml on a fresh machine first.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: reproduce test lint bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

reproduce: $(STAMP)
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(BIN)/memetic-mj train rl --backend kinematic --runs 100 --trials 1000 --seed 0 --out results/kinematic/rl

test: $(STAMP)
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check memetic_mj tests benchmarks

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_kinematic.py

clean:
	rm -rf $(VENV)
