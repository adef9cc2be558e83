"""Training under `torchrun`: this process's rank, its share of each batch, the ranks' means.

Under `torchrun` (RANK, WORLD_SIZE, LOCAL_RANK set, more than one process) `train` runs
DistributedDataParallel: gloo on the CPU, NCCL on GPUs (one per local rank). `batch_size` stays
the global batch; each of the W processes takes `batch_size / W` samples of it, the way
`torch.utils.data.DistributedSampler` does with each global batch: every rank draws the same
(seed, epoch) batches, pads each to a multiple of W with its first samples, and takes every
W-th sample, so a step's global batch is the single process's batch of the same size.
Gradients are averaged over the ranks, so a step is the single-process step up to the float
sums and the dropout draws (seeded per rank). Only rank 0 validates, writes the checkpoints
and calls `on_progress`; the reported loss terms are the means over the ranks.

    torchrun --nproc_per_node 2 -m cosim train --data DATASET --out OUT --batch-size 32

`predictor.train` uses these; outside `torchrun` (`torchrun_env()` is None) none of it runs.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import torch
import torch.distributed as dist
from torch import nn

from predictor._types import IntArray
from predictor.build import TrainableModel
from predictor.losses import LossTerms
from predictor.samples import Batch, Samples


@dataclass(frozen=True)
class Distributed:
    """This process's place in a `torchrun` job of `world_size` processes."""

    rank: int
    world_size: int
    local_rank: int


def torchrun_env() -> Distributed | None:
    """The `torchrun` job this process is part of, from RANK, WORLD_SIZE and LOCAL_RANK.

    None outside `torchrun` and in a job of one process, which trains as a plain process.
    """
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    if world_size <= 1 or "RANK" not in os.environ:
        return None
    return Distributed(int(os.environ["RANK"]), world_size, int(os.environ.get("LOCAL_RANK", "0")))


class LossOf(nn.Module):
    """`model.loss(batch)` as the forward pass: DDP synchronises gradients of forward calls."""

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model = model

    def forward(self, batch: Batch) -> LossTerms:
        """The model's loss terms on `batch`."""
        trainable: TrainableModel = self.model  # type: ignore[assignment]
        return trainable.loss(batch)


@contextmanager
def rank_zero_first(ddp: Distributed | None) -> Iterator[None]:
    """Rank 0 runs the block first (it fills the sample and intention caches), then the rest."""
    if ddp is not None and ddp.rank != 0:
        dist.barrier()
    yield
    if ddp is not None and ddp.rank == 0:
        dist.barrier()


def rank_batches(
    samples: Samples, plan: list[IntArray], ddp: Distributed | None, device: torch.device
) -> Iterator[Batch]:
    """The epoch's batches (`plan`); under `torchrun` this rank's share of each.

    A global batch is padded to a multiple of W with its first samples, and rank r takes
    every W-th sample from its r-th (see the module docstring).
    """
    for index in plan:
        if ddp is not None:
            index = np.concatenate([index, index[: (-len(index)) % ddp.world_size]])
            index = index[ddp.rank :: ddp.world_size]
        yield samples.batch(index, device)


def mean_over_ranks(floats: Mapping[str, float], device: torch.device) -> dict[str, float]:
    """Each of `floats` averaged over the ranks (every rank calls it; all get the means)."""
    values = torch.tensor(list(floats.values()), dtype=torch.float64, device=device)
    dist.all_reduce(values)
    return dict(zip(floats, (values / dist.get_world_size()).tolist(), strict=True))
