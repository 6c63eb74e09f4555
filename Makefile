# Two entry points: `make demo` and `make test`. Both create .venv when missing.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# torch is pinned in the install step (a CPU build lies on local disk; an unpinned torch pulls CUDA).
TORCH_PIN ?= torch==2.13.0

# Gym-Duckietown (extra `duckietown`, non-commercial licence) pins numpy 1.x, so it gets its own venv
# (docs/envs.md).
DT_VENV := .venv-duckietown
DT_PY := $(DT_VENV)/bin/python
DT_STAMP := $(DT_VENV)/.installed

.PHONY: demo test lint venv duckietown clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip

$(STAMP): $(PY) pyproject.toml
	$(PY) -m pip install -q "$(TORCH_PIN)"
	$(PY) -m pip install -q -e ".[dev,atari,ray,mujoco]" "$(TORCH_PIN)"
	touch $(STAMP)

$(DT_STAMP): pyproject.toml
	$(PYTHON) -m venv $(DT_VENV)
	$(DT_PY) -m pip install -q --upgrade pip
	$(DT_PY) -m pip install -q "$(TORCH_PIN)"
	$(DT_PY) -m pip install -q -e ".[duckietown,dev]" "$(TORCH_PIN)"
	touch $(DT_STAMP)

duckietown: $(DT_STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/ssoc demo --out runs/demo

test: $(STAMP) $(DT_STAMP)
	$(VENV)/bin/ruff check src tests benchmarks
	$(PY) -m pytest -q tests
	$(DT_PY) -m pytest -q -p no:cacheprovider -W ignore::DeprecationWarning tests/test_duckietown.py

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks
	$(VENV)/bin/ruff format --check src tests benchmarks

clean:
	rm -rf $(VENV) $(DT_VENV) runs
