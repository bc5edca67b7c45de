# The two commands of the README. Each creates the virtual environment on first use.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: demo simulate test test-slow lint papers ensemble coverage bench robustness-records

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@

demo: $(BIN)/.installed  ## main job: identify C and c_h from a shipped record, starting 30 % off
	$(BIN)/jaxhex identify data/records/impulse_linear.csv --free C,c_h \
		--start C=1.3e6,c_h=2.2e6 --out out/identify.json --plot out/identify.png

simulate: $(BIN)/.installed  ## simulate the prototype under an impulse in rod 1
	$(BIN)/jaxhex simulate --out out/trajectory.csv --plot out/trajectory.png

papers: $(BIN)/.installed  ## both papers' studies (experiments/README.md): JSON + PNG in out/papers
	$(BIN)/python -m experiments.paper000_impulse --out-dir out/papers/paper000
	$(BIN)/python -m experiments.paper000_packets --out-dir out/papers/paper000
	$(BIN)/python -m experiments.paper000_fuzzy --out-dir out/papers/paper000
	$(BIN)/python -m experiments.paper001_stop --out-dir out/papers/paper001
	$(BIN)/python -m experiments.paper001_timescales --out-dir out/papers/paper001
	$(BIN)/python -m experiments.convergence_modes --out-dir out/papers/modelext
	$(BIN)/python -m experiments.paper001_dampers --out-dir out/papers/modelext

ensemble: $(BIN)/.installed  ## ensemble of 12 records → fuzzy numbers of C_m, C_a (out/ensemble)
	$(BIN)/python -m experiments.ensemble_fuzzy --out-dir out/ensemble

coverage: $(BIN)/.installed  ## 95 % interval coverage over 50 noise realisations (out/coverage.json)
	$(BIN)/python -m experiments.identify_studies coverage --n 50 --out out/coverage.json

bench: $(BIN)/.installed  ## issue #4 benchmarks: table + experiments/bench/results.json
	$(BIN)/python -m experiments.bench.bench

robustness-records: $(BIN)/.installed  ## regenerate the robustness benchmark's records (data/records/robustness)
	$(BIN)/python -m experiments.make_records --robustness

test: $(BIN)/.installed lint  ## the test suite (< 10 min on 2 cores; long studies excluded)
	$(BIN)/python -m pytest -m "not slow"

test-slow: $(BIN)/.installed  ## the long identification and α-level optimisation tests
	$(BIN)/python -m pytest -m slow

lint: $(BIN)/.installed
	$(BIN)/ruff check jaxhex tests experiments
	$(BIN)/ruff format --check jaxhex tests experiments
