# make demo: set up .venv (if missing) and run the main job.
# make test: set up .venv (if missing) and run the test suite.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	# The CPU build of torch first: otherwise stable-baselines3 pulls a multi-GB CUDA build.
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

demo: $(STAMP)
	SDL_VIDEODRIVER=dummy $(PY) examples/render_rollout.py --out segway_rollout.png

test: $(STAMP)
	$(PY) -m ruff check .
	SDL_VIDEODRIVER=dummy $(PY) -m pytest -q -n 2

lint: $(STAMP)
	$(PY) -m ruff check .

bench: $(STAMP)
	$(PY) bench/bench_single_env.py

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache .hypothesis
