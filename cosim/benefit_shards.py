"""A benefit measured in parallel processes, like `cosim dataset`: shards of paired runs.

`cosim benefit` plans `BenefitShard`s (`plan_shards`), runs each in a spawned process
(`run_shard`: a `cosim.benefit.PairedRun` into its own folder, with `paired.json`; a shard
finished before is kept) and reads the outcomes back (`outcomes_of`) for `cosim.benefit_table`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from cosim.benefit import Outcome, PairedRun
from cosim.runner.config import HazardRunConfig


@dataclass(frozen=True)
class BenefitShard:
    """One paired run of a benefit measurement.

    Attributes:
        net: the bundled network.
        seed: its SUMO seed (`seed * 10_000 + index` of the measurement's seed).
        events: events it records.
        targets: target vehicles.
        drivers: the driver population.
        assists: the `--assist` names it replays (`none` first).
        free_driving: the assists shadowed outside events (`PairedRun`).
        first_event_id: its events' ids count from here.
    """

    net: str
    seed: int
    events: int
    targets: int
    drivers: str
    assists: tuple[str, ...]
    free_driving: tuple[str, ...]
    first_event_id: int

    @property
    def path(self) -> str:
        """Its folder's name in the measurement's folder."""
        return f"{self.net}_{self.seed}"


def plan_shards(
    nets: Sequence[str],
    events: int,
    assists: Sequence[str],
    seed: int = 0,
    events_per_shard: int = 25,
    targets: int = 4,
    drivers: str = "v3",
    free_driving: Sequence[str] = (),
) -> list[BenefitShard]:
    """`events` per network, in shards of at most `events_per_shard`."""
    shards = []
    for net in nets:
        for i, start in enumerate(range(0, events, events_per_shard)):
            size = min(events_per_shard, events - start)
            shard = BenefitShard(
                net, seed * 10_000 + i, size, targets, drivers, tuple(assists), tuple(free_driving),
                100_000 * i,
            )  # fmt: skip
            shards.append(shard)
    return shards


def run_shard(shard: BenefitShard, out: Path) -> dict[str, Any]:
    """Run one shard into `out/shard.path` (its run folder and `paired.json`); its summary.

    A shard whose `paired.json` is there for the same shard is not run again (a measurement
    stopped and restarted keeps what it finished).
    """
    import json

    from cosim import nets
    from cosim.assist import choose_assist
    from cosim.runner.loop import simulate
    from predictor.contract.files import write_json_atomic

    folder = out / shard.path
    done = folder / "paired.json"
    if done.exists():
        kept: dict[str, Any] = json.loads(done.read_text())
        if kept.get("shard") == _shard_json(shard):
            return kept
    folder.mkdir(parents=True, exist_ok=True)
    choices = {name: choose_assist(name) for name in shard.assists}
    config = HazardRunConfig(
        hazards=shard.events, targets=shard.targets, seed=shard.seed, drivers=shard.drivers,
        first_event_id=shard.first_event_id,
    )  # fmt: skip
    run = PairedRun(nets.bundled(shard.net), config, choices, shard.free_driving)
    summary = simulate(run, folder)
    result = {
        "shard": _shard_json(shard),
        "events": summary.events,
        "stopped_reason": summary.stopped_reason,
        "wall_time": summary.wall_time,
        "cpu_time": summary.cpu_time,
        "simulated_time": summary.simulated_time,
    } | run.paired.to_json()
    write_json_atomic(done, result)
    return result


def _shard_json(shard: BenefitShard) -> dict[str, Any]:
    """A shard as its `paired.json` records it (lists for tuples, as JSON reads them)."""
    return asdict(shard) | {
        "assists": list(shard.assists),
        "free_driving": list(shard.free_driving),
    }


def outcomes_of(result: Mapping[str, Any]) -> list[Outcome]:
    """The outcomes a shard's `paired.json` holds."""
    return [Outcome(**o) for o in result["outcomes"]]
