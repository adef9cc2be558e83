"""`cosim train` SIGKILLed or stopped with SIGTERM for real, then `--resume`d: the same weights
as an uninterrupted run."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

from predictor.checkpoint import load_checkpoint, load_optimizer
from tests.conftest import ROOT, default_disposition, popen_cosim, run_cli

EPOCHS = 20
"""Epochs of 40-60 ms on an idle machine: enough of them that a stop at a random moment up to
0.3 s after the first one lands before the last."""

EXIT_STATUS = {signal.SIGKILL: -signal.SIGKILL, signal.SIGTERM: 143}
"""What `cosim train` exits with when it gets each signal."""

KILLING_CLI = """
import json, os, signal, sys
from pathlib import Path
from cosim.cli import main

real_replace = os.replace


def replace_then_die(src, dst):
    # Killed in the middle of moving an epoch's files into place: last.json is the new
    # epoch's, last.safetensors and the optimizer state are still the previous one's.
    real_replace(src, dst)
    if ".epoch.ready" in str(src) and Path(dst).name == "last.json":
        epoch = json.loads(Path(dst).read_text())["meta"]["epoch"]
        if epoch == int(os.environ["KILL_AT_EPOCH"]):
            os.kill(os.getpid(), getattr(signal, os.environ["KILL_WITH"]))


os.replace = replace_then_die
sys.argv[0] = "cosim"
main()
"""


def train_args(data: Path, out: Path) -> list[str]:
    return [
        "train", "--data", str(data), "--out", str(out), "--model", "gru",
        "--epochs", str(EPOCHS), "--seed", "4", "--lr", "1e-3", "--batch-size", "2",
    ]  # fmt: skip


def assert_same_weights(a: Path, b: Path) -> None:
    for name in ("last.safetensors", "best.safetensors"):
        x, y = load_file(str(a / name)), load_file(str(b / name))
        assert x.keys() == y.keys()
        for key in x:
            assert (x[key] == y[key]).all(), (name, key)
    history = [json.loads((d / "last.json").read_text())["meta"]["history"] for d in (a, b)]
    assert [h["epoch"] for h in history[1]] == list(range(EPOCHS))
    assert [h["val"] for h in history[0]] == [h["val"] for h in history[1]]


def killed_mid_move(
    data: Path, out: Path, epoch: int, signum: signal.Signals
) -> subprocess.CompletedProcess[str]:
    """Resume `cosim train` into `out`, which sends itself `signum` halfway through moving
    `epoch`'s files into place; asserts the exit status `signum` gives."""
    proc = subprocess.run(
        [sys.executable, "-c", KILLING_CLI, *train_args(data, out), "--resume"],
        cwd=ROOT, capture_output=True, text=True, timeout=300, check=False,
        env={**os.environ, "KILL_AT_EPOCH": str(epoch), "KILL_WITH": signum.name},
        preexec_fn=lambda: default_disposition(signal.SIGTERM),
    )  # fmt: skip
    assert proc.returncode == EXIT_STATUS[signum], proc.stderr
    return proc


def resume_to_the_end(data: Path, out: Path) -> None:
    proc = run_cli(*train_args(data, out), "--resume")
    assert proc.returncode == 0, proc.stderr


def stopped_after_an_epoch(data: Path, out: Path, signum: signal.Signals) -> str:
    """Start `cosim train` into `out` and send it `signum` from outside at a random moment up to
    0.3 s after its first epoch was written; asserts the exit status `signum` gives, returns the
    stderr."""
    training = popen_cosim(*train_args(data, out))
    deadline = time.time() + 120
    while not (out / "last.json").exists():
        assert time.time() < deadline and training.poll() is None
        time.sleep(0.01)
    time.sleep(random.uniform(0.0, 0.3))
    training.send_signal(signum)
    _, err = training.communicate(timeout=60)
    assert training.returncode == EXIT_STATUS[signum], f"finished before the signal? {err}"
    return err


def assert_one_consistent_epoch(out: Path) -> int:
    """`out` holds one epoch's checkpoint, weights and optimizer state together, no leftover;
    returns that epoch."""
    assert not (out / ".epoch.ready").exists() and not (out / ".epoch.tmp").exists()
    model, info = load_checkpoint(out / "last.json", "cpu")  # checks the weights' sha256
    epoch = int(info.meta["epoch"])
    optimizer = torch.optim.AdamW(model.parameters())
    assert load_optimizer(out / "last.optimizer", optimizer)["epoch"] == epoch
    return epoch


@pytest.fixture(scope="module")
def reference(dataset_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The training run without interruption."""
    out = tmp_path_factory.mktemp("train") / "reference"
    proc = run_cli(*train_args(dataset_dir, out))
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.mark.slow
def test_sigkill_then_resume_gives_the_uninterrupted_result(
    dataset_dir: Path, reference: Path, tmp_path: Path
) -> None:
    out = tmp_path / "killed"
    stopped_after_an_epoch(dataset_dir, out, signal.SIGKILL)
    done = json.loads((out / "last.json").read_text())["meta"]["epoch"]
    assert done < EPOCHS - 1

    # Killed from inside while an epoch's files were half moved into place.
    killed_mid_move(dataset_dir, out, done + 1, signal.SIGKILL)
    assert (out / ".epoch.ready").is_dir()

    resume_to_the_end(dataset_dir, out)
    assert not (out / ".epoch.ready").exists() and not (out / ".epoch.tmp").exists()
    assert_same_weights(reference, out)


@pytest.mark.slow
def test_sigterm_keeps_one_consistent_epoch_and_resume_finishes(
    dataset_dir: Path, reference: Path, tmp_path: Path
) -> None:
    out = tmp_path / "stopped"
    err = stopped_after_an_epoch(dataset_dir, out, signal.SIGTERM)
    assert "Traceback" not in err and "stopped by SIGTERM" in err, err
    done = assert_one_consistent_epoch(out)
    assert done < EPOCHS - 1, "finished before it could be stopped"

    # Stopped from inside while the next epoch's files were half moved into place: the
    # command finishes the move before it exits.
    proc = killed_mid_move(dataset_dir, out, done + 1, signal.SIGTERM)
    assert "Traceback" not in proc.stderr
    assert assert_one_consistent_epoch(out) == done + 1

    resume_to_the_end(dataset_dir, out)
    assert_same_weights(reference, out)
