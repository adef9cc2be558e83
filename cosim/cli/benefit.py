"""`cosim benefit`: the paired closed-loop benefit of each assist, in parallel processes."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from cosim import nets as netlib
from cosim.cli.choices import DEFAULT_POPULATION, Drivers, choice_option
from cosim.cli.common import console, fail

POOLED = "training nets"
"""The table pooling every training network (`cosim.nets.DATASET_NETS`) measured."""


def benefit_command(
    out: Annotated[Path, typer.Option(help="Folder: a run folder per shard, benefit.json/.md.")],
    hazards: Annotated[int, typer.Option(help="Events per network.", min=1)],
    net: Annotated[str, typer.Option(help="Comma-separated bundled networks.")] = ",".join(
        netlib.DATASET_NETS
    ),
    assists: Annotated[
        str,
        typer.Option(help="Comma-separated: none, ttc, cv, risk_aware or checkpoint paths."),
    ] = "none,ttc,cv,risk_aware",
    workers: Annotated[int, typer.Option(help="Shards at once (processes).", min=1)] = 1,
    seed: Annotated[int, typer.Option(help="Base seed; shard seeds derive from it.")] = 0,
    events_per_shard: Annotated[int, typer.Option(help="Events per shard (run).", min=1)] = 25,
    targets: Annotated[int, typer.Option(help="Target vehicles per run.", min=1)] = 4,
    drivers: Annotated[
        Drivers,
        choice_option(
            Drivers, "unknown --drivers {value!r}: use {either}", "The driver population."
        ),
    ] = DEFAULT_POPULATION,
    free_driving: Annotated[
        str,
        typer.Option(
            help="Assists whose warning runs in shadow on idle targets, for their brakings "
            "outside events: all, none or a comma-separated list (a learned assist's shadow "
            "costs a prediction per target every 0.1 s)."
        ),
    ] = "all",
) -> None:
    """Measure each assist's benefit: every hazard event lived once per assist from one state.

    Each event is replayed from the step its hazard is chosen, once per assist (the process
    forked with SUMO in it: `cosim.benefit`); the table gives collisions, their relative speed
    and cost, and unnecessary brakings, with 95 % paired-bootstrap intervals. A shard already
    finished in --out is kept.
    """
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    names = [n.strip() for n in net.split(",") if n.strip()]
    for name in names:
        if name not in netlib.bundled_names():
            fail(f"unknown network {name!r}; bundled: {', '.join(netlib.bundled_names())}", 2)
    wanted = [a.strip() for a in assists.split(",") if a.strip()]
    if "none" not in wanted:
        wanted.insert(0, "none")  # the benefit is measured against no assist
    wanted = ["none", *dict.fromkeys(a for a in wanted if a != "none")]
    from cosim.assist import choose_assist

    for name in wanted:  # every assist loads before anything is simulated
        try:
            choose_assist(name)
        except (ValueError, OSError) as err:
            fail(f"--assists {name}: {err}", 2)
    from cosim.benefit_shards import outcomes_of, plan_shards, run_shard
    from cosim.benefit_table import benefit_table, markdown, pair
    from predictor.contract.files import write_json_atomic, write_text_atomic

    shadowed = _shadowed(free_driving, wanted)
    shards = plan_shards(
        names, hazards, wanted, seed, events_per_shard, targets, drivers.value, shadowed
    )
    out.mkdir(parents=True, exist_ok=True)
    results: list[dict[str, Any]] = []
    # Spawned, not forked: each shard forks itself once per event and assist (cosim.benefit).
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        futures = [pool.submit(run_shard, s, out) for s in shards]
        for shard, future in zip(shards, futures, strict=True):
            try:
                result = future.result()
            except Exception as err:  # one line per failed shard, whatever it was
                fail(f"shard {shard.path} failed: {str(err).splitlines()[0]}")
            results.append(result)
            console.print(
                f"{shard.path}: {result['events']} events in {result['wall_time']:.0f} s",
                highlight=False,
            )
    groups: dict[str, list[dict[str, Any]]] = {n: [] for n in names}
    for shard, result in zip(shards, results, strict=True):
        groups[shard.net].append(result)
    training = [n for n in names if n in netlib.DATASET_NETS]
    if len(training) > 1:
        groups[POOLED] = [r for n in training for r in groups[n]]
    tables: dict[str, Any] = {}
    text = [f"# Closed-loop benefit (`cosim benefit --hazards {hazards}`)\n"]
    for title, rs in groups.items():
        outcomes = [o for r in rs for o in outcomes_of(r)]
        free = _free(rs, wanted)
        table = benefit_table(pair(outcomes, wanted), free, seed)
        table["wall_time"] = sum(r["wall_time"] for r in rs)
        table["replay_seconds"] = {
            a: sum(r["replay_seconds"].get(a, 0.0) for r in rs) for a in wanted
        }
        tables[title] = table
        text.append(markdown(table, title))
    write_json_atomic(out / "benefit.json", {"assists": wanted, "tables": tables})
    write_text_atomic(out / "benefit.md", "\n".join(text))
    console.print(text[-1], highlight=False, markup=False, soft_wrap=True)
    console.print(f"-> {out / 'benefit.json'}, {out / 'benefit.md'}", highlight=False)


def _shadowed(spec: str, assists: list[str]) -> list[str]:
    """`--free-driving` as the assists it shadows (never `none`, which does not brake)."""
    if spec.strip() == "all":
        return [a for a in assists if a != "none"]
    names = [a.strip() for a in spec.split(",") if a.strip() and a.strip() != "none"]
    for name in names:
        if name not in assists:
            fail(f"--free-driving {name!r} is not one of --assists", 2)
    return names


def _free(results: list[dict[str, Any]], assists: list[str]) -> dict[str, Any]:
    """The assists' free driving summed over shards (empty without shadows)."""
    from cosim.benefit import FreeDriving

    free: dict[str, FreeDriving] = {}
    for r in results:
        for a, f in r["free"].items():
            acc = free.setdefault(a, FreeDriving())
            acc.brakings += f["brakings"]
            acc.warnings += f["warnings"]
            acc.target_hours += f["target_hours"]
    return {a: free[a] for a in assists if a in free}
