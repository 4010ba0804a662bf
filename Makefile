# Two commands do everything on a fresh machine: `make demo` and `make test`.
# Both create .venv on first use and install the pinned dependencies there.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: demo test lint bench analysis clean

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
