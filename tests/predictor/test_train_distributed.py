"""`train` under `torchrun`: two CPU processes (gloo) against one at the same global batch."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from predictor.distributed import Distributed, torchrun_env
from tests.conftest import ROOT

JOB = Path(__file__).with_name("ddp_job.py")


def test_torchrun_env(monkeypatch: pytest.MonkeyPatch) -> None:
    for var in ("RANK", "WORLD_SIZE", "LOCAL_RANK"):
        monkeypatch.delenv(var, raising=False)
    assert torchrun_env() is None
    monkeypatch.setenv("RANK", "0")
    monkeypatch.setenv("WORLD_SIZE", "1")
    assert torchrun_env() is None  # a job of one process trains as a plain process
    monkeypatch.setenv("RANK", "1")
    monkeypatch.setenv("WORLD_SIZE", "2")
    monkeypatch.setenv("LOCAL_RANK", "1")
    assert torchrun_env() == Distributed(rank=1, world_size=2, local_rank=1)


def job(*launcher: str, data: Path, out: Path) -> dict[str, object]:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    for var in ("RANK", "WORLD_SIZE", "LOCAL_RANK", "MASTER_ADDR", "MASTER_PORT"):
        env.pop(var, None)
    cmd = [*launcher, str(JOB), str(data), str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=400, check=False)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    report: dict[str, object] = json.loads((out / "curve.rank0.json").read_text())
    return report


@pytest.mark.slow
@pytest.mark.timeout(900)  # two training jobs one after the other
def test_two_processes_follow_the_single_process_loss_curve(
    dataset_dir: Path, tmp_path: Path
) -> None:
    torchrun = Path(sys.executable).with_name("torchrun")
    one = job(sys.executable, data=dataset_dir, out=tmp_path / "one")
    two = job(
        str(torchrun), "--standalone", "--nproc_per_node", "2",
        data=dataset_dir, out=tmp_path / "two",
    )  # fmt: skip
    steps1, steps2 = one["steps"], two["steps"]
    assert isinstance(steps1, list) and isinstance(steps2, list)
    # 4 training samples, global batch 2: 2 steps per epoch in both, 1 sample per rank.
    assert [(s["epoch"], s["step"], s["steps"]) for s in steps2] == [
        (e, k, 2) for e in range(3) for k in (1, 2)
    ]
    assert [(s["epoch"], s["step"]) for s in steps1] == [(s["epoch"], s["step"]) for s in steps2]
    # Without dropout, a step of the two ranks is the single process's step on the same global
    # batch, gradients averaged: only the order of the float32 sums differs (the batch mean of
    # one process, the all-reduce of two, and each rank's batch padded to its own sample),
    # measured up to 2e-5 relative over these 6 steps (Adam's normalised steps amplify the
    # rounding). 1e-4 leaves room for that and nothing more: a step on another pair of
    # samples (a wrong share of the shuffled order) changes the loss by percents.
    for key in ("total", "reg", "cls"):
        a = np.array([s[key] for s in steps1])
        b = np.array([s[key] for s in steps2])
        np.testing.assert_allclose(b, a, rtol=1e-4, err_msg=key)
    np.testing.assert_allclose(two["history"], one["history"], rtol=1e-4)
    assert two["best_epoch"] == one["best_epoch"]
    # Only rank 0 reports; every rank returns the same result.
    rank1 = json.loads((tmp_path / "two" / "curve.rank1.json").read_text())
    assert rank1["steps"] == [] and rank1["history"] == two["history"]
    for name in ("best", "last", "last.optimizer"):
        assert (tmp_path / "two" / f"{name}.safetensors").is_file()
