"""Training: `train(TrainConfig(data_dir, model_name, ...), out_dir)`.

The recipe is one `predictor.train_config.TrainConfig`, written whole into every checkpoint's
meta (`args`). The paper's recipe (Section VI.A) scaled to the epochs asked for: AdamW (weight
decay 0.01, lr 1e-4), the learning rate halved four times at 50, 62.5, 75 and 87.5 % of the
epochs (the paper: 100, 125, 150, 175 of 200), gradient-norm clipping, validation minADE /
minFDE (k = 6) after each epoch, the best checkpoint kept by validation minFDE. With `patience`
P > 0 the training stops early, after the first epoch P epochs past the best validation minFDE
(k = 6, collision samples up to their contact) with no improvement since; `epochs` is then the
most it runs (and the learning-rate schedule's length). Batches hold samples of about the same
size (`predictor.samples.bucketed_batches`): each is padded to its own largest sample, not to
about the dataset's. `OUT_DIR` holds:

| file | what |
|---|---|
| `best.json`, `best.safetensors` | the checkpoint of the best validation minFDE |
| `last.json`, `last.safetensors` | the latest epoch's checkpoint (its meta: the history) |
| `last.optimizer.json`, `last.optimizer.safetensors` | AdamW's state, for resuming |
| `intentions.json` | the endpoint intention points (also cached beside the dataset) |

Seeded: the shuffling of epoch e and its dropout draws depend on (seed, e) only, so a resumed
run repeats what the uninterrupted one would have done (on the same device).

Killed at any moment (SIGKILL included), `OUT_DIR` holds one consistent epoch: an epoch's files
are written to `.epoch.tmp/`, which is renamed `.epoch.ready/` once complete, and then moved
into place one by one; the next `train` in `OUT_DIR` first finishes such a move (or drops an
incomplete `.epoch.tmp/`), so a resume starts from the last epoch written in full.

Under `torchrun` it runs DistributedDataParallel (`predictor.distributed`).
"""

from __future__ import annotations

import math
import os
import shutil
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from torch import nn
from torch.nn.parallel import DistributedDataParallel

from predictor.build import INTENTION_MODELS, TrainableModel, build_model
from predictor.checkpoint import (
    CheckpointInfo,
    checkpoint_paths,
    load_checkpoint,
    load_optimizer,
    save_checkpoint,
    save_optimizer,
)
from predictor.contract.files import sync_folder
from predictor.distributed import (
    Distributed,
    LossOf,
    mean_over_ranks,
    rank_batches,
    rank_zero_first,
    torchrun_env,
)
from predictor.inference import evaluate_classical, predict_samples
from predictor.intentions import dataset_intentions, save_intentions
from predictor.losses import LossTerms
from predictor.samples import (
    Batch,
    Samples,
    bucketed_batches,
    load_samples,
    resolve_cache_dir,
)
from predictor.train_config import TrainConfig

LR_HALVINGS = (0.5, 0.625, 0.75, 0.875)
"""Fractions of the epochs at which the learning rate halves (the paper's 100/125/150/175 of
200 epochs)."""
SELECT_METRIC = "minFDE"
"""The validation metric (k = 6, all samples) that picks the best checkpoint; lower is better."""


@dataclass(frozen=True)
class Progress:
    """A progress report: after every step (`val` None) and after every epoch.

    Attributes:
        epoch: 0-based epoch.
        epochs: epochs in total.
        step: steps done in this epoch.
        steps: steps per epoch.
        lr: the learning rate of the epoch.
        terms: the loss terms (`LossTerms.as_floats`) of the step, or their epoch means.
        val: at the end of an epoch, the validation metrics
            (`predictor.inference.evaluate_classical`).
    """

    epoch: int
    epochs: int
    step: int
    steps: int
    lr: float
    terms: Mapping[str, float]
    val: Mapping[str, Any] | None = None


@dataclass(frozen=True)
class TrainResult:
    """What a training run produced.

    Attributes:
        out_dir: the output folder.
        best: the best checkpoint's JSON path.
        last: the last checkpoint's JSON path.
        best_epoch: its epoch.
        best_metric: its validation `SELECT_METRIC`.
        stopped_early: the patience rule ended it before `epochs`.
        history: per epoch `{"epoch", "lr", "train": terms, "val": {"k=6": ..., "k=1": ...},
            "seconds"}`.
    """

    out_dir: Path
    best: Path
    last: Path
    best_epoch: int
    best_metric: float
    history: list[dict[str, Any]] = field(default_factory=list)
    stopped_early: bool = False


def adamw(model: nn.Module, lr: float, weight_decay: float) -> torch.optim.AdamW:
    """The training's optimizer: AdamW over every parameter of `model`.

    Fused (one kernel for every parameter's update): the per-parameter loop of the default
    was 16 ms of a 32-sample step of the small model on one CPU thread, fused 2 ms.
    """
    return torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=weight_decay, fused=True)


def train_step(
    step_loss: Callable[[Batch], LossTerms],
    model: nn.Module,
    optimizer: torch.optim.Optimizer,
    batch: Batch,
    grad_clip: float,
) -> LossTerms:
    """One optimisation step on `batch`: loss, backward, gradient-norm clipping, update.

    Args:
        step_loss: the loss of a batch (the model's `loss`, or its DDP wrapper).
        model: the model whose parameters are clipped.
        optimizer: its optimizer.
        batch: the batch.
        grad_clip: the largest gradient norm.

    Returns:
        The loss terms (before the update).
    """
    terms = step_loss(batch)
    optimizer.zero_grad(set_to_none=True)
    terms.total.backward()  # type: ignore[no-untyped-call]
    nn.utils.clip_grad_norm_(model.parameters(), grad_clip, foreach=True)
    optimizer.step()
    return terms


def learning_rate(base: float, epoch: int, epochs: int) -> float:
    """The learning rate of a 0-based `epoch`: `base` halved at each of `LR_HALVINGS`."""
    milestones = [round(f * epochs) for f in LR_HALVINGS]
    return base * 0.5 ** sum(epoch >= m for m in milestones)


def patience_spent(patience: int, epoch: int, best_epoch: int) -> bool:
    """Whether training stops after 0-based `epoch`: `patience` > 0 epochs since the best.

    The stopping rule: validation minFDE (k = 6) has not improved for `patience` epochs in a
    row. 0: never stop early.
    """
    return patience > 0 and best_epoch >= 0 and epoch - best_epoch >= patience


def default_device() -> torch.device:
    """A CUDA device if one is available, else the CPU."""
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def _val_metric(val: Mapping[str, Any]) -> float:
    value = float(val["k=6"]["all"][SELECT_METRIC])
    return value if math.isfinite(value) else math.inf


def finish_epoch_files(out: Path) -> None:
    """Complete the move of an epoch's files that a kill interrupted; drop an incomplete one.

    Called before training in `out`, and by `cosim train` when a signal stops it mid-epoch, so
    that a stopped training leaves one consistent epoch and no hidden folder.
    """
    ready = out / ".epoch.ready"
    if ready.is_dir():
        for path in sorted(ready.iterdir()):
            os.replace(path, out / path.name)
        ready.rmdir()
        sync_folder(out)
    shutil.rmtree(out / ".epoch.tmp", ignore_errors=True)


def _check_same_data(
    last_json: Path, meta: Mapping[str, Any], config: TrainConfig, train_n: int, val_n: int
) -> None:
    """Refuse to resume a training on other data than it was trained on.

    Other data: another folder (compared as resolved paths) or, in the same folder, other
    numbers of training or validation samples (the dataset changed under it).

    Raises:
        ValueError: the checkpoint's data and these, in one line.
    """
    args = meta.get("args")
    then = args.get("data_dir") if isinstance(args, Mapping) else None
    if then is not None and Path(str(then)).resolve() != Path(config.data_dir).resolve():
        raise ValueError(
            f"{last_json}: trained on {then}, not {config.data_dir}; resume with the same "
            "--data, or train into another --out"
        )
    counts = (meta.get("train_events"), meta.get("val_events"))
    if None not in counts and counts != (train_n, val_n):
        raise ValueError(
            f"{last_json}: trained on {counts[0]} training and {counts[1]} validation samples, "
            f"{config.data_dir} now gives {train_n} and {val_n}; resume on the data it was "
            "trained on, or train into another --out"
        )


def _save_epoch(
    out: Path,
    model: nn.Module,
    info: CheckpointInfo,
    optimizer: torch.optim.Optimizer,
    best: bool,
) -> None:
    """Write the epoch's `last` (and, if `best`, `best`) checkpoint and the optimizer state.

    All or nothing under SIGKILL: see the module docstring.
    """
    staging = out / ".epoch.tmp"
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir()
    try:
        if best:
            save_checkpoint(staging / "best", model, info)
        save_checkpoint(staging / "last", model, info)
        save_optimizer(staging / "last.optimizer", optimizer, info.meta)
    except OSError:
        shutil.rmtree(staging, ignore_errors=True)  # a full disk: free what it took
        raise
    os.replace(staging, out / ".epoch.ready")
    sync_folder(out)  # the ready epoch survives a power cut before its files move
    finish_epoch_files(out)


def train(
    config: TrainConfig,
    out_dir: Path | str = "runs/predictor",
    *,
    device: torch.device | str | None = None,
    resume: bool = False,
    cache_dir: Path | str | bool | None = True,
    on_progress: Callable[[Progress], None] | None = None,
) -> TrainResult:
    """Train the model of `config` (not a physics one) on its dataset or run folder.

    Args:
        config: the recipe (data, model, epochs, seed, optimiser, extra samples), written
            whole into every checkpoint's meta as `args`.
        out_dir: where the checkpoints go (see the module docstring).
        device: default: CUDA if available, else the CPU.
        resume: continue from `out_dir/last.json` if it exists (its model config must match).
        cache_dir: the sample cache (see `predictor.samples.load_samples`).
        on_progress: called after every step and every epoch.

    Returns:
        The `TrainResult`.

    Raises:
        ValueError: a physics model, an empty training or validation split, a global batch
            the `torchrun` processes cannot share, a checkpoint to resume that does not
            match the requested config.
    """
    ddp = torchrun_env()
    if ddp is not None and config.batch_size % ddp.world_size:
        raise ValueError(
            f"batch_size {config.batch_size} is the global batch: it must divide among "
            f"{ddp.world_size} processes"
        )
    if device is not None:
        dev = torch.device(device)
    elif ddp is not None and torch.cuda.is_available():
        dev = torch.device("cuda", ddp.local_rank)
    else:
        dev = default_device()
    own_group = ddp is not None and not dist.is_initialized()
    if own_group:
        if dev.type == "cuda":
            torch.cuda.set_device(dev)
        dist.init_process_group("nccl" if dev.type == "cuda" else "gloo")
    try:
        return _train(config, Path(out_dir), dev, ddp, resume, cache_dir, on_progress)
    finally:
        if own_group:
            dist.destroy_process_group()


def _train(
    config: TrainConfig,
    out: Path,
    dev: torch.device,
    ddp: Distributed | None,
    resume: bool,
    cache_dir: Path | str | bool | None,
    on_progress: Callable[[Progress], None] | None,
) -> TrainResult:
    """`train` once the device and the process group are settled."""
    if ddp is not None and ddp.rank != 0:
        on_progress = None
    cache = resolve_cache_dir(config.data_dir, cache_dir)
    model_config = config.model_config()
    task = model_config.task
    with rank_zero_first(ddp):
        # Each part without the safety metrics' arrays before the concatenation: that
        # copy is the peak of a training's memory.
        train_set = Samples.concat(
            [
                load_samples(config.data_dir, "train", t, cache).without_others()
                for t in [task, *(task.before_onset(f) for f in config.before_onset)]
            ],
            task,
        )
        val_set = load_samples(config.data_dir, "val", task, cache)
        if len(train_set) == 0 or len(val_set) == 0:
            raise ValueError(
                f"{config.data_dir}: {len(train_set)} training and {len(val_set)} validation "
                "samples; both splits must be non-empty"
            )

        sizes = train_set.sizes()
        torch.manual_seed(config.seed)
        points = None
        if config.model_name in INTENTION_MODELS:
            points = dataset_intentions(train_set, model_config.n_end, config.seed, cache)
    out.mkdir(parents=True, exist_ok=True)  # only once the data loaded: bad data touches nothing
    if ddp is None or ddp.rank == 0:
        finish_epoch_files(out)
    model = build_model(config.model_name, model_config, points).to(dev)
    optimizer = adamw(model, config.lr, config.weight_decay)
    trainable: TrainableModel = model  # type: ignore[assignment]
    step_loss: Callable[[Batch], LossTerms] = trainable.loss
    if ddp is not None:
        step_loss = DistributedDataParallel(
            LossOf(model), device_ids=[dev.index] if dev.type == "cuda" else None
        )

    start, history, best_epoch, best_metric = 0, [], -1, math.inf
    last_json, _ = checkpoint_paths(out / "last")
    if resume and last_json.is_file():
        loaded, info = load_checkpoint(last_json, dev)
        if info.model_name != config.model_name or info.config != model_config:
            raise ValueError(
                f"{last_json}: written for model {info.model_name!r} with another config; "
                "resume with the same model, config and overrides, or another out_dir"
            )
        _check_same_data(last_json, info.meta, config, len(train_set), len(val_set))
        model.load_state_dict(loaded.state_dict())
        state = load_optimizer(out / "last.optimizer", optimizer)
        if state.get("epoch") != info.meta.get("epoch"):
            raise ValueError(
                f"{last_json}: epoch {info.meta.get('epoch')}, but last.optimizer.json is of "
                f"epoch {state.get('epoch')}; they were not written together"
            )
        start = int(state["epoch"]) + 1
        history = list(info.meta.get("history", []))
        best_epoch = int(state["best_epoch"])
        best_metric = float(state["best_metric"])
    if points is not None and (ddp is None or ddp.rank == 0):
        # After the resume checks: a refused resume touches nothing.
        intentions_meta = {"k": model_config.n_end, "seed": config.seed}
        save_intentions(out / "intentions.json", points, intentions_meta)

    seed, epochs, batch_size = config.seed, config.epochs, config.batch_size
    for epoch in range(start, epochs):
        if patience_spent(config.patience, epoch - 1, best_epoch):
            break
        t0 = time.perf_counter()
        epoch_lr = learning_rate(config.lr, epoch, epochs)
        for group in optimizer.param_groups:
            group["lr"] = epoch_lr
        epoch_seed = seed * 1_000_003 + epoch
        torch.manual_seed(epoch_seed if ddp is None else epoch_seed * ddp.world_size + ddp.rank)
        rng = np.random.default_rng([seed, epoch])
        plan = bucketed_batches(sizes, batch_size, rng)
        steps = len(plan)
        batches = rank_batches(train_set, plan, ddp, dev)
        sums: dict[str, float] = {}
        seen = 0
        model.train()
        for step, batch in enumerate(batches):
            terms = train_step(step_loss, model, optimizer, batch, config.grad_clip)
            floats = terms.as_floats()
            size = len(batch)
            if ddp is not None:
                floats = mean_over_ranks(floats, dev)
                size *= ddp.world_size
            seen += size
            for k, v in floats.items():
                sums[k] = sums.get(k, 0.0) + v * size
            if on_progress is not None:
                on_progress(Progress(epoch, epochs, step + 1, steps, epoch_lr, floats))
        means = {k: v / seen for k, v in sums.items()}
        if ddp is not None and ddp.rank != 0:
            # Rank 0 validates and writes; the others wait for its verdict.
            shared: list[Any] = [None]
            dist.broadcast_object_list(shared, src=0)
            best_epoch, best_metric, record = shared[0]
            history.append(record)
            continue
        val = evaluate_classical(
            predict_samples(trainable, val_set, batch_size, dev), val_set, task
        )
        metric = _val_metric(val)
        improved = metric < best_metric
        if improved:
            best_epoch, best_metric = epoch, metric
        record = {
            "epoch": epoch,
            "lr": epoch_lr,
            "train": means,
            "val": val,
            "seconds": time.perf_counter() - t0,
        }
        history.append(record)
        meta = {
            "epoch": epoch,
            "best_epoch": best_epoch,
            "best_metric": best_metric,
            "history": history,
            "args": config.to_dict(),
            "train_events": len(train_set),
            "val_events": len(val_set),
        }
        _save_epoch(
            out,
            model,
            CheckpointInfo(config.model_name, model_config, points, meta),
            optimizer,
            improved,
        )
        if ddp is not None:
            dist.broadcast_object_list([(best_epoch, best_metric, record)], src=0)
        if on_progress is not None:
            on_progress(Progress(epoch, epochs, steps, steps, epoch_lr, means, val))

    if best_epoch < 0:
        raise ValueError(f"{out}: nothing was trained (epochs {epochs}, resumed at {start})")
    return TrainResult(
        out_dir=out,
        best=checkpoint_paths(out / "best")[0],
        last=last_json,
        best_epoch=best_epoch,
        best_metric=best_metric,
        history=history,
        stopped_early=len(history) < epochs,
    )
