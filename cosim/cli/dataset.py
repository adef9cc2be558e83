"""`cosim dataset`: a dataset of hazard runs, one shard each, built or finished in a folder."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from cosim import nets as netlib
from cosim.cli.choices import DEFAULT_POPULATION, DatasetBackend, Drivers, choice_option
from cosim.cli.common import console, fail, progress_bar, stopped

LOCAL = DatasetBackend("local")
"""The default backend: processes on this machine."""


def dataset_command(
    out: Annotated[Path, typer.Option(help="Dataset folder (shards + manifest.json).")],
    events: Annotated[int, typer.Option(help="Events in the whole dataset.", min=1)],
    nets: Annotated[
        str, typer.Option(help="Comma-separated bundled networks, taken in turn per shard.")
    ] = ",".join(netlib.DATASET_NETS),
    workers: Annotated[
        int | None,
        typer.Option(help="Shards at once (local: 2; ray: the cluster's CPUs).", min=1),
    ] = None,
    seed: Annotated[int, typer.Option(help="Base seed; shard seeds derive from it.")] = 0,
    events_per_shard: Annotated[int, typer.Option(help="Events per shard (run).", min=1)] = 200,
    targets: Annotated[
        int, typer.Option(help="Target vehicles per run (more: faster generation).", min=1)
    ] = 8,
    holdout_net: Annotated[
        str | None, typer.Option(help="Keep this network's events out of train/val/test.")
    ] = None,
    backend: Annotated[
        DatasetBackend,
        choice_option(
            DatasetBackend,
            "unknown backend {value!r}: use {either}",
            "local (processes here) or ray (a Ray cluster; the cluster extra).",
        ),
    ] = LOCAL,
    address: Annotated[
        str | None,
        typer.Option(help="With ray: the cluster (default: RAY_ADDRESS, else a local instance)."),
    ] = None,
    drivers: Annotated[
        Drivers,
        choice_option(
            Drivers,
            "unknown --drivers {value!r}: use {either}",
            "The driver population of every shard: v3, v2, or v1 (the shipped dataset's).",
        ),
    ] = DEFAULT_POPULATION,
) -> None:
    """Generate a dataset: hazard runs in parallel processes, one shard each, a manifest.

    Rerun with the same arguments to finish an interrupted (even SIGKILLed) dataset: complete
    shards whose files match their checksums are kept, the others are simulated again. The
    dataset is the same whichever backend and worker count made it. A folder made with other
    --nets, --holdout-net, --seed, --events-per-shard, --targets or --drivers is refused.
    """
    from cosim.bounds import BoundsError
    from cosim.dataset import DatasetConfig, build

    names = [n.strip() for n in nets.split(",") if n.strip()]
    for name in names:
        if name not in netlib.bundled_names():
            fail(f"unknown network {name!r}; bundled: {', '.join(netlib.bundled_names())}", 2)
    if holdout_net is not None and holdout_net not in names:
        fail(f"--holdout-net {holdout_net!r} is not one of --nets", 2)
    try:
        config = DatasetConfig(
            nets=tuple(names), events=events, seed=seed, events_per_shard=events_per_shard,
            targets=targets, holdout_net=holdout_net, drivers=drivers.value,
        )  # fmt: skip
    except ValueError as err:  # no network named (`--nets ,`)
        fail(str(err), 2)
    with progress_bar(
        "dataset",
        events,
        "{task.completed:>6.0f}/{task.total:.0f} events",
        "{task.fields[running]} shards running",
        transient=True,  # erased: an error, a stop or the summary is then the last line
        running=0,
    ) as bar:

        def progress(done: int, running: int) -> None:
            bar.update(completed=done, running=running)

        try:
            manifest = build(
                config, out, backend=backend.value, workers=workers, address=address,
                progress=progress, notice=bar.print,
            )  # fmt: skip
        except BoundsError as err:  # the events left would not fit the disk
            fail(str(err), 2)
        except RuntimeError as err:
            fail(str(err))
        except OSError as err:  # a full disk while writing checksums or the manifest
            fail(f"{out}: could not write the dataset ({err})")
        except KeyboardInterrupt:
            bar.stop()
            kept = sum(1 for p in out.glob("shard_*") if p.is_dir())  # complete: renamed so
            stopped(
                f"{kept} complete shards kept in {out}, no manifest; "
                "the same command finishes the dataset"
            )
    split, shards = manifest["split"], manifest["shards"]
    assert isinstance(split, dict) and isinstance(shards, list)
    console.print(
        f"{events} events in {len(shards)} shards -> {out}/manifest.json; split: "
        + ", ".join(f"{k} {len(v)}" for k, v in split.items()),
        highlight=False,
    )
