# The two set-up commands from the README. Each creates .venv when missing.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP_RUN := $(VENV)/.installed-run
STAMP_DEV := $(VENV)/.installed-dev

.PHONY: demo test lint bench clean

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP_RUN): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e .
	touch $@

$(STAMP_DEV): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	touch $@ $(STAMP_RUN)

# real recorded hand motion when the project's shared data sits beside the checkout (it is
# CC BY-NC and never shipped in the package); the simulator's preset motion otherwise
DEMO_MOTION := $(firstword $(wildcard ../shared/data/handmotion/cube_med2_rightHand.npz))
DEMO_ARGS ?= $(if $(DEMO_MOTION),--motion $(DEMO_MOTION) --duration 10)

demo: $(STAMP_RUN)
	$(BIN)/oolglove demo $(DEMO_ARGS)

# two workers (the CI machine has two cores); a test file stays on one worker, so its
# module fixtures (a whole wizard under a pty, a trained checkpoint) run once
test: $(STAMP_DEV)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q -n 2 --dist loadfile

lint: $(STAMP_DEV)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

bench: $(STAMP_DEV)
	$(BIN)/python tools/bench_protocol.py
	$(BIN)/python tools/bench_orientation.py
	$(BIN)/python tools/bench_tracker.py
	$(BIN)/python tools/bench_realmotion.py

clean:
	rm -rf $(VENV) build *.egg-info
