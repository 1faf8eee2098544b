# make demo: set up .venv (if missing), train PPO and evaluate it against LQR (the main job).
# make test: set up .venv (if missing) and run the test suite (make test-fast: all but the slow tests).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test test-fast docs docs-screenshots lint bench bench-training clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	# The CPU build of torch first: otherwise stable-baselines3 pulls a multi-GB CUDA build.
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

RUN ?= runs/demo

# The main job: train PPO with the packaged config, evaluate it against LQR and the baselines.
# Half the packaged 600k steps: the bar comes by 100-160k, and the demo stays under a minute.
demo: $(STAMP)
	rm -rf $(RUN)  # the demo folder is replaced on each run
	$(PY) train.py --algo ppo --out $(RUN) --timesteps 300000
	SDL_VIDEODRIVER=dummy $(PY) evaluate.py $(RUN)/best_model.zip lqr pid zero --episodes 100 --out $(RUN)/eval
	@echo "Done. Run folder: $(RUN)/   Tables and plots: $(RUN)/eval/ (results.md, trajectories.png, returns.png, region_of_attraction.png)"

test: $(STAMP)
	$(PY) -m ruff check .
	SDL_VIDEODRIVER=dummy $(PY) -m pytest -q -n 2 --dist loadgroup

# The edit loop: everything but the tests marked slow (training runs, commands end to end, PostgreSQL, RL Zoo,
# trajectory optimisation, killed subprocesses, the wheel); make test runs them all.
test-fast: $(STAMP)
	$(PY) -m ruff check .
	SDL_VIDEODRIVER=dummy $(PY) -m pytest -q -n 2 --dist loadgroup -m "not slow"

# The documentation site (Sphinx, MyST, furo): warnings are errors, then no broken internal link.
docs: $(STAMP)
	rm -rf docs/_build/html  # from scratch: viewcode keeps stale pages of an earlier build otherwise
	SDL_VIDEODRIVER=dummy $(PY) -m sphinx -E -W --keep-going -q -b html docs docs/_build/html
	$(PY) docs/check_links.py docs/_build/html

# The site as a reader sees it: headless Chromium's screenshots (Debian's chromium package).
docs-screenshots: docs
	$(PY) docs/screenshots.py docs/_build/html docs/_build/screenshots

lint: $(STAMP)
	$(PY) -m ruff check .

bench: $(STAMP)
	$(PY) bench/bench_single_env.py
	$(PY) bench/bench_vector.py
	$(PY) bench/soak_vector.py

bench-training: $(STAMP)
	$(PY) bench/bench_training.py

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache .hypothesis docs/_build
