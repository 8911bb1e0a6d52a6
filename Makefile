# seanav_jax: `make train` sets up .venv if missing, then trains; `make test` runs the suite.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
ARGS   ?=
# With an NVIDIA driver present, the venv gets JAX's CUDA build too (the `cuda` extra).
EXTRAS ?= $(shell command -v nvidia-smi >/dev/null 2>&1 && echo test,cuda || echo test)

.PHONY: install train test evaluate bench clean

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[$(EXTRAS)]'
	touch $@

install: $(VENV)/.installed

# Trains the paper preset on a GPU, or says so and trains the CPU preset (~15 min on 2 cores).
train: install
	$(PY) -m seanav_jax.experiments.train $(ARGS)

test: install
	$(PY) -m pytest -q $(ARGS)

evaluate: install
	$(PY) -m seanav_jax.experiments.evaluate $(ARGS)

bench: install
	$(PY) -m seanav_jax.experiments.bench $(ARGS)

clean:
	rm -rf $(VENV) .pytest_cache
