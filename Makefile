# ghmpc: every target sets up .venv itself on a fresh machine.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-$(shell cat pyproject.toml | cksum | cut -d' ' -f1)
OUT    ?= results/run

.PHONY: run test lint bench app clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[data,app,sweep,dev]'
	@rm -f $(VENV)/.installed-*
	@touch $(STAMP)

## run: the main job on the embedded offline default
run: $(STAMP)
	$(VENV)/bin/ghmpc simulate --days 1 --dt 120 --inputs 50,50,50,50 --out $(OUT)
	@echo "report: $(OUT)/summary.json, $(OUT)/trajectory.png"

## test: the offline test suite
test: $(STAMP)
	$(PY) -m pytest -q

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks

bench: $(STAMP)
	$(PY) benchmarks/bench_open_loop.py

clean:
	rm -rf $(VENV) results build *.egg-info
