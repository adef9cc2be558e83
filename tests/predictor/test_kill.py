"""`cosim train` SIGKILLed for real, then `--resume`d: the same weights as an uninterrupted run."""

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
from safetensors.torch import load_file

from tests.conftest import ROOT, run_cli

EPOCHS = 6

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
            os.kill(os.getpid(), signal.SIGKILL)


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


@pytest.mark.slow
def test_sigkill_then_resume_gives_the_uninterrupted_result(
    dataset_dir: Path, tmp_path: Path
) -> None:
    reference = tmp_path / "reference"
    proc = run_cli(*train_args(dataset_dir, reference))
    assert proc.returncode == 0, proc.stderr

    # Killed from outside at a random moment after the first epoch was written.
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "cosim", *train_args(dataset_dir, out)]
    training = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + 120
    while not (out / "last.json").exists():
        assert time.time() < deadline and training.poll() is None
        time.sleep(0.01)
    time.sleep(random.uniform(0.0, 0.3))
    training.send_signal(signal.SIGKILL)
    training.communicate(timeout=30)
    assert training.returncode == -signal.SIGKILL, "finished before it could be killed"
    done = json.loads((out / "last.json").read_text())["meta"]["epoch"]
    assert done < EPOCHS - 1

    # Killed from inside while an epoch's files were half moved into place.
    proc = subprocess.run(
        [sys.executable, "-c", KILLING_CLI, *train_args(dataset_dir, out), "--resume"],
        cwd=ROOT, capture_output=True, text=True, timeout=300, check=False,
        env={**os.environ, "KILL_AT_EPOCH": str(done + 1)},
    )  # fmt: skip
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    assert (out / ".epoch.ready").is_dir()

    proc = run_cli(*train_args(dataset_dir, out), "--resume")
    assert proc.returncode == 0, proc.stderr
    assert not (out / ".epoch.ready").exists() and not (out / ".epoch.tmp").exists()
    assert_same_weights(reference, out)
