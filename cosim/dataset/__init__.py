"""`cosim dataset`: many hazard runs in parallel processes, one shard folder each, a manifest.

Each shard is an ordinary `cosim run --hazards K` folder, simulated in its own process
(libsumo allows one simulation per process), written to a hidden temporary folder and renamed
into place when complete. The plan of shards (network, seed, first event id, event count) is a
pure function of the arguments, so the same arguments give the same dataset whatever the worker
count, and a rerun skips the shards that are complete. `manifest.json` is written last.

Killed at any moment (SIGKILL included) and rerun with the same arguments, it finishes the same
dataset: before the rename, `checksums.json` (sha256 of every file of the shard) is written
inside the shard, and a rerun verifies every complete shard against it, redoing one whose files
no longer match. The shard processes die with the parent (Linux `PR_SET_PDEATHSIG`), so a killed
build leaves no run writing behind it; a lock (`.lock`) keeps a second build out of the folder
while one runs, and a rerun removes what a killed one left (hidden temporary folders and files).

Stopped by SIGTERM or Ctrl-C (`KeyboardInterrupt`, see `cosim.cli.common.StopSignals`), a local
build stops its shard runs with SIGTERM, waits for them and removes their unfinished folders:
what is left is the complete shards, the same as a rerun would keep, and no manifest.

Where the shard jobs run is the backend's business (`shard_executor`): `local`, a pool of
processes on this machine, or `ray`, the same `run_shard` calls as Ray tasks of one CPU each on
a Ray cluster (the `cluster` extra). With Ray, every node needs the project installed and the
dataset folder on a file system all nodes share (the shards are written where `out` points).

The manifest's format, the split rule (80/10/10 by a hash of the event id, independent of
shard boundaries) and the shard checksums are the data contract's (`predictor.contract.manifest`);
with `holdout_net` every event of that network goes to `holdout` and none to training.

`drivers` is the driver population of every shard (`cosim.drivers.POPULATIONS`); a manifest or
a shard's `run.json` without it is from before populations had names, made by `v1`.

A folder remembers what it is a build of: `dataset.json` (`OPTIONS`), written when a build
begins, holds the options that decide the content (nets, holdout net, seed, events per shard,
targets, drivers) and this code's version, and every complete shard's `run.json` its own
network, seed, targets, event numbering, drivers and version. A build with other options is
refused with one line that names each difference, before anything is removed or simulated;
a folder finished before `dataset.json` existed is checked against its manifest and shards.

What a dataset is, is one frozen `DatasetConfig`; where its shards run (backend, workers,
cluster address) are arguments of `build` of their own, since the dataset does not depend on
them.

| module | what |
|---|---|
| `config` | `DatasetConfig`, `Shard`, `plan`, `DatasetError` |
| `shards` | one shard's run (`run_shard`, the crash retry, `ShardRuns`), its checks, the backends |
| `options` | `dataset.json` and the refusal of a build with other options |
| `builder` | `build`: the folder's lock, leftovers, disk check, the shards to redo, the manifest |

Everything is importable from `cosim.dataset` itself.
"""

from cosim.dataset.builder import NoticeFn, ProgressFn, build, make_manifest
from cosim.dataset.config import EVENT_ID_STRIDE, DatasetConfig, DatasetError, Shard, plan
from cosim.dataset.options import (
    OPTION_FLAGS,
    OPTIONS,
    check_options,
    check_shard,
    content_options,
    recorded_options,
)
from cosim.dataset.shards import (
    BACKENDS,
    CRASH_RETRIES,
    CRASH_SEED_STRIDE,
    CRASH_SIGNALS,
    LOCAL_WORKERS,
    PARENT_ENV,
    ShardRuns,
    crash_seeds,
    die_with_parent,
    run_shard,
    shard_complete,
    shard_drivers,
    shard_executor,
    shard_problem,
    shard_seed,
)

__all__ = [
    "BACKENDS",
    "CRASH_RETRIES",
    "CRASH_SEED_STRIDE",
    "CRASH_SIGNALS",
    "EVENT_ID_STRIDE",
    "LOCAL_WORKERS",
    "OPTIONS",
    "OPTION_FLAGS",
    "PARENT_ENV",
    "DatasetConfig",
    "DatasetError",
    "NoticeFn",
    "ProgressFn",
    "Shard",
    "ShardRuns",
    "build",
    "check_options",
    "check_shard",
    "content_options",
    "crash_seeds",
    "die_with_parent",
    "make_manifest",
    "plan",
    "recorded_options",
    "run_shard",
    "shard_complete",
    "shard_drivers",
    "shard_executor",
    "shard_problem",
    "shard_seed",
]
