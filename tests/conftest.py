"""Shared fixtures: real SUMO runs recorded once per test session."""

from __future__ import annotations

import signal
import subprocess
import sys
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


def default_disposition(signum: int) -> None:
    """In a child about to run (`preexec_fn`): the default action for `signum`.

    A suite started in the background of a non-interactive shell ignores SIGINT, and a child
    inherits that; a test that sends a signal gives it the default, as a terminal would.
    """
    signal.signal(signum, signal.SIG_DFL)


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT
