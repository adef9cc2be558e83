from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from safetensors.torch import load_file

from predictor.checkpoint import load_checkpoint
from predictor.samples import load_samples
from predictor.train import Progress, learning_rate, train

FAST = {"n_end": 4}


class StopTrainingError(Exception):
    pass


def test_learning_rate_halves_four_times() -> None:
    lrs = [learning_rate(1e-4, e, 200) for e in (0, 99, 100, 124, 125, 150, 175, 199)]
    assert lrs == [1e-4, 1e-4, 5e-5, 5e-5, 2.5e-5, 1.25e-5, 6.25e-6, 6.25e-6]
    assert learning_rate(1.0, 9, 10) == 1.0 / 16


def test_train_writes_checkpoints_and_reports(dataset_dir: Path, tmp_path: Path) -> None:
    seen: list[Progress] = []
    result = train(
        dataset_dir,
        "risk_aware",
        "small",
        tmp_path / "out",
        epochs=2,
        seed=1,
        lr=1e-3,
        batch_size=2,
        overrides=FAST,
        on_progress=seen.append,
    )
    for name in ("best", "last", "last.optimizer"):
        assert (tmp_path / "out" / f"{name}.json").is_file()
        assert (tmp_path / "out" / f"{name}.safetensors").is_file()
    assert (tmp_path / "out" / "intentions.json").is_file()
    assert len(result.history) == 2 and result.best_epoch in (0, 1)
    steps = [p for p in seen if p.val is None]
    epochs = [p for p in seen if p.val is not None]
    assert len(steps) == 4 and len(epochs) == 2  # 4 training events, batches of 2
    assert set(steps[0].terms) == {"total", "reg", "cls", "risk", "dense"}
    val = epochs[-1].val
    assert val is not None and val["k=6"]["all"]["count"] == 1.0
    assert np.isfinite(val["k=6"]["all"]["minFDE"]) and np.isfinite(val["k=1"]["all"]["minADE"])
    assert result.best_metric == min(h["val"]["k=6"]["all"]["minFDE"] for h in result.history)
    model, info = load_checkpoint(result.best)
    assert info.meta["best_epoch"] == result.best_epoch
    test = load_samples(dataset_dir, "test", cache_dir=None)
    assert model.predict(test.batch([0])).trajectories.shape == (1, 6, 50, 2)  # type: ignore[operator]
    json.loads(result.last.read_text())  # strict JSON: no NaN for the empty groups


def test_resume_repeats_the_uninterrupted_run(dataset_dir: Path, tmp_path: Path) -> None:
    args = dict(lr=1e-3, batch_size=2, overrides=FAST, seed=4)
    train(dataset_dir, "risk_aware", "small", tmp_path / "a", epochs=3, **args)

    def stop_after_epoch_1(p: Progress) -> None:
        if p.val is not None and p.epoch == 1:
            raise StopTrainingError

    with pytest.raises(StopTrainingError):
        train(
            dataset_dir,
            "risk_aware",
            "small",
            tmp_path / "b",
            epochs=3,
            on_progress=stop_after_epoch_1,
            **args,
        )
    resumed = train(
        dataset_dir, "risk_aware", "small", tmp_path / "b", epochs=3, resume=True, **args
    )
    assert [h["epoch"] for h in resumed.history] == [0, 1, 2]
    a = load_file(str(tmp_path / "a" / "last.safetensors"))
    b = load_file(str(tmp_path / "b" / "last.safetensors"))
    assert a.keys() == b.keys()
    for key in a:
        assert (a[key] == b[key]).all(), key
    with pytest.raises(ValueError, match="another config"):
        train(
            dataset_dir,
            "risk_aware",
            "small",
            tmp_path / "b",
            epochs=4,
            resume=True,
            lr=1e-3,
            overrides={"n_end": 4, "rse": False},
        )


def test_recurrent_and_physics_models(dataset_dir: Path, tmp_path: Path) -> None:
    result = train(dataset_dir, "gru", "small", tmp_path / "gru", epochs=1, lr=1e-3)
    _model, info = load_checkpoint(result.best)
    assert info.model_name == "gru" and info.intention_points is None
    with pytest.raises(ValueError, match="physics model"):
        train(dataset_dir, "cv", "small", tmp_path / "cv", epochs=1)
