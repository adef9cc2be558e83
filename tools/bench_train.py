"""Benchmark: training samples per second before and after issue 17, side by side in one run.

    python -m tools.bench_train [--data RUN ...] [--batch-size 32] [--steps 20] [--no-doc]

One training step as `predictor.train.train` takes it (`predictor.train.train_step`; in the
code before it, what `train` did inline): the batch gathered from the samples, forward, loss,
backward, gradient clipping and the AdamW step, on a `risk_aware` model of the `small` config
(randomly initialised: the speed does not depend on the weights), one core, one torch thread.
Four setups of the same model, from the same initial weights, each in two codes (main at
`tools.bench_before.BEFORE`, before issue 19's speed work, and this tree: a worker process
each, `tools.bench_worker`), their steps interleaved so that the machine's load falls on all
alike:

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

import os

if hasattr(os, "sched_setaffinity"):  # the workers inherit the one core
    os.sched_setaffinity(0, {max(os.sched_getaffinity(0))})

import statistics
import tempfile
from pathlib import Path

import numpy as np

from predictor.config import model_config
from predictor.samples import Samples, load_samples
from tools.bench_before import BEFORE, ROOT, Worker, before_tree
from tools.bench_inference import make_run
from tools.benchdoc import benchmark_parser, this_command, write_figures, write_section

WARM_UPS = 3
SETUPS = (
    {"name": "before", "bucket": False, "attention_dropout": 0.1, "query_centre_update": False},
    {"name": "bucketed", "bucket": True, "attention_dropout": 0.1, "query_centre_update": False},
    {
        "name": "no attention dropout",
        "bucket": False,
        "attention_dropout": 0.0,
        "query_centre_update": False,
    },
    {"name": "after", "bucket": True, "attention_dropout": 0.0, "query_centre_update": True},
)
"""The training setups (`tools.bench_worker.train_setup`), each timed in both codes."""
CODES = ("before", "now")
"""The code of `tools.bench_before.BEFORE` (issue 19's speed work not yet begun) and this
tree's."""


def main() -> None:
    parser = benchmark_parser(__doc__)
    parser.add_argument(
        "--data", type=Path, nargs="+", help="run or dataset folders (default: a new run)"
    )
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--steps", type=int, default=20)
    args = parser.parse_args()
    base = model_config("risk_aware", "small")
    with tempfile.TemporaryDirectory() as tmp:
        folders = args.data or [make_run(Path(tmp) / "run")]
        samples = Samples.concat(
            [load_samples(f, None, base.task, cache_dir=False) for f in folders], base.task
        )
        trees = {"before": before_tree(BEFORE, Path(tmp) / "before"), "now": ROOT}
        workers = {code: Worker(tree, f"{code} code") for code, tree in trees.items()}
        try:
            data = [str(Path(f).resolve()) for f in folders]
            params = {
                code: w.call("train_setup", data=data, batch_size=args.batch_size, setups=SETUPS)
                for code, w in workers.items()
            }
            times: dict[tuple[str, str], list[float]] = {}
            sizes: dict[tuple[str, str], list[list[int]]] = {}
            for i in range(WARM_UPS + args.steps):
                # Interleaved, one step at a time: the machine's load falls on all alike.
                for setup in SETUPS:
                    for code, w in workers.items():
                        out = w.call("train", setup=setup["name"], calls=1)
                        if i >= WARM_UPS:
                            times.setdefault((code, setup["name"]), []).extend(out["times"])
                            sizes.setdefault((code, setup["name"]), []).extend(out["sizes"])
        finally:
            for w in workers.values():
                w.close()
    data_text = ", ".join(f"`{f}`" for f in folders) if args.data else "a short ring_merge run"
    medians = {key: statistics.median(t) for key, t in times.items()}
    before = medians[("before", "before")]
    n_agents, n_lines = samples.sizes().T
    rows = []
    for setup in SETUPS:
        for code in CODES:
            key = (code, setup["name"])
            step = medians[key]
            n, m = np.median(np.array(sizes[key]), axis=0)
            rows.append(
                f"| {setup['name']} | {code} | {step:.0f} | {min(times[key]):.0f} | "
                f"{args.batch_size * 1e3 / step:.1f} | {before / step:.2f}x | {n:.0f} / {m:.0f} |"
            )
    body = (
        f"risk_aware (small), {params['now']:,} parameters, batches of {args.batch_size} from "
        f"the {len(samples)} onset samples of {data_text} (agents per sample: median "
        f"{np.median(n_agents):.0f}, max {n_agents.max()}; polylines: median "
        f"{np.median(n_lines):.0f}, max {n_lines.max()}); median of {args.steps} steps after "
        f"{WARM_UPS} warm-ups per setup and code, every setup's steps in both codes "
        "interleaved (batch gathering, forward, loss, backward, clipping, AdamW), CPU time of "
        "one torch thread, each code a worker process on the same core "
        f"(`tools.bench_worker`). Code: `before` is main at {BEFORE} (before issue 19's "
        "speed work), `now` this tree. Setups: before: random batches, attention dropout 0.1, "
        "fixed query centres; after: bucketed batches, no attention dropout, the "
        "query-centre update. Speed-up: against the before setup in the before code.\n\n"
        "| setup | code | step median (CPU ms) | fastest (CPU ms) | samples/s | speed-up "
        "| batch N / M (median) |\n|---|---|---:|---:|---:|---:|---:|\n" + "\n".join(rows) + "\n"
    )
    print(body)
    after = medians[("now", "after")]
    write_figures(
        args.json,
        [
            (
                "training samples/s, risk_aware small, one thread",
                f"{args.batch_size * 1e3 / after:.1f}",
                f"{before / after:.2f}x before's {args.batch_size * 1e3 / before:.1f}",
            )
        ],
    )
    if not args.no_doc:
        command = this_command("tools.bench_train")
        write_section("train", "Training samples per second", command, body)


if __name__ == "__main__":
    main()
