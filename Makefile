# LiloDriver: `make demo` runs the main job, `make test` runs every test. Both install what they need.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PKGS := $(sort $(wildcard ros2_ws/src/lilo_*/setup.py))
DEMO_DATA := data/demo

.PHONY: venv demo test colcon llm clean

# The venv is rebuilt whenever the pins or a package's setup.py change.
$(VENV)/.stamp: requirements.txt $(PKGS)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r requirements.txt
	$(PY) -m pip install -q --no-deps --no-build-isolation $(foreach p,$(PKGS),-e $(dir $(p)))
	touch $@

venv: $(VENV)/.stamp

demo: venv
	bash scripts/demo.sh

test: venv
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(PY) -m pytest

# Optional: the reasoner's llama.cpp backend (compiles for ~5 min). AMX kernels crash here, so no native build.
llm: venv
	CMAKE_ARGS="-DGGML_NATIVE=OFF" $(PY) -m pip install llama-cpp-python==0.3.36

clean:
	rm -rf $(VENV) build install log
