"""Running one shard: its `cosim run` process, retried on another seed when SUMO crashes.

A shard is an ordinary `cosim run --hazards K` folder, simulated in its own process (libsumo
allows one simulation per process), written to a hidden temporary folder and renamed into
place when complete, with `checksums.json` (sha256 of every file) written inside it first.
The shard processes die with the parent (Linux `PR_SET_PDEATHSIG`), so a killed build leaves no
run writing behind it; a stopped one (`ShardRuns.stop`) sends them SIGTERM. Where the shard
jobs run is `shard_executor`'s business: a local pool of processes, or Ray tasks.
"""

from __future__ import annotations

import ctypes
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from cosim.dataset.config import DatasetError, Shard
from predictor.contract.files import sync_folder, write_json_atomic
from predictor.contract.manifest import (
    CHECKSUMS,
    OPTIONAL_SHARD_FILES,
    SHARD_FILES,
    shard_checksums,
    shard_file_matches,
)

PARENT_ENV = "COSIM_DIE_WITH_PARENT"
"""Set to the parent's pid for a shard process: it asks the kernel to kill it with the parent."""
CRASH_SEED_STRIDE = 100_000_000
"""A shard whose SUMO crashed is simulated again with its seed + k * this (k = 1, 2): beyond
every planned seed (`seed * 10_000 + i`) of any base seed below 10,000."""
CRASH_RETRIES = 2
"""How many other seeds a shard gets after SUMO crashed on one; then the build fails."""
CRASH_SIGNALS = frozenset(
    {signal.SIGSEGV, signal.SIGABRT, signal.SIGBUS, signal.SIGFPE, signal.SIGILL}
)
"""The deaths of a `cosim run` that are SUMO crashing (libsumo runs in the process), not a stop:
libsumo 1.28 segfaults in its lane-change model (LC2013) about once in 20 shards of 200 v3
events (`cosim run --net ring_merge --hazards 200 --seed 16 --targets 8 --drivers v3
--first-event-id 16000000` at 2194.1 s). A crash is deterministic: the same seed crashes again."""
BACKENDS = ("local", "ray")
"""Where the shard jobs run: this machine's processes, or a Ray cluster."""
LOCAL_WORKERS = 2
"""Shards at once on the local backend unless told otherwise."""


def shard_problem(folder: Path) -> str | None:
    """Why a shard folder is not a complete, intact shard; None when it is.

    Complete: every file there, its run finished all its events, and every file matches the
    sha256 of the shard's `checksums.json`.
    """
    missing = [name for name in (*SHARD_FILES, CHECKSUMS) if not (folder / name).is_file()]
    if missing:
        return f"missing {', '.join(missing)}"
    try:
        doc = json.loads((folder / "run.json").read_text())
        done, wanted = doc["summary"]["events"], doc["config"]["hazards"]
        checksums = json.loads((folder / CHECKSUMS).read_text())
    except (ValueError, KeyError, TypeError) as err:
        return f"unreadable run.json or {CHECKSUMS} ({err})"
    if done != wanted:
        return f"its run recorded {done} of {wanted} events"
    if not isinstance(checksums, dict):
        return f"{CHECKSUMS} is not a mapping"
    optional = [name for name in OPTIONAL_SHARD_FILES if name in checksums]
    if gone := [name for name in optional if not (folder / name).is_file()]:
        return f"missing {', '.join(gone)}"
    wrong = [
        n for n in (*SHARD_FILES, *optional) if not shard_file_matches(folder, n, checksums.get(n))
    ]
    if wrong:
        return f"{', '.join(wrong)} no longer match {CHECKSUMS}"
    return None


def shard_drivers(folder: Path) -> str:
    """The driver population a complete shard was made by (`v1` if its run.json names none)."""
    doc = json.loads((folder / "run.json").read_text())
    drivers = doc["config"].get("drivers", "v1")
    return str(drivers)


def shard_complete(folder: Path) -> bool:
    """A shard folder is complete and its files match their checksums."""
    return shard_problem(folder) is None


def die_with_parent() -> None:
    """In a shard process: be killed when the `cosim dataset` that started it dies.

    Does nothing unless `PARENT_ENV` is set (to the parent's pid) or off Linux. Without it a
    SIGKILLed build would leave its shard runs going, writing into folders a rerun reuses.
    """
    parent = os.environ.get(PARENT_ENV)
    if parent is None or not sys.platform.startswith("linux"):
        return
    pr_set_pdeathsig = 1
    ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != int(parent):  # the parent died before the request took effect
        os.kill(os.getpid(), signal.SIGKILL)


class ShardRuns:
    """The `cosim run` processes of the shards running in this process, so a stop can end them.

    `stop` sends each SIGTERM (each saves and exits, and `run_shard` removes its folder) and
    refuses to start more.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._running: set[subprocess.Popen[str]] = set()
        self._stopped = False

    def run(self, cmd: list[str], env: dict[str, str]) -> subprocess.CompletedProcess[str]:
        """Run `cmd` to its end, its output captured; raises `DatasetError` once stopped."""
        with self._lock:
            if self._stopped:
                raise DatasetError("the build was stopped before this shard began")
            proc = subprocess.Popen(
                cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
            )
            self._running.add(proc)
        try:
            stdout, stderr = proc.communicate()
        finally:
            with self._lock:
                self._running.discard(proc)
        return subprocess.CompletedProcess(cmd, proc.returncode, stdout, stderr)

    def stop(self) -> None:
        """SIGTERM every running shard process; start no other."""
        with self._lock:
            self._stopped = True
            for proc in self._running:
                proc.send_signal(signal.SIGTERM)


def run_shard(
    shard: Shard, out: Path, backend: str = "libsumo", runs: ShardRuns | None = None
) -> Path:
    """Simulate one shard in its own process; the folder appears only when complete.

    `runs` keeps track of the process, for a build that may be stopped (`ShardRuns.stop`).
    If SUMO crashes (`CRASH_SIGNALS`), the shard is simulated again with the next of its
    `crash_seeds`, up to `CRASH_RETRIES` times; its run.json records the seed that made it and
    the manifest the seeds that crashed (`make_manifest`).
    """
    final = out / shard.path
    tmp = out / f".{shard.path}.tmp"
    for seed in crash_seeds(shard):
        shutil.rmtree(tmp, ignore_errors=True)
        cmd = [
            sys.executable, "-m", "cosim", "run", "--net", shard.net,
            "--hazards", str(shard.events), "--seed", str(seed), "--targets", str(shard.targets),
            "--first-event-id", str(shard.first_event_id), "--drivers", shard.drivers,
            "--backend", backend, "--out", str(tmp),
            "--predictor", "none",  # a dataset needs no predictions, and runs faster without
        ]  # fmt: skip
        env = {**os.environ, PARENT_ENV: str(os.getpid())}
        proc = (runs or ShardRuns()).run(cmd, env)
        if proc.returncode == 0:
            break
        shutil.rmtree(tmp, ignore_errors=True)  # frees the space a full disk needs
        crashed = -proc.returncode in CRASH_SIGNALS
        if crashed and seed != crash_seeds(shard)[-1]:
            continue
        if proc.returncode < 0:
            why = f"killed by {signal.Signals(-proc.returncode).name}"
            why += " (SUMO crashed on every seed it was given)" if crashed else ""
        else:
            why = (proc.stderr.strip().splitlines() or ["no output"])[-1].removeprefix("error: ")
        raise DatasetError(f"shard {shard.path} ({shard.net}, seed {seed}) failed: {why}")
    try:
        write_json_atomic(tmp / CHECKSUMS, shard_checksums(tmp))
        sync_folder(tmp)  # the shard's files were fsynced as they were renamed into `tmp`
    except OSError as err:  # a full disk after the run: no half-made shard left behind
        shutil.rmtree(tmp, ignore_errors=True)
        raise DatasetError(f"shard {shard.path}: could not write its {CHECKSUMS} ({err})") from None
    os.replace(tmp, final)
    sync_folder(out)
    return final


def crash_seeds(shard: Shard) -> list[int]:
    """The seeds a shard is simulated with, in turn, while SUMO crashes: its own first."""
    return [shard.seed + k * CRASH_SEED_STRIDE for k in range(CRASH_RETRIES + 1)]


def shard_seed(folder: Path) -> int:
    """The SUMO seed a complete shard was made with (its run.json)."""
    return int(json.loads((folder / "run.json").read_text())["config"]["seed"])


SubmitFn = Callable[[Shard, Path], "Future[Path]"]
"""Starts `run_shard(shard, out)` somewhere; its future gives the shard folder."""


@contextmanager
def shard_executor(
    backend: str = "local", workers: int | None = None, address: str | None = None
) -> Iterator[tuple[SubmitFn, int]]:
    """A way to run shard jobs: `(submit, slots)`, slots being the shards to run at once.

    Args:
        backend: `local` (threads, each waiting on its `cosim run` process) or `ray` (one Ray
            task of one CPU per shard, the same `run_shard`).
        workers: shards at once; default: `LOCAL_WORKERS` locally, the cluster's CPUs on Ray.
        address: the Ray cluster (`auto`, `ray://host:10001`, `host:6379`); default: the one
            in `RAY_ADDRESS`, else a local Ray instance started for this call and stopped after
            it. Ignored by `local`.

    Raises:
        ValueError: an unknown backend.
        RuntimeError: `ray` without Ray installed.
    """
    if backend == "local":
        slots = workers or LOCAL_WORKERS
        runs = ShardRuns()
        with ThreadPoolExecutor(max_workers=slots) as pool:
            try:
                yield (lambda shard, out: pool.submit(run_shard, shard, out, runs=runs)), slots
            except KeyboardInterrupt:
                # Stopped (SIGTERM, Ctrl-C): end the shard runs; leaving the pool waits for
                # them, and each removes its unfinished folder.
                runs.stop()
                raise
    elif backend == "ray":
        try:
            import ray
        except ImportError as err:
            raise RuntimeError(
                "--backend ray needs Ray: pip install 'riskaware-cosim[cluster]'"
            ) from err
        started = not ray.is_initialized()
        if started:
            # "local": a new instance, never some other cluster that happens to run here.
            where = address or os.environ.get("RAY_ADDRESS") or "local"
            ray.init(address=where, include_dashboard=False, log_to_driver=False)
        try:
            # A failed `cosim run` is not retried: it is deterministic and would fail again.
            task: Any = ray.remote(num_cpus=1, max_retries=0)(run_shard)
            slots = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))

            def submit(shard: Shard, out: Path) -> Future[Path]:
                # A shard's own error, not Ray's wrapper of it with the remote traceback.
                result: Future[Path] = Future()

                def settle(ref: Future[Path]) -> None:
                    try:
                        result.set_result(ref.result())
                    except Exception as err:
                        result.set_exception(getattr(err, "cause", None) or err)

                task.remote(shard, out).future().add_done_callback(settle)
                return result

            yield submit, slots
        finally:
            if started:
                ray.shutdown()
    else:
        raise ValueError(f"unknown backend {backend!r}: use {' or '.join(BACKENDS)}")
