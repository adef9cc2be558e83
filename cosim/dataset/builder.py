"""Building (or finishing) a dataset folder: the lock, the shards to redo, the manifest.

The folder's lock (`.lock`, `flock`) keeps a second build out while one runs; holding it, a
build removes what a killed one left, checks the folder's options, keeps every complete shard
whose files match their checksums, simulates the others and writes `manifest.json` last.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, wait
from contextlib import contextmanager
from dataclasses import asdict
from pathlib import Path

import pyarrow.parquet as pq

from cosim.bounds import check_disk
from cosim.dataset.config import DatasetConfig, DatasetError, Shard, plan
from cosim.dataset.options import (
    OPTIONS,
    OPTIONS_FORMAT,
    OPTIONS_VERSION,
    check_options,
    check_shard,
    content_options,
)
from cosim.dataset.shards import (
    crash_seeds,
    shard_complete,
    shard_executor,
    shard_problem,
    shard_seed,
)
from predictor.contract.files import LockedError, exclusive_lock, write_json_atomic
from predictor.contract.manifest import (
    CHECKSUMS,
    DATASET_VERSION,
    MANIFEST,
    SHARD_FILES,
    shard_checksums,
    split_of,
)


@contextmanager
def _locked(out: Path) -> Iterator[None]:
    """Hold `out/.lock` for the duration; another build of the same folder is refused."""
    try:
        with exclusive_lock(out / ".lock", str(out), "cosim dataset", remove=False):
            yield
    except LockedError as err:
        raise DatasetError(str(err)) from None


def _remove_leftovers(out: Path) -> None:
    """Remove the hidden temporaries of a killed build (the lock is held: none is in use).

    With them the locks its shard runs left beside their folders (`..shard_NNNN.tmp.lock`).
    """
    for path in out.glob(".*.tmp.lock"):
        path.unlink(missing_ok=True)
    for path in out.glob(".*.tmp"):
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink()


ProgressFn = Callable[[int, int], None]
"""Called with (events in complete shards, shards running)."""


NoticeFn = Callable[[str], None]
"""Called with a one-line notice (a shard found corrupted and redone)."""


def _adopt_unchecksummed(folder: Path, notice: NoticeFn | None) -> None:
    """Give a shard renamed into place before shards carried checksums its `checksums.json`.

    Such a shard was complete when renamed (the rename came after its run); nothing older can
    verify it, so its files are trusted once and checksummed from now on.
    """
    if (folder / CHECKSUMS).exists() or not all((folder / n).is_file() for n in SHARD_FILES):
        return
    try:
        doc = json.loads((folder / "run.json").read_text())
        complete = doc["summary"]["events"] == doc["config"]["hazards"]
    except (ValueError, KeyError, TypeError):
        return
    if complete:
        write_json_atomic(folder / CHECKSUMS, shard_checksums(folder))
        if notice is not None:
            notice(f"{folder}: written before shards carried checksums; checksummed now")


def build(
    config: DatasetConfig,
    out: Path,
    *,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: ProgressFn | None = None,
    notice: NoticeFn | None = None,
) -> dict[str, object]:
    """Make (or finish) the dataset `config` in `out` and return its manifest.

    `backend`, `workers` and `address` choose where the shards run (`shard_executor`); the
    dataset does not depend on them. `progress` hears of the shards, `notice` of a shard found
    broken and simulated again.

    Raises:
        DatasetError: a shard's run failed, another build holds the folder, or its complete
            shards were made with other options.
        BoundsError: the events left to simulate would not fit the free disk space
            (`cosim.bounds.check_disk`; nothing simulated or removed).
    """
    out = out.resolve()  # Ray workers need not share this process's working directory
    # Before the folder is made and the plan drawn up (1e11 events are 5e8 shards): at least
    # the events beyond the shards the folder may hold already must fit its disk.
    held = sum(1 for p in out.glob("shard_*") if p.is_dir()) if out.is_dir() else 0
    check_disk(max(config.events - held * config.events_per_shard, 0), out)
    out.mkdir(parents=True, exist_ok=True)
    with _locked(out):
        _remove_leftovers(out)
        check_options(out, config)  # before anything is removed or simulated
        shards = plan(config)
        beyond = sorted(
            p.name
            for p in out.glob("shard_*")
            if p.is_dir() and p.name not in {s.path for s in shards} and shard_complete(p)
        )
        if beyond:
            raise DatasetError(
                f"{out}: holds complete shards beyond the {config.events} events asked for "
                f"({', '.join(beyond)}); a dataset is never shrunk: use the --events it was "
                "made with or more, or build into another folder"
            )
        todo: list[Shard] = []
        redo: list[tuple[Path, str]] = []
        for s in shards:
            folder = out / s.path
            _adopt_unchecksummed(folder, notice)
            problem = shard_problem(folder) if folder.exists() else "absent"
            if problem is None:
                if check_shard(folder, s):
                    continue
                problem = f"fewer events than the {s.events} now planned (a larger --events)"
            todo.append(s)
            if folder.exists():
                redo.append((folder, problem))
        # What is left to simulate must fit the disk (a rerun that finishes a build counts
        # only that), checked before a shard to redo is removed.
        check_disk(sum(s.events for s in todo), out)
        for folder, problem in redo:
            if notice is not None:
                notice(f"{folder}: {problem}; simulating it again")
            shutil.rmtree(folder)
        options = {"format": OPTIONS_FORMAT, "version": OPTIONS_VERSION, **content_options(config)}
        write_json_atomic(out / OPTIONS, options)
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
        manifest = make_manifest(out, shards, config)
        manifest["wall_time"] = time.perf_counter() - t0
        write_json_atomic(out / MANIFEST, manifest)
    return manifest


def make_manifest(out: Path, shards: list[Shard], config: DatasetConfig) -> dict[str, object]:
    """Checksums of every shard file (its verified `checksums.json`) and every event's split."""
    split: dict[str, list[int]] = {"train": [], "val": [], "test": [], "holdout": []}
    entries = []
    for s in shards:
        folder = out / s.path
        ids = pq.read_table(folder / "events.parquet", columns=["event_id"])["event_id"]
        for eid in ids.to_pylist():
            split["holdout" if s.net == config.holdout_net else split_of(eid)].append(eid)
        made_with = shard_seed(folder)
        seeds = crash_seeds(s)
        entries.append(
            {
                **asdict(s),
                "seed": made_with,
                # the seeds SUMO crashed on before (`run_shard`); absent when none did
                **(
                    {"crashed_seeds": seeds[: seeds.index(made_with)]}
                    if made_with != s.seed
                    else {}
                ),
                "path": s.path,
                "first_event_id": s.first_event_id,
                "files": json.loads((folder / CHECKSUMS).read_text()),
            }
        )
    return {
        "version": DATASET_VERSION,
        "nets": list(config.nets),
        "events": config.events,
        "seed": config.seed,
        "holdout_net": config.holdout_net,
        "drivers": config.drivers,
        "shards": entries,
        "split": {k: sorted(v) for k, v in split.items()},
    }
