# biodream: one command sets up and runs the main job, one sets up and runs the tests.
PY     ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
LOCK   := requirements/dev.lock
# torch is pinned by version, not in the lock: the CPU build where this machine has one
# (a local wheel), else the default build (tools/lock.py says why)
TORCH  := 2.13.0
PIP    := 26.3.1

.PHONY: setup run test lint docs lock bench clean

$(STAMP): pyproject.toml $(LOCK)
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q "pip==$(PIP)"
	$(BIN)/pip install -q "torch==$(TORCH)"
	# every other package exactly as locked, checked against the lock's hashes
	$(BIN)/pip install -q --require-hashes --no-deps -r $(LOCK)
	$(BIN)/pip install -q --no-deps --no-build-isolation -e .
	$(BIN)/pip check
	$(BIN)/python tools/lock.py --check
	touch $(STAMP)

setup: $(STAMP)  ## create .venv with biodream and its test tools, as locked

# the setting that learns soonest on Pong from RAM (docs/results.md, panel dream-readouts):
# population-coded inputs, fixed recurrent weights, one dream per game
# with the optimizer bookkeeping of SPEC §6 (an update only after an episode with evidence),
# under which it was measured; with the authors' preset's SPEC §6b bookkeeping the same run
# learned in one realization of four (README, "Fresh machine")
MAIN_RUN := --preset main --world pong-ram --realizations 4 --games 500  # biodream.core.config.MAIN_SETTING

run: $(STAMP)    ## the main job: Pong from RAM with dreaming, 4 x 500 games (a rerun resumes it)
	@echo "biodream: Pong from RAM, 4 realizations x 500 games, population-coded inputs, fixed"
	@echo "  recurrent weights, one dream per game: about 7 min of one core (15 min on a loaded"
	@echo "  2-core machine). Expect the mean reward to rise from about -1.7 (first 50 games) to"
	@echo "  about -0.8 (last 50); a realization may stay at -2 (it loses every point)."
	@echo "  Figure: runs/main/reward.png; data: runs/main/metrics.csv (README, Outputs)."
	@if [ -f runs/main/config.json ]; then \
	  $(BIN)/biodream train --resume runs/main; \
	else \
	  $(BIN)/biodream train $(MAIN_RUN) --out runs/main; \
	fi

test: $(STAMP)   ## the test suite, one worker per core (pytest-xdist), a file's tests together
	$(BIN)/python -m pytest -n auto --dist loadfile

lint: $(STAMP)   ## ruff (check, format) and mypy (settings in pyproject.toml)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

docs: $(STAMP)   ## the documentation site (mkdocs.yml) into site/, strict: a broken link fails
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --site-dir site

lock: $(STAMP)   ## resolve pyproject.toml's dependencies again and write $(LOCK)
	$(BIN)/python tools/lock.py
	@echo "biodream: now run 'make setup' (it reinstalls from the new lock) and 'make test'"

bench: $(STAMP)
	$(BIN)/biodream bench

clean:
	rm -rf $(VENV) runs/main site
