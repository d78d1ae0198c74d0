# Two commands for a newcomer: `make demo` and `make test`.
# Both create (or reuse) the local virtual environment .venv and install what they need.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export MUJOCO_GL ?= egl
# Our linear algebra is on small matrices and parallelism comes from processes (joblib):
# multi-threaded BLAS only oversubscribes the cores (measured: learner tests 59 s -> 9 s).
export OMP_NUM_THREADS ?= 1
export OPENBLAS_NUM_THREADS ?= 1
export MKL_NUM_THREADS ?= 1

.PHONY: demo results test lint venv clean browser

# Offscreen rendering (MUJOCO_GL=egl) needs Mesa's EGL; installed from Debian's packages
# when missing and we may (root with apt-get), otherwise a hint is printed.
EGL_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1
# The web page's browser test (tests/test_serve.py) drives Debian's headless Chromium; installed
# the same way when missing (ALPROMP_CHROMIUM names another browser binary).
CHROMIUM ?= /usr/bin/chromium

$(STAMP): pyproject.toml constraints.txt
	@if ! ldconfig -p | grep -q 'libEGL.so.1'; then \
	  if command -v apt-get >/dev/null && [ "$$(id -u)" = 0 ]; then \
	    apt-get update -qq && apt-get install -y -qq $(EGL_PACKAGES) >/dev/null; \
	  else echo "note: rendering needs EGL (Debian: apt-get install $(EGL_PACKAGES))"; fi; \
	fi
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

# only the tests need the browser: `make demo` does not install it
browser:
	@if [ ! -x "$${ALPROMP_CHROMIUM:-$(CHROMIUM)}" ]; then \
	  if command -v apt-get >/dev/null && [ "$$(id -u)" = 0 ]; then \
	    apt-get update -qq && apt-get install -y -qq chromium >/dev/null; \
	  else echo "note: the browser test needs Chromium (Debian: apt-get install chromium)"; fi; \
	fi

demo: $(STAMP)
	$(BIN)/alpromp experiment reproduce --quick --seed 0 --out results/demo

# docs/results.md's generated blocks, rendered from the summaries that `make demo` and the
# generalisation study (about 10 min on 2 cores) write
results: demo
	$(BIN)/alpromp experiment generalisation --pool-seed 1 --test-seed 2 --out results/generalisation
	$(BIN)/alpromp experiment docs docs/results.md

test: $(STAMP) browser
	$(BIN)/ruff check src tests benchmarks examples
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks examples
	$(BIN)/ruff format --check src tests benchmarks examples

clean:
	rm -rf $(VENV) results .pytest_cache
