# Two commands on a fresh Debian machine with Python 3.11:  make demo   /   make test
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
APT_PKGS := libegl1 libegl-mesa0 libgl1-mesa-dri xvfb libportaudio2 pulseaudio pulseaudio-utils \
            libasound2-plugins liblo-tools blender python3-numpy
STAMP := $(VENV)/.installed

.PHONY: demo test test-fast lint bench train results setup system clean

setup: system $(STAMP)

system:
	@missing=""; for p in $(APT_PKGS); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing system packages:$$missing"; \
	  SUDO=""; [ "$$(id -u)" = 0 ] || SUDO=sudo; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq --no-install-recommends $$missing; \
	fi
	@command -v npm >/dev/null 2>&1 || { SUDO=""; [ "$$(id -u)" = 0 ] || SUDO=sudo; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq --no-install-recommends nodejs npm; }
	@[ -d .cache/npm/node_modules/gltf-validator ] || npm install --silent --no-audit --no-fund --prefix .cache/npm gltf-validator  # tests/test_export.py

$(BIN)/python:
	$(PY) -m venv $(VENV)

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q torch==2.13.0
	CFLAGS="-O2 -Wno-error=incompatible-pointer-types" $(BIN)/pip install -q "aubio>=0.4.9"
	$(BIN)/pip install -q -e ".[dev]"
	$(BIN)/python -c "import livedance.model.faststep as f; f.warm_up()"  # compile the model step once
	touch $(STAMP)

demo: setup
	$(BIN)/livedance demo

# Two pytest-xdist workers, one test file each at a time (tests/conftest.py groups them, and the
# files that start an X server together); most slow tests wait on real time (live audio, sound
# servers), so the other worker's tests run meanwhile. PYTEST_WORKERS=0 runs in one process.
PYTEST_WORKERS ?= 2
PYTEST_PAR := $(if $(filter 0,$(PYTEST_WORKERS)),,-n $(PYTEST_WORKERS) --dist loadgroup)

test: setup
	$(BIN)/python -m pytest -q $(PYTEST_PAR)

test-fast: setup  # everything but the tests marked slow (training, long streams, real consumers)
	$(BIN)/python -m pytest -q $(PYTEST_PAR) -m "not slow"

lint: setup
	$(BIN)/ruff check livedance tests benchmarks models
	$(BIN)/ruff format --check livedance tests benchmarks models

bench: setup
	$(BIN)/python benchmarks/run_all.py

train: setup
	$(BIN)/livedance train --data ../shared/data/dwm --arch lstm-sa --config configs/lstm-sa-sampling.toml --out models/lstm-sa-sampling-dwm23.pt

results: setup
	$(BIN)/livedance eval --results docs/results.md --data ../shared/data/dwm

clean:
	rm -rf $(VENV) build *.egg-info
