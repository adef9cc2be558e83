"""A dataset folder remembers what it is a build of, and a build with other options is refused.

`dataset.json` (`OPTIONS`), written when a build begins, holds the options that decide the
content and this code's version; every complete shard's `run.json` holds its own network,
seed, targets, event numbering, drivers and version. Both are compared before anything is
removed or simulated, and every difference is named in one line; a folder finished before
`dataset.json` existed is checked against its manifest and its shards.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import cosim
from cosim.dataset.config import DatasetError, Shard
from cosim.dataset.shards import crash_seeds
from predictor.contract.files import read_versioned_json
from predictor.contract.manifest import DATASET_VERSION, MANIFEST

if TYPE_CHECKING:
    from cosim.dataset.config import DatasetConfig

OPTIONS = "dataset.json"
"""In a dataset folder: the options that decide its content (`content_options`), written when
its first build begins; a build with other options is refused (`check_options`)."""
OPTIONS_FORMAT = "cosim-dataset-options"
OPTIONS_VERSION = 1
OPTION_FLAGS = {
    "nets": "--nets",
    "holdout_net": "--holdout-net",
    "seed": "--seed",
    "events_per_shard": "--events-per-shard",
    "targets": "--targets",
    "drivers": "--drivers",
    "cosim_version": "cosim",
}
"""Each option of `OPTIONS`, as the messages name it. `--events` is not one: a rerun with more
events extends the dataset (its last shard simulated again if it grew), one with fewer is
refused where it would drop complete shards (`check_shard`)."""


def content_options(config: DatasetConfig) -> dict[str, object]:
    """The options of `config` that decide what the dataset holds, and this code's version."""
    return {
        "nets": list(config.nets),
        "holdout_net": config.holdout_net,
        "seed": config.seed,
        "events_per_shard": config.events_per_shard,
        "targets": config.targets,
        "drivers": config.drivers,
        "cosim_version": cosim.__version__,
    }


def recorded_options(out: Path) -> dict[str, object]:
    """What a dataset folder says it was made with: its `OPTIONS`, else its manifest's figures.

    A dataset finished before `OPTIONS` existed has only its manifest: nets, holdout net, seed,
    drivers (`v1` if it names none) and its shards' targets, and its events per shard if it has
    more than one shard. An option it cannot tell is left out; a folder with neither file
    (a first build, or one killed before this code) tells nothing.

    Raises:
        DatasetError: the file is not readable, or of another format.
    """
    try:
        if (out / OPTIONS).exists():
            doc = read_versioned_json(
                out / OPTIONS, "a dataset's options", OPTIONS_FORMAT, OPTIONS_VERSION
            )
            return {k: doc[k] for k in OPTION_FLAGS if k in doc}
        if not (out / MANIFEST).exists():
            return {}
        m = read_versioned_json(out / MANIFEST, "a dataset manifest", None, DATASET_VERSION)
    except ValueError as err:
        raise DatasetError(str(err)) from None
    known: dict[str, object] = {k: m[k] for k in ("nets", "holdout_net", "seed") if k in m}
    known["drivers"] = m.get("drivers", "v1")
    shards = m.get("shards") if isinstance(m.get("shards"), list) else []
    if shards and isinstance(shards[0], dict):
        if "targets" in shards[0]:
            known["targets"] = shards[0]["targets"]
        if len(shards) > 1 and "events" in shards[0]:
            known["events_per_shard"] = shards[0]["events"]
    return known


def _shown(value: object) -> str:
    if value is None:
        return "none"
    if isinstance(value, list | tuple):
        return ",".join(str(v) for v in value)
    return str(value)


def _refusal(folder: Path, differences: list[str]) -> DatasetError:
    return DatasetError(
        f"{folder}: made with {'; '.join(differences)}; finish it with the options it was made "
        "with, or build into another folder"
    )


def check_options(out: Path, config: DatasetConfig) -> None:
    """Refuse to build `config` into a folder that says it was made with other options.

    Raises:
        DatasetError: one line naming each difference (`made with --seed 0, not 3; ...`).
    """
    wanted = content_options(config)
    differences = [
        f"{OPTION_FLAGS[k]} {_shown(v)}, not {_shown(wanted[k])}"
        for k, v in recorded_options(out).items()
        if v != wanted[k]
    ]
    if differences:
        raise _refusal(out, differences)


def check_shard(folder: Path, shard: Shard) -> bool:
    """Whether a complete shard is the planned `shard`; False: it holds fewer events (redo it).

    Its `run.json` says what made it, however old the folder: checked even where no options
    were recorded (a build killed before `OPTIONS` existed).

    Raises:
        DatasetError: it was made by another network, seed, targets, event numbering, driver
            population or version of this code, or holds more events than planned (a rerun
            with a smaller `--events` would drop them).
    """
    doc = json.loads((folder / "run.json").read_text())
    config = doc["config"]
    made = {
        "net": (doc.get("net"), shard.net),
        "seed": (config.get("seed"), shard.seed),
        "targets": (config.get("targets"), shard.targets),
        "first event id": (config.get("first_event_id"), shard.first_event_id),
        "--drivers": (config.get("drivers", "v1"), shard.drivers),
        "cosim": (doc.get("version"), cosim.__version__),
    }
    if config.get("seed") in crash_seeds(shard):
        del made["seed"]  # made with a seed after SUMO crashed on the planned one (`run_shard`)
    differences = [f"{k} {_shown(a)}, not {_shown(b)}" for k, (a, b) in made.items() if a != b]
    if differences:
        raise _refusal(folder, differences)
    events = int(config["hazards"])
    if events > shard.events:
        raise DatasetError(
            f"{folder}: holds {events} events where this --events plans {shard.events}; "
            "a dataset is never shrunk: use the --events it was made with or more, or build "
            "into another folder"
        )
    return events == shard.events
