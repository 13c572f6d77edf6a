# ghmpc: every target sets up .venv itself on a fresh machine.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-$(shell cat pyproject.toml | cksum | cut -d' ' -f1)
OUT    ?= results/run

.PHONY: run test lint bench validate app clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[data,app,sweep,env,dev]'
	@# the AVX2 BLASFEO under HPIPM (docs/control.md, "BLASFEO"); without it the QPs run on
	@# casadi's generic build, about half as fast, and the reports say so
	-$(VENV)/bin/ghmpc setup
	@rm -f $(VENV)/.installed-*
	@touch $(STAMP)

## run: the main job on the embedded offline default: a 1-day controller league
run: $(STAMP)
	$(VENV)/bin/ghmpc league --days 1 --dt 120 --horizon 30 --controllers none,rule,nempc --jit --out $(OUT)

## test: the offline test suite, on TEST_WORKERS processes (each test module on one of them)
TEST_WORKERS ?= 2
test: $(STAMP)
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile

## lint: ruff on the code, mypy on the package (configured in pyproject.toml, [tool.mypy]),
## and docs/model.md's flux list, docs/experiments.md's result tables and docs/settings.md's
## settings table up to date
lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks
	$(VENV)/bin/mypy
	$(PY) scripts/gen_model_doc.py --check
	$(PY) scripts/gen_experiments_doc.py --check
	$(PY) scripts/gen_settings_doc.py --check
	$(PY) benchmarks/make_results_md.py --check

bench: $(STAMP)
	$(PY) benchmarks/bench_open_loop.py
	$(PY) benchmarks/bench_mpc.py --repeat 3
	$(PY) benchmarks/bench_env.py
	$(PY) benchmarks/bench_runs.py
	$(PY) benchmarks/bench_startup.py

## validate: ghmpc against GreenLight on Bleiswijk weather (docs/validation.md); GreenLight runs
## in build/greenlight-venv, made on first use, and its output is cached by its settings
validate: $(STAMP)
	$(PY) benchmarks/validate_greenlight.py

## app: the educational web app (Streamlit), headless on http://localhost:8501
app: $(STAMP)
	$(VENV)/bin/ghmpc app

clean:
	rm -rf $(VENV) results build *.egg-info
