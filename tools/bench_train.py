"""Benchmark: training samples per second before and after issue 17, side by side in one run.

    python -m tools.bench_train [--data RUN ...] [--cache DIR] [--batch-size 32] [--steps 20]
        [--no-doc]

One training step as `predictor.train.train` takes it: the batch gathered from the samples,
forward, loss, backward, gradient clipping and the AdamW step, on a `risk_aware` model of the
`small` config (randomly initialised: the speed does not depend on the weights), one core,
one torch thread (tools.bench_inference). Four setups of the same model, from the same
initial weights, their steps interleaved so that the machine's load falls on all alike:

- before: batches drawn at random (each padded to its largest sample), dropout 0.1 on the
  attention weights too, fixed query centres (the training before issue 17);
- bucketed: batches of samples of about the same size (`predictor.samples.bucketed_batches`);
- no attention dropout: `attention_dropout` 0 (dropout stays on the residuals and FFNs);
- after: both, and MTR's query-centre update (what `train` does now; the update adds the
  first decoder layer's trajectory head to every step).

The samples are real, at the onset of every event of the `--data` folders (default: a new
short `cosim run` on `ring_merge`; a shard of each of the four training nets has the size mix
of training). Median of `--steps` steps after 3 warm-ups, in the process's CPU time (one
thread, so the step's own work; on the shared cores the wall time of a step also counts the
other jobs, and varied by 2x from step to step). Writes the `train` section of
docs/benchmarks.md.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from predictor.build import TrainableModel, build_model
from predictor.config import model_config
from predictor.samples import Samples, bucketed_batches, load_samples
from tools.bench_inference import make_run
from tools.benchdoc import benchmark_parser, this_command, write_figures, write_section

WARM_UPS = 3


@dataclass
class Setup:
    """One way of training the same model, and its measured steps."""

    name: str
    bucket: bool
    attention_dropout: float
    query_centre_update: bool
    model: nn.Module | None = None
    optimizer: torch.optim.Optimizer | None = None
    batches: Iterator[np.ndarray] | None = None
    times: list[float] = field(default_factory=list)
    sizes: list[tuple[int, int]] = field(default_factory=list)


SETUPS = (
    Setup("before", bucket=False, attention_dropout=0.1, query_centre_update=False),
    Setup("bucketed", bucket=True, attention_dropout=0.1, query_centre_update=False),
    Setup("no attention dropout", bucket=False, attention_dropout=0.0, query_centre_update=False),
    Setup("after", bucket=True, attention_dropout=0.0, query_centre_update=True),
)


def _batches(samples: Samples, batch_size: int, bucket: bool) -> Iterator[np.ndarray]:
    """Epoch after epoch of batch indices, shuffled (seed 0), bucketed or drawn at random."""
    rng = np.random.default_rng(0)
    sizes = samples.sizes()
    while True:
        if bucket:
            yield from bucketed_batches(sizes, batch_size, rng)
        else:
            order = rng.permutation(len(samples))
            yield from (order[i : i + batch_size] for i in range(0, len(order), batch_size))


def _step(setup: Setup, samples: Samples) -> float:
    assert setup.model is not None and setup.optimizer is not None and setup.batches is not None
    trainable: TrainableModel = setup.model  # type: ignore[assignment]
    t0 = time.process_time()
    batch = samples.batch(next(setup.batches))
    terms = trainable.loss(batch)
    setup.optimizer.zero_grad(set_to_none=True)
    terms.total.backward()  # type: ignore[no-untyped-call]
    nn.utils.clip_grad_norm_(setup.model.parameters(), 1000.0)
    setup.optimizer.step()
    setup.sizes.append((int(batch.agents.shape[1]), int(batch.map.shape[1])))
    return time.process_time() - t0


def main() -> None:
    parser = benchmark_parser(__doc__)
    parser.add_argument(
        "--data", type=Path, nargs="+", help="run or dataset folders (default: a new run)"
    )
    parser.add_argument("--cache", type=Path, help="sample cache folder (default: none)")
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--steps", type=int, default=20)
    args = parser.parse_args()
    torch.set_num_threads(1)
    base = model_config("risk_aware", "small")
    with tempfile.TemporaryDirectory() as tmp:
        folders = args.data or [make_run(Path(tmp) / "run")]
        samples = Samples.concat(
            [load_samples(f, None, base.task, cache_dir=args.cache or False) for f in folders],
            base.task,
        )
    data = ", ".join(f"`{f}`" for f in folders) if args.data else "a short ring_merge run"
    points = np.random.default_rng(0).normal(0.0, 20.0, (base.n_end, 2))
    torch.manual_seed(0)
    first = None
    for setup in SETUPS:
        config = model_config(
            "risk_aware",
            "small",
            attention_dropout=setup.attention_dropout,
            query_centre_update=setup.query_centre_update,
        )
        setup.model = build_model("risk_aware", config, points)
        if first is None:
            first = setup.model.state_dict()
        setup.model.load_state_dict(first)  # the same initial weights for every setup
        setup.model.train()
        setup.optimizer = torch.optim.AdamW(setup.model.parameters(), lr=1e-4, weight_decay=0.01)
        setup.batches = _batches(samples, args.batch_size, setup.bucket)
    for i in range(WARM_UPS + args.steps):
        for setup in SETUPS:  # interleaved: the machine's load falls on every setup alike
            seconds = _step(setup, samples)
            if i >= WARM_UPS:
                setup.times.append(seconds)
            else:
                setup.sizes.pop()

    medians = {s.name: statistics.median(s.times) for s in SETUPS}
    before = medians["before"]
    n_agents, n_lines = samples.sizes().T
    params = sum(p.numel() for p in SETUPS[0].model.parameters())  # type: ignore[union-attr]
    rows = []
    for s in SETUPS:
        step = medians[s.name]
        n, m = np.median(np.array(s.sizes), axis=0)
        rows.append(
            f"| {s.name} | {step * 1e3:.0f} | {min(s.times) * 1e3:.0f} | "
            f"{args.batch_size / step:.1f} | {before / step:.2f}x | {n:.0f} / {m:.0f} |"
        )
    body = (
        f"risk_aware (small), {params:,} parameters, batches of {args.batch_size} from the "
        f"{len(samples)} onset samples of {data} (agents per sample: median "
        f"{np.median(n_agents):.0f}, max {n_agents.max()}; polylines: median "
        f"{np.median(n_lines):.0f}, max {n_lines.max()}); median of {args.steps} steps after "
        f"{WARM_UPS} warm-ups per setup, the four setups' steps interleaved (batch gathering, "
        "forward, loss, backward, clipping, AdamW), CPU time of one torch thread. before: "
        "random batches, attention dropout 0.1, fixed query centres; after: bucketed "
        "batches, no attention dropout, the query-centre update.\n\n"
        "| setup | step median (CPU ms) | fastest (CPU ms) | samples/s | speed-up | batch N / M "
        "(median) |\n|---|---:|---:|---:|---:|---:|\n" + "\n".join(rows) + "\n"
    )
    print(body)
    after = medians["after"]
    write_figures(
        args.json,
        [
            (
                "training samples/s, risk_aware small, one thread",
                f"{args.batch_size / after:.1f}",
                f"{before / after:.2f}x before's {args.batch_size / before:.1f}",
            )
        ],
    )
    if not args.no_doc:
        command = this_command("tools.bench_train")
        write_section("train", "Training samples per second", command, body)


if __name__ == "__main__":
    main()
