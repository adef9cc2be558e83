"""What a dataset is: its options (`DatasetConfig`) and the plan of shards they make.

The plan (network, seed, first event id, event count of each shard) is a pure function of
the options, so the same options give the same dataset whatever runs the shards.
"""

from __future__ import annotations

from dataclasses import dataclass

from cosim.drivers import DEFAULT_DRIVERS, population

EVENT_ID_STRIDE = 1_000_000
"""Shard i numbers its events from i * EVENT_ID_STRIDE: unique across the dataset."""


@dataclass(frozen=True)
class DatasetConfig:
    """What dataset `build` makes: the plan of shards and the manifest are functions of it.

    The manifest records it: `nets`, `events`, `seed`, `holdout_net` and `drivers` at the top,
    and each shard's `events` (at most `events_per_shard`) and `targets`.

    Attributes:
        nets: bundled network names, taken in turn per shard.
        events: events in the whole dataset, >= 1.
        seed: base seed; shard i's SUMO seed is `seed * 10_000 + i`.
        events_per_shard: events per shard (one `cosim run --hazards K` each), >= 1.
        targets: target vehicles per run, >= 1 (more: more events per simulated second).
        holdout_net: one of `nets` whose events all go to `holdout`, none to train/val/test.
        drivers: the driver population of every shard (`cosim.drivers.POPULATIONS`).
    """

    nets: tuple[str, ...]
    events: int
    seed: int = 0
    events_per_shard: int = 200
    targets: int = 8
    holdout_net: str | None = None
    drivers: str = DEFAULT_DRIVERS

    def __post_init__(self) -> None:
        object.__setattr__(self, "nets", tuple(self.nets))
        if not self.nets:
            raise ValueError("a dataset needs at least one network")
        for name in ("events", "events_per_shard", "targets"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.holdout_net is not None and self.holdout_net not in self.nets:
            raise ValueError(
                f"--holdout-net {self.holdout_net} is not among --nets {','.join(self.nets)}"
            )
        population(self.drivers)  # an unknown name fails here, not in every shard


@dataclass(frozen=True)
class Shard:
    """One planned run."""

    index: int
    net: str
    seed: int
    events: int
    targets: int = 8
    drivers: str = DEFAULT_DRIVERS

    @property
    def path(self) -> str:
        """Folder name inside the dataset."""
        return f"shard_{self.index:04d}"

    @property
    def first_event_id(self) -> int:
        """Its first event id."""
        return self.index * EVENT_ID_STRIDE


def plan(config: DatasetConfig) -> list[Shard]:
    """Shards of at most `events_per_shard` events, networks in turn, seeds derived from `seed`.

    Each run drives `targets` target vehicles: more targets, more events per simulated second
    (docs/benchmarks.md), at no cost to the events themselves, which are per target; its
    drivers are drawn from the population `drivers`.
    """
    shards = []
    left = config.events
    i = 0
    while left > 0:
        n = min(config.events_per_shard, left)
        shards.append(
            Shard(
                index=i,
                net=config.nets[i % len(config.nets)],
                seed=config.seed * 10_000 + i,
                events=n,
                targets=config.targets,
                drivers=config.drivers,
            )
        )
        left -= n
        i += 1
    return shards


class DatasetError(RuntimeError):
    """A dataset that cannot be built: a failed shard, a folder in use; the message says which."""
