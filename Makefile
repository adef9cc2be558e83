# Two entry points (see README): `make run` and `make test`. Both create .venv on first use.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
ARGS ?= --net ring_merge --hazards 50 --seed 1 --out runs/ring_merge --overwrite

# The shipped checkpoints (docs/predictor.md): the dataset, both trainings, the copies. They
# were trained on this dataset as made at commit 73ac6e3 (`make mtr-checkpoint`: the MTR one
# alone, on a dataset already made).
DATA ?= runs/ds10k_v3
TRAIN_ARGS ?= --config small --epochs 10 --patience 3 --lr 1e-3 --batch-size 32 \
	--before-onset 20,40 --seed 0

.PHONY: venv run test lint checkpoints mtr-checkpoint

$(BIN)/cosim: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	# The CPU build of torch: an unpinned torch would pull a CUDA build of several GB.
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e '.[dev]'
	# Argoverse 2's own loaders and metrics, which the export and metric tests check against;
	# without its declared dependencies (the dev extra holds the few its modules import).
	$(BIN)/pip install -q --no-deps av2==0.3.6
	# The shipped checkpoints' graphs for ONNX Runtime, the loop's runtime (predictor.runtime):
	# exported once here rather than in the first run.
	$(BIN)/python -m predictor.runtime
	touch $(BIN)/cosim

venv: $(BIN)/cosim

run: venv
	$(BIN)/cosim run $(ARGS)

test: venv
	$(BIN)/pytest -q

lint: venv
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

checkpoints: venv
	$(BIN)/cosim dataset --events 10000 --workers 2 --targets 8 --seed 0 --drivers v3 --out $(DATA)
	$(BIN)/cosim train --data $(DATA) --model risk_aware $(TRAIN_ARGS) --out runs/train/risk_aware
	$(BIN)/python -m tools.ship_checkpoint runs/train/risk_aware/best.json --data $(DATA)
	$(MAKE) mtr-checkpoint

mtr-checkpoint: venv
	$(BIN)/cosim train --data $(DATA) --model mtr $(TRAIN_ARGS) --out runs/train/mtr
	$(BIN)/python -m tools.ship_checkpoint runs/train/mtr/best.json --data $(DATA)
