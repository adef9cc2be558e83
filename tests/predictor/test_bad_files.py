"""`cosim train` given bad files on purpose: malformed tables, corrupted or foreign checkpoints
(a torch.save pickle renamed to .safetensors included). Each: a one-line error naming the file
and the problem, exit status 1, and no file anywhere changed."""

from __future__ import annotations

import hashlib
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest
import torch

from tests.conftest import run_cli


def snapshot(folder: Path) -> dict[str, str]:
    """sha256 of every file under `folder`, by relative path."""
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def error_line(stderr: str) -> str:
    lines = [ln for ln in stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    return lines[0]


def train_args(data: Path, out: Path, epochs: int = 2) -> list[str]:
    return ["train", "--data", str(data), "--out", str(out), "--model", "gru",
            "--epochs", str(epochs), "--batch-size", "2"]  # fmt: skip


def truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 3])


def foreign_table(path: Path) -> None:
    shutil.copy(path.with_name("lanes.parquet"), path)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "spoil", "problem"),
    [
        ("tracks.parquet", truncate, "not a readable Parquet table"),
        ("events.parquet", lambda p: p.write_bytes(b""), "not a readable Parquet table"),
        ("tracks.parquet", foreign_table, "missing columns event_id"),
    ],
)
def test_malformed_tables(
    run_dir: Path, tmp_path: Path, name: str, spoil: Callable[[Path], None], problem: str
) -> None:
    data = tmp_path / "run"
    shutil.copytree(run_dir, data, ignore=shutil.ignore_patterns(".predictor_cache"))
    spoil(data / name)
    before = snapshot(data)
    proc = run_cli(*train_args(data, tmp_path / "model"))
    assert proc.returncode == 1
    line = error_line(proc.stderr)
    assert str(data / name) in line and problem in line, line
    assert snapshot(data) == before
    assert not (tmp_path / "model").exists()


@pytest.fixture(scope="module")
def trained(dataset_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("trained") / "model"
    proc = run_cli(*train_args(dataset_dir, out, epochs=1))
    assert proc.returncode == 0, proc.stderr
    return out


def pickle_renamed(path: Path) -> None:
    torch.save({"weight": torch.zeros(2)}, path)  # what an unsafe loader would execute


def foreign_json(path: Path) -> None:
    path.write_text('{"version": 1, "shards": [], "split": {}}')


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "spoil", "problem"),
    [
        ("last.safetensors", pickle_renamed, "a pickle or torch.save archive"),
        ("last.safetensors", truncate, "not a"),
        ("last.json", foreign_json, "not a predictor checkpoint"),
        ("last.json", truncate, "not readable JSON"),
        ("last.optimizer.safetensors", pickle_renamed, "a pickle or torch.save archive"),
    ],
)
def test_corrupted_or_foreign_checkpoints_are_refused_on_resume(
    dataset_dir: Path,
    trained: Path,
    tmp_path: Path,
    name: str,
    spoil: Callable[[Path], None],
    problem: str,
) -> None:
    out = tmp_path / "model"
    shutil.copytree(trained, out)
    spoil(out / name)
    before = snapshot(out)
    proc = run_cli(*train_args(dataset_dir, out), "--resume")
    assert proc.returncode == 1
    line = error_line(proc.stderr)
    assert str(out / name) in line and problem in line, line
    assert snapshot(out) == before
