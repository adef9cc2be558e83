"""Benchmark: training samples per second, small risk-aware config, one core, one thread.

    python -m tools.bench_train [--data RUN] [--batch-size 32] [--steps 20] [--no-doc]

One training step as `predictor.train.train` takes it: the batch gathered from the samples,
forward, loss, backward, gradient clipping and the AdamW step. The model is a randomly
initialised `risk_aware` of the `small` config (the speed does not depend on the weights);
the samples are real, from a short `cosim run` on `ring_merge` (or `--data`), drawn with
replacement into batches of `--batch-size`. Median of `--steps` steps after 3 warm-ups, wall
time, the process pinned to one core with torch on one thread (tools.bench_inference).
Writes the `train` section of docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from torch import nn

from predictor.build import TrainableModel
from predictor.samples import load_samples
from tools.bench_inference import make_run, untrained
from tools.benchdoc import write_figures, write_section


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, help="a run or dataset folder (default: a new run)")
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--no-doc", action="store_true", help="print only")
    parser.add_argument("--json", help="also write the headline figures here (tools.bench)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        data = args.data or make_run(Path(tmp) / "run")
        label, _, model, task = untrained()
        samples = load_samples(data, None, task, cache_dir=False)
    trainable: TrainableModel = model  # type: ignore[assignment]
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-4, weight_decay=0.01)
    rng = np.random.default_rng(0)
    model.train()
    times = []
    for i in range(3 + args.steps):
        t0 = time.perf_counter()
        batch = samples.batch(rng.integers(0, len(samples), args.batch_size))
        terms = trainable.loss(batch)
        optimizer.zero_grad(set_to_none=True)
        terms.total.backward()
        nn.utils.clip_grad_norm_(model.parameters(), 1000.0)
        optimizer.step()
        if i >= 3:
            times.append(time.perf_counter() - t0)
    step = statistics.median(times)
    params = sum(p.numel() for p in model.parameters())
    body = (
        f"{label}, {params:,} parameters, batches of {args.batch_size} drawn from "
        f"{len(samples)} real samples; median of {args.steps} steps after 3 warm-ups (batch "
        "gathering, forward, loss, backward, clipping, AdamW), one core, one torch thread.\n\n"
        "| batch | step median (ms) | fastest (ms) | samples/s |\n|---:|---:|---:|---:|\n"
        f"| {args.batch_size} | {step * 1e3:.0f} | {min(times) * 1e3:.0f} | "
        f"{args.batch_size / step:.1f} |\n"
    )
    print(body)
    write_figures(
        args.json,
        [
            (
                "training samples/s, risk_aware small, one thread",
                f"{args.batch_size / step:.1f}",
                f"batch {args.batch_size}, {step * 1e3:.0f} ms a step",
            )
        ],
    )
    if not args.no_doc:
        command = " ".join(["python -m tools.bench_train", *sys.argv[1:]])
        write_section("train", "Training samples per second", command, body)


if __name__ == "__main__":
    main()
