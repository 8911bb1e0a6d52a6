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

# Two pytest workers (pytest-xdist): the suite is bound by single-threaded XLA compiles, so
# two processes on the 2-core CI machine take it from ~18 to ~13 min. TEST_WORKERS=0 runs in
# one process. No GPU memory preallocation, so that two workers can share one GPU.
# The workers and the CLI tests' subprocesses share a persistent compilation cache: many tests
# compile the same tiny programs, and XLA's cache key is the program, so only the first compiles
# (a fresh cache took the suite from 668 to 601 s on the 2-core machine). Compiles under 0.5 s
# are not worth a disk write.
# XLA skips most of its optimisation passes (JAX_DISABLE_MOST_OPTIMIZATIONS) in the tests, as the
# CLI tests' subprocesses already did: the programs are tiny, so compiling them costs more than
# running them (24:56 -> 18:57 for the suite on a slow 2-core host). The in-process tests and the
# subprocesses then also share cache entries. TEST_FAST_COMPILE=0 tests XLA's optimised programs.
# --dist loadgroup: tests marked with one xdist_group share a worker, so that a module fixture
# they read (tests/test_bench.py's one CLI run) is built once; the rest are spread as before.
TEST_WORKERS ?= 2
TEST_FAST_COMPILE ?= 1
JAX_CACHE ?= $(CURDIR)/.jax_cache
test: install
	XLA_PYTHON_CLIENT_PREALLOCATE=false JAX_COMPILATION_CACHE_DIR=$(JAX_CACHE) \
	JAX_DISABLE_MOST_OPTIMIZATIONS=$(TEST_FAST_COMPILE) \
	JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=0.5 $(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadgroup $(ARGS)

evaluate: install
	$(PY) -m seanav_jax.experiments.evaluate $(ARGS)

bench: install
	$(PY) -m seanav_jax.experiments.bench $(ARGS)

clean:
	rm -rf $(VENV) .pytest_cache
