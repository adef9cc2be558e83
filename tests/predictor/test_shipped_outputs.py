"""The shipped checkpoints predict what they predicted before the speed work of issue 19.

`data/shipped_outputs.npz` holds 12 real recorded samples (their scene tensors, the only
model inputs) and each shipped checkpoint's predictions for them, made by eager PyTorch on
main at ddfee4b, before any of the speed changes, with

    python -m tests.predictor.test_shipped_outputs RUN_A RUN_B

(`python -m tests.predictor.test_shipped_outputs` without runs keeps the stored samples and
writes the predictions of the checkpoints shipped now.)

RUN_A the predictor tests' run (`cosim run --predictor none --net ring_merge --hazards 6
--seed 11 --drivers v2`: its 6 onset samples) and RUN_B the inference benchmark's
(`--hazards 16 --targets 8 --seed 3`: the 6 of its onset samples with the most agents). The
inputs are stored, not re-recorded, so that a change of the simulator does not move them.
Regenerate only from code whose outputs are known to be right: the test is a check against
that code. Any batching of the samples must give these outputs (the model is invariant to
padding up to rounding), in eager PyTorch and in ONNX Runtime alike: trajectories within
1e-4 m, probabilities within 1e-5 (issue 19's tolerances), the same risk queries kept.
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from predictor.checkpoint import SHIPPED_CHECKPOINTS, load_checkpoint
from predictor.config import TaskConfig
from predictor.encoder import SCENE_FIELDS
from predictor.model import RiskAwarePredictor
from predictor.prediction import Prediction, Predictor, smooth_paths
from predictor.runtime import onnx_predictor
from predictor.samples import Batch, Samples, load_samples
from predictor.samples.arrays import zero_arrays

FIXTURE = Path(__file__).parent / "data" / "shipped_outputs.npz"
PREDICTION_FIELDS = ("trajectories", "probabilities", "risk", "mode_risk", "risk_query")
TOLERANCE = {"trajectories": 1e-4, "probabilities": 1e-5, "risk": 1e-4, "mode_risk": 1e-4}
"""Largest absolute difference allowed per field (m for trajectories); risk_query exact."""


def stored_samples(task: TaskConfig) -> Samples:
    """The fixture's samples: its scene arrays, zeros in the fields no model reads."""
    with np.load(FIXTURE) as data:
        scene = {name: data[f"scene/{name}"] for name in SCENE_FIELDS}
    arrays = zero_arrays(task, len(scene["agents"]))
    for name, array in scene.items():
        n = array.shape[1]  # stored trimmed to the most agents or polylines of any sample
        arrays[name][:, :n] = array
    return Samples(**arrays)


def stored_prediction(name: str, path_smoothing: float) -> dict[str, np.ndarray]:
    """The fixture's predictions of the shipped checkpoint `name` (its absent fields left out).

    The fixture holds the modes as the decoder put them out; the kept modes now pass through
    `smooth_paths` (linear, after NMS), so the stored ones are smoothed here the same way.
    """
    with np.load(FIXTURE) as data:
        out = {f: data[f"{name}/{f}"] for f in PREDICTION_FIELDS if f"{name}/{f}" in data}
    paths = smooth_paths(torch.from_numpy(out["trajectories"]).double(), path_smoothing)
    out["trajectories"] = paths.numpy()
    return out


def predict_in_batches(model: Predictor, samples: Samples, batches: list[list[int]]) -> Prediction:
    """`model.predict` of each batch of sample indices (trimmed), concatenated in order."""
    parts = [model.predict(samples.batch(index)) for index in batches]
    out = {}
    for f in PREDICTION_FIELDS:
        values = [getattr(p, f) for p in parts]
        out[f] = None if values[0] is None else torch.cat(values)
    return Prediction(**out)


def assert_same_outputs(got: Prediction, want: dict[str, np.ndarray]) -> None:
    """`got` is `want` within `TOLERANCE`, with exactly its fields."""
    present = {f for f in PREDICTION_FIELDS if getattr(got, f) is not None}
    assert present == set(want)
    for f in sorted(present):
        value = getattr(got, f).numpy()
        if f == "risk_query":
            np.testing.assert_array_equal(value, want[f], err_msg=f)
        else:
            np.testing.assert_allclose(value, want[f], atol=TOLERANCE[f], rtol=0, err_msg=f)


def batchings(n: int) -> dict[str, list[list[int]]]:
    """Ways to batch n samples: one by one, in fours (as the loop does), all at once."""
    return {
        "one by one": [[i] for i in range(n)],
        "in fours": [list(range(i, min(n, i + 4))) for i in range(0, n, 4)],
        "all at once": [list(range(n))],
    }


@pytest.fixture(scope="module", params=sorted(SHIPPED_CHECKPOINTS))
def shipped(request: pytest.FixtureRequest) -> tuple[str, RiskAwarePredictor, Samples]:
    name = request.param
    model, info = load_checkpoint(SHIPPED_CHECKPOINTS[name])
    assert isinstance(model, RiskAwarePredictor)
    return name, model, stored_samples(info.config.task)


@pytest.mark.parametrize("batching", ["one by one", "in fours", "all at once"])
def test_shipped_checkpoints_predict_as_before_in_pytorch(
    shipped: tuple[str, RiskAwarePredictor, Samples], batching: str
) -> None:
    name, model, samples = shipped
    got = predict_in_batches(model, samples, batchings(len(samples))[batching])
    assert_same_outputs(got, stored_prediction(name, model.config.path_smoothing))


def test_untrimmed_batches_predict_as_before(
    shipped: tuple[str, RiskAwarePredictor, Samples],
) -> None:
    # Padded to the task's 32 agents and 96 polylines: what a training batch may hold.
    name, model, samples = shipped
    prediction = model.predict(Batch.from_samples(samples))
    assert_same_outputs(prediction, stored_prediction(name, model.config.path_smoothing))


@pytest.mark.slow  # the export is about half a minute of one core
def test_shipped_checkpoints_predict_as_before_in_onnx_runtime(
    shipped: tuple[str, RiskAwarePredictor, Samples], tmp_path: Path
) -> None:
    name, model, samples = shipped
    onnx = onnx_predictor(model, name, tmp_path, rebuild=True)
    got = predict_in_batches(onnx, samples, batchings(len(samples))["in fours"])
    assert_same_outputs(got, stored_prediction(name, model.config.path_smoothing))


def write_fixture(runs: list[Path], per_run: int = 6) -> None:
    """Write `FIXTURE` from the onset samples of `runs` (the most agents first, `per_run` each).

    Without runs, the fixture's own stored samples are kept and only the predictions are
    written again (new shipped checkpoints, from code this test has checked).
    """
    task = TaskConfig()
    if not runs:
        samples = stored_samples(task)
    else:
        parts = []
        for run in runs:
            run_samples = load_samples(run, None, task, cache_dir=False)
            order = np.argsort(-run_samples.sizes()[:, 0], kind="stable")[:per_run]
            parts.append(run_samples.subset(np.sort(order)))
        samples = Samples.concat(parts, task)
    n, m = samples.sizes().max(axis=0)
    kept = samples.trim(int(n), int(m))
    out = {f"scene/{name}": getattr(kept, name) for name in SCENE_FIELDS}
    for name, path in sorted(SHIPPED_CHECKPOINTS.items()):
        model, info = load_checkpoint(path)
        assert info.config.task == task, f"{path}: not the default task"
        # Stored as the decoder puts them out; `stored_prediction` smooths them.
        model.config = dataclasses.replace(model.config, path_smoothing=0.0)
        prediction = model.predict(samples.batch(np.arange(len(samples))))
        for f in PREDICTION_FIELDS:
            value = getattr(prediction, f)
            if value is not None:
                out[f"{name}/{f}"] = value.numpy()
    FIXTURE.parent.mkdir(exist_ok=True)
    np.savez_compressed(FIXTURE, **out)


if __name__ == "__main__":
    torch.set_num_threads(1)
    write_fixture([Path(a) for a in sys.argv[1:]])
