"""`cosim dataset`: many hazard runs in parallel processes, one shard folder each, a manifest.

Each shard is an ordinary `cosim run --hazards K` folder, simulated in its own process
(libsumo allows one simulation per process), written to a hidden temporary folder and renamed
into place when complete. The plan of shards (network, seed, first event id, event count) is a
pure function of the arguments, so the same arguments give the same dataset whatever the worker
count, and a rerun skips the shards that are complete. `manifest.json` is written last.

Where the shard jobs run is the backend's business (`shard_executor`): `local`, a pool of
processes on this machine, or `ray`, the same `run_shard` calls as Ray tasks of one CPU each on
a Ray cluster (the `cluster` extra). With Ray, every node needs the project installed and the
dataset folder on a file system all nodes share (the shards are written where `out` points).

Manifest (`DATASET_VERSION` 1):

    {"version": 1, "nets": [...], "events": N, "seed": S, "holdout_net": null | name,
     "shards": [{"path": "shard_0003", "net": ..., "seed": ..., "first_event_id": ...,
                 "events": K, "files": {"events.parquet": sha256, ...}}],
     "split": {"train": [ids], "val": [...], "test": [...], "holdout": [...]}}

The split is by event id: sha256 of the id decides (80 % train, 10 % val, 10 % test), so it does
not depend on shard boundaries; with `holdout_net` every event of that network goes to
`holdout` and none to training.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq

from cosim.schema import write_text_atomic

DATASET_VERSION = 1
SHARD_FILES = ("events.parquet", "tracks.parquet", "lanes.parquet", "run.json")
EVENT_ID_STRIDE = 1_000_000
"""Shard i numbers its events from i * EVENT_ID_STRIDE: unique across the dataset."""
BACKENDS = ("local", "ray")
"""Where the shard jobs run: this machine's processes, or a Ray cluster."""
LOCAL_WORKERS = 2
"""Shards at once on the local backend unless told otherwise."""


@dataclass(frozen=True)
class Shard:
    """One planned run."""

    index: int
    net: str
    seed: int
    events: int
    targets: int = 8

    @property
    def path(self) -> str:
        """Folder name inside the dataset."""
        return f"shard_{self.index:04d}"

    @property
    def first_event_id(self) -> int:
        """Its first event id."""
        return self.index * EVENT_ID_STRIDE


def plan(nets: list[str], events: int, seed: int, per_shard: int, targets: int = 8) -> list[Shard]:
    """Shards of at most `per_shard` events, networks taken in turn, seeds derived from `seed`.

    Each run drives `targets` target vehicles: more targets, more events per simulated second
    (docs/benchmarks.md), at no cost to the events themselves, which are per target.
    """
    shards = []
    left = events
    i = 0
    while left > 0:
        n = min(per_shard, left)
        shards.append(
            Shard(
                index=i, net=nets[i % len(nets)], seed=seed * 10_000 + i, events=n, targets=targets
            )
        )
        left -= n
        i += 1
    return shards


def sha256(path: Path) -> str:
    """Hex digest of a file."""
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def split_of(event_id: int) -> str:
    """`train`, `val` or `test` for an event id (deterministic, independent of shards)."""
    u = int(hashlib.sha256(str(event_id).encode()).hexdigest()[:8], 16) / 2**32
    return "train" if u < 0.8 else "val" if u < 0.9 else "test"


def shard_complete(folder: Path) -> bool:
    """A shard folder is complete when every file is there and its run finished its events."""
    if not all((folder / name).is_file() for name in SHARD_FILES):
        return False
    try:
        summary = json.loads((folder / "run.json").read_text())["summary"]
        config = json.loads((folder / "run.json").read_text())["config"]
        wanted = config["hazards"]
    except (ValueError, KeyError):
        return False
    return bool(summary["events"] == wanted)


def run_shard(shard: Shard, out: Path, backend: str = "libsumo") -> Path:
    """Simulate one shard in its own process; the folder appears only when complete."""
    final = out / shard.path
    tmp = out / f".{shard.path}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    cmd = [
        sys.executable, "-m", "cosim", "run", "--net", shard.net, "--hazards", str(shard.events),
        "--seed", str(shard.seed), "--targets", str(shard.targets),
        "--first-event-id", str(shard.first_event_id),
        "--backend", backend, "--out", str(tmp),
    ]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"shard {shard.path} ({shard.net}, seed {shard.seed}) failed: {tail}")
    os.replace(tmp, final)
    return final


ProgressFn = Callable[[int, int], None]
"""Called with (events in complete shards, shards running)."""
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
        with ThreadPoolExecutor(max_workers=slots) as pool:
            yield (lambda shard, out: pool.submit(run_shard, shard, out)), slots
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


def build(
    out: Path,
    nets: list[str],
    events: int,
    workers: int | None = None,
    seed: int = 0,
    per_shard: int = 200,
    holdout_net: str | None = None,
    progress: ProgressFn | None = None,
    targets: int = 8,
    backend: str = "local",
    address: str | None = None,
) -> dict[str, object]:
    """Make (or finish) the dataset in `out` and return its manifest.

    `workers`, `backend` and `address` choose where the shards run (`shard_executor`); the
    dataset does not depend on them.
    """
    if holdout_net is not None and holdout_net not in nets:
        raise ValueError(f"--holdout-net {holdout_net} is not among --nets {','.join(nets)}")
    out = out.resolve()  # Ray workers need not share this process's working directory
    out.mkdir(parents=True, exist_ok=True)
    shards = plan(nets, events, seed, per_shard, targets)
    todo = [s for s in shards if not shard_complete(out / s.path)]
    done_events = sum(s.events for s in shards if s not in todo)
    t0 = time.perf_counter()
    with shard_executor(backend, workers, address) as (submit, slots):
        running: dict[Future[Path], Shard] = {}
        while todo or running:
            while todo and len(running) < slots:
                shard = todo.pop(0)
                running[submit(shard, out)] = shard
            if progress is not None:
                progress(done_events, len(running))
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for fut in finished:
                shard = running.pop(fut)
                fut.result()  # raises the shard's error
                done_events += shard.events
        if progress is not None:
            progress(done_events, 0)
    manifest = make_manifest(out, shards, nets, events, seed, holdout_net)
    manifest["wall_time"] = time.perf_counter() - t0
    write_text_atomic(out / "manifest.json", json.dumps(manifest, indent=1) + "\n")
    return manifest


def make_manifest(
    out: Path,
    shards: list[Shard],
    nets: list[str],
    events: int,
    seed: int,
    holdout_net: str | None,
) -> dict[str, object]:
    """Checksums of every shard file and the split of every event id."""
    split: dict[str, list[int]] = {"train": [], "val": [], "test": [], "holdout": []}
    entries = []
    for s in shards:
        folder = out / s.path
        ids = pq.read_table(folder / "events.parquet", columns=["event_id"])["event_id"]
        for eid in ids.to_pylist():
            split["holdout" if s.net == holdout_net else split_of(eid)].append(eid)
        entries.append(
            {
                **asdict(s),
                "path": s.path,
                "first_event_id": s.first_event_id,
                "files": {name: sha256(folder / name) for name in SHARD_FILES},
            }
        )
    return {
        "version": DATASET_VERSION,
        "nets": nets,
        "events": events,
        "seed": seed,
        "holdout_net": holdout_net,
        "shards": entries,
        "split": {k: sorted(v) for k, v in split.items()},
    }
