# stewart-fmu: set-up, FMU build, main job, tests and benchmarks.
# `make demo` and `make test` are all a fresh machine needs (Python 3.11 and the package registries).
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: all demo fmus compare robustness crosscheck test bench lint clean sweep-payload docs

all: demo

$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null || { echo "error: $(PYTHON) not found; set PYTHON=/path/to/python3.11"; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e ".[dev]"
	touch $(STAMP)

fmus: $(STAMP)
	$(BIN)/stewart-fmu build-fmus --out fmus

# The main job: build the FMUs, run reference scenario II with the NMPC through the master
# (results.csv, metrics.json, plots), then the plant FMU alone with fmpy's own command line.
demo: fmus
	$(BIN)/stewart-fmu run scenarios/circle_osc_nmpc --out results/circle_osc_nmpc
	$(BIN)/fmpy simulate fmus/StewartPlatform.fmu --input-file examples/plant_forces.csv \
		--stop-time 2 --output-file results/plant_fmpy.csv
	$(BIN)/stewart-fmu plot-plant results/plant_fmpy.csv --inputs examples/plant_forces.csv
	$(BIN)/stewart-fmu inverse-dynamics circle_osc --out results

# All eight scenarios: NMPC against PID per trajectory (results/comparison.md, figures).
compare: fmus
	$(BIN)/stewart-fmu compare --out results

test: lint
	$(BIN)/python -m pytest -q -n auto  # (pytest-xdist: one worker per core)

bench: fmus
	$(BIN)/python benchmarks/bench_plant.py
	$(BIN)/python benchmarks/bench_nmpc.py
	$(BIN)/python benchmarks/bench_native.py
	$(BIN)/python benchmarks/bench_native_qp.py
	$(BIN)/python benchmarks/bench_native_rti.py
	$(BIN)/python benchmarks/bench_native_nmpc.py
	$(BIN)/python benchmarks/bench_robust.py
	$(BIN)/python benchmarks/long_run.py
	$(BIN)/python benchmarks/bench_sweep.py
	$(BIN)/python benchmarks/bench_movie.py

# Every trajectory and controller off the nominal case: payload, push, sine, sensor noise, legs,
# Jacobi order, measurement delay, all combined (96 runs of 20 s; results/robustness/robustness.md).
robustness: fmus
	$(BIN)/stewart-fmu robustness --out results/robustness

# Parameter sweeps (sweeps/*.toml) on a local Dask cluster: results/sweeps/<name>/
sweep-payload: fmus
	$(BIN)/stewart-fmu sweep sweeps/payload.toml

# Every scenario in libcosim, in ecos and in the project's master (Jacobi order), 20 s each.
crosscheck: fmus
	$(BIN)/python benchmarks/crosscheck_libcosim.py

# The generated tables of docs/contract.md and docs/variables.md (a test fails when they drift).
docs: fmus
	$(BIN)/python -m stewart_fmu.describe.docs fmus docs

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks

clean:
	rm -rf fmus/*.fmu results build
