# Two commands do all the set-up on a fresh machine: `make demo` and `make test`.
# Both create (once) and reuse the virtual environment in .venv.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test test-slow test-long lint bench venv clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	# torch==2.13.0 (CPU build) installs from this machine's disk; see pyproject.toml.
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

## The main job on the embedded default: PointMaze UMaze, cpu preset. Generates the dataset,
## pretrains V and pi_h, trains online until two evaluations in a row (every 2500 env steps) solve every
## task or 20k env steps, then prints the final policy's success over 50 episodes and writes learning_curve.png.
demo: $(STAMP)
	$(BIN)/egrpo-train benchmark=pointmaze_umaze algo=egrpo preset=cpu seed=0 online.eval_every=2500 online.stop_success=1.0

## The default test suite (the slow mark excluded): the minutes a change needs; .ci/run runs both.
test: $(STAMP)
	$(BIN)/ruff check torchrl_egrpo recipes tests benchmarks
	$(BIN)/python -m pytest -m "not slow and not long" -q --durations=15

## The slow tests: longer end-to-end runs (every algorithm, kills and resumes, sweeps, notebooks).
test-slow: $(STAMP)
	$(BIN)/python -m pytest -m "slow and not long" -q --durations=15

## The results checks (EGR-PO against SAC+HER on PointMaze medium): about 45 minutes on 2 cores.
test-long: $(STAMP)
	$(BIN)/python -m pytest -m long -q --durations=15

lint: $(STAMP)
	$(BIN)/ruff check torchrl_egrpo recipes tests benchmarks

## Speed benchmarks (about 10 minutes); results and their commands are in BENCHMARKS.md.
bench: $(STAMP)
	$(BIN)/python benchmarks/speed/data_throughput.py
	$(BIN)/python benchmarks/speed/pretrain_throughput.py --size cpu
	$(BIN)/python benchmarks/speed/online_throughput.py --part loss --size cpu
	$(BIN)/python benchmarks/speed/online_throughput.py --part collect
	$(BIN)/python benchmarks/speed/throughput.py
	$(BIN)/python benchmarks/studies/constant_actions.py

clean:
	rm -rf $(VENV) runs outputs
