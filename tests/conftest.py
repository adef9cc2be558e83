"""Shared fixtures: real SUMO runs recorded once per test session."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run_cli(
    *args: str, cwd: Path | None = None, timeout: float = 300
) -> subprocess.CompletedProcess[str]:
    """Run the real `cosim` command line in a fresh process (libsumo: one sim per process)."""
    return subprocess.run(
        [sys.executable, "-m", "cosim", *args],
        capture_output=True,
        text=True,
        cwd=cwd or ROOT,
        timeout=timeout,
        check=False,
    )


def popen_cosim(*args: str, sig: int = signal.SIGTERM) -> subprocess.Popen[str]:
    """A `cosim` process to signal (the signal's default action restored in it)."""
    return subprocess.Popen(
        [sys.executable, "-m", "cosim", *args],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: default_disposition(sig),
    )  # fmt: skip


def cli_made(factory: pytest.TempPathFactory, name: str, *args: str) -> Path:
    """What `cosim ARGS --out OUT` made, OUT a new `name` in a fresh temporary folder (for a
    module's fixture: a run, a dataset, a recording); asserts it succeeded."""
    out = factory.mktemp(name) / name
    proc = run_cli(*args, "--out", str(out))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out


def ring_merge_run(
    out: Path, hazards: int, seed: int, *args: str
) -> subprocess.CompletedProcess[str]:
    """`cosim run` of `hazards` hazard events on `ring_merge` with `seed`, no predictor, into
    `out` (and `args`); asserts it succeeded."""
    proc = run_cli(
        "run", "--predictor", "none", "--net", "ring_merge", "--hazards", str(hazards),
        "--seed", str(seed), "--out", str(out), *args,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc


def tmpfs(folder: Path, size: str) -> Iterator[Path]:
    """A tmpfs of `size` (`180k`) mounted at the new `folder` for a fixture; unmounted after.

    For the full-disk tests: the container allows `mount -t tmpfs` as root; elsewhere the
    test that uses it skips.
    """
    folder.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)],
                          capture_output=True, text=True, check=False)  # fmt: skip
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({done.stderr.strip()})")
    yield folder
    subprocess.run(["umount", "-l", str(folder)], check=False)


def default_disposition(signum: int) -> None:
    """In a child about to run (`preexec_fn`): the default action for `signum`.

    A suite started in the background of a non-interactive shell ignores SIGINT, and a child
    inherits that; a test that sends a signal gives it the default, as a terminal would.
    """
    signal.signal(signum, signal.SIG_DFL)


def wait_for_file(
    folder: Path,
    pattern: str,
    min_size: int = -1,
    proc: subprocess.Popen[str] | subprocess.Popen[bytes] | None = None,
    timeout: float = 120,
) -> Path:
    """The first file matching `pattern` in `folder` that holds more than `min_size` bytes.

    Waits for it (any size by default: until the file exists).

    How the kill and signal tests find the moment a run is mid-write, not after a fixed time:
    on a busy machine the start alone can take seconds. Fails if `proc` exits first or after
    `timeout` s.
    """
    deadline = time.time() + timeout
    while True:
        for path in folder.glob(pattern):
            try:
                if path.stat().st_size > min_size:
                    return path
            except FileNotFoundError:  # renamed between the listing and the stat
                continue
        assert proc is None or proc.poll() is None, f"exited ({proc.returncode}) before {pattern}"
        assert time.time() < deadline, f"no {pattern} over {min_size} bytes in {folder}"
        time.sleep(0.05)


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT
