"""The code before a change, timed beside today's in one run: a worker on another revision.

`before_tree(rev, folder)` extracts the repository at `rev` (`git archive`); `Worker(tree)`
runs `tools/bench_worker.py` (this tree's) in a process whose `predictor` and `cosim` are that
tree's. The benchmark asks the workers (and itself) for a few timed calls at a time, in turn,
so that a change of load on a shared machine falls on every candidate alike; each worker times
its own calls in its own CPU time, and every process is pinned to the same core.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tarfile
from io import BytesIO
from pathlib import Path
from typing import Any

BEFORE = "ddfee4b"
"""Issue 19's speed work began on this commit of main: the code `before` is timed from."""
ROOT = Path(__file__).resolve().parents[1]
WORKER = Path(__file__).with_name("bench_worker.py")


def before_tree(rev: str, folder: Path) -> Path:
    """The repository's files at `rev` under `folder` (created), for a `Worker`."""
    archive = subprocess.run(
        ["git", "archive", "--format=tar", rev, "predictor", "cosim", "risk", "sumo_nets"],
        cwd=ROOT,
        check=True,
        capture_output=True,
    ).stdout
    folder.mkdir(parents=True, exist_ok=True)
    with tarfile.open(fileobj=BytesIO(archive)) as tar:
        tar.extractall(folder, filter="data")
    return folder


class Worker:
    """A `tools/bench_worker.py` process on the packages of `tree`, answering requests.

    Args:
        tree: the folder whose `predictor`, `cosim` and `risk` it imports.
        label: its name in error messages.
        env: extra environment variables (a cache folder of its own, say).
    """

    def __init__(self, tree: Path, label: str, env: dict[str, str] | None = None) -> None:
        self.label = label
        environ = {**os.environ, **(env or {}), "PYTHONPATH": str(tree)}
        self.proc = subprocess.Popen(
            [sys.executable, str(WORKER)],
            cwd=tree,
            env=environ,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )

    def call(self, op: str, **args: Any) -> Any:
        """The worker's answer to `op` with `args` (`tools.bench_worker.OPS`)."""
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(json.dumps({"op": op, **args}) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the {self.label} worker died (its stderr is above)")
        answer = json.loads(line)
        if "error" in answer:
            raise RuntimeError(f"the {self.label} worker: {answer['error']}")
        return answer["result"]

    def close(self) -> None:
        """End the worker."""
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        self.proc.wait(timeout=60)

    def __enter__(self) -> Worker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
