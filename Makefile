# Two commands do everything on a fresh machine: `make demo` and `make test`.
# Both create .venv on first use and install the pinned dependencies there.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: demo demo-obstacles test lint bench analysis clean

$(STAMP): requirements.txt setup.py
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	@# ament_python installs executables into lib/mdc_ros (where `ros2 run` looks); link them
	@# into .venv/bin so the pip-only setup has them on its PATH too.
	@for f in $(VENV)/lib/mdc_ros/*; do ln -sf ../lib/mdc_ros/$$(basename $$f) $(BIN)/; done
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/mdc-launch --record demo-out/run.csv --plot demo-out/run.png

# Twelve modules past two obstacles, within +-150 deg, the neighbour topology: eq. 1 alone
# (k_null 0) cuts into them, the secondary term keeps clear (docs/nullspace.md). Two plots.
OBSTACLE_RUN := --modules 12 --lengths $(foreach k,1 2 3 4 5 6 7 8 9 10 11 12,100.0) \
	--initial $(foreach k,1 2 3 4 5 6 7 8 9 10 11 12,12) --goal -270.7 645.9 \
	--joint-limits -150 150 --obstacles -54.7 205.0 78.1 -356.9 483.3 77.1
demo-obstacles: $(STAMP)
	$(BIN)/mdc-launch $(OBSTACLE_RUN) --k-null 0 --plot demo-out/obstacles-eq1.png
	$(BIN)/mdc-launch $(OBSTACLE_RUN) --record demo-out/obstacles.csv \
		--plot demo-out/obstacles.png

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q -rs --durations=15

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/mdc-bench

analysis: $(STAMP)
	$(BIN)/mdc-analysis report --out docs
	$(BIN)/mdc-analysis laws --out docs
	$(BIN)/mdc-analysis spatial --out docs

clean:
	rm -rf $(VENV) build *.egg-info demo-out
