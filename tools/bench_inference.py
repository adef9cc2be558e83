"""Benchmark inference latency: one batched `predict` for 1, 4 and 8 targets, in each runtime.

    python -m tools.bench_inference                     # the shipped checkpoints
    python -m tools.bench_inference --checkpoint A.json --checkpoint B.json

Without any checkpoint (none shipped, none passed) it measures an untrained risk_aware model of
the small config instead (random weights, random intention points: the same shapes and work)
and says so in its table. Smaller untrained models (`SMALLER`, random weights) show what a
smaller model would buy.

Issue 19's targets: 4 targets in at most 5 ms and 8 in at most 8 ms (median, p95 at most 1.5
times the median). Samples are real: a short `cosim run` on `ring_merge` (or `--data`).
The runtimes (`predictor.config.RUNTIMES`: ONNX Runtime and eager PyTorch) are timed side by
side in one process, interleaved in rounds, CPU time of `predict` (the graph and NMS); and,
separately, building the batch from the tables (`predictor.samples.samples_from_tables`); and
the checkpoints' `predict` and one whole prediction step of the loop, in each runtime, in the
code before issue 19's speed work (`tools.bench_before.BEFORE`) beside this tree's, a worker
process each (`tools.bench_worker`). The process is pinned to one core (the workers inherit
it) and torch and ONNX Runtime to one thread before anything is timed.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"
if hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, {max(os.sched_getaffinity(0))})

import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pyarrow.compute as pc  # noqa: E402
import pyarrow.parquet as pq  # noqa: E402
import torch  # noqa: E402
from torch import nn  # noqa: E402

from predictor.build import build_model  # noqa: E402
from predictor.checkpoint import SHIPPED_CHECKPOINTS, load_checkpoint  # noqa: E402
from predictor.config import DEFAULT_RUNTIME, RUNTIMES, TaskConfig, model_config  # noqa: E402
from predictor.runtime import runtime_predictor  # noqa: E402
from predictor.samples import load_samples, samples_from_tables  # noqa: E402
from tools.bench_before import BEFORE, ROOT, Worker, before_tree  # noqa: E402
from tools.benchdoc import benchmark_parser, write_figures, write_section  # noqa: E402

BATCHES = (1, 4, 8)
TARGETS_MS = {4: 5.0, 8: 8.0}
"""Issue 19: the median of one batched call of that many targets (ms)."""
P95_RATIO = 1.5
"""Issue 19: the p95 at most this times the median."""
ROUNDS = 10
SMALLER: dict[str, dict[str, int]] = {
    "d 32": {"d_encoder": 32, "d_decoder": 32},
    "d 32, 1 + 1 layers, PointNets of 2": {
        "d_encoder": 32,
        "d_decoder": 32,
        "n_encoder_layers": 1,
        "n_decoder_layers": 1,
        "polyline_layers": 2,
    },
}
"""Smaller configs than `small` (its overrides), measured untrained: what a smaller model buys."""


def timed(fn: Callable[[], object], repeat: int) -> tuple[float, float]:
    """Median and 95th percentile CPU time of `fn` (ms) over `repeat` calls after 3 warm-ups.

    The process's CPU time (one thread): on a shared machine far steadier than wall time,
    and on an idle core the same.
    """
    return side_by_side({"fn": fn}, repeat)["fn"]


def side_by_side(
    fns: dict[str, Callable[[], object]], repeat: int
) -> dict[str, tuple[float, float]]:
    """Median and p95 CPU time (ms) of each of `fns`, `repeat` calls each after 3 warm-ups.

    Interleaved in `ROUNDS` rounds, so that a change of load on a shared machine falls on
    every candidate alike.
    """
    for fn in fns.values():
        for _ in range(3):
            fn()
    times: dict[str, list[float]] = {name: [] for name in fns}
    per_round = max(1, repeat // ROUNDS)
    for _ in range(ROUNDS):
        for name, fn in fns.items():
            for _ in range(per_round):
                t0 = time.process_time()
                fn()
                times[name].append((time.process_time() - t0) * 1e3)
    out = {}
    for name, t in times.items():
        t.sort()
        out[name] = (statistics.median(t), t[min(len(t) - 1, int(0.95 * len(t)))])
    return out


def make_run(folder: Path) -> Path:
    """A short hazard run with 8 targets: the samples the latencies are measured on."""
    cmd = [
        sys.executable, "-m", "cosim", "run", "--net", "ring_merge", "--hazards", "16",
        "--targets", "8", "--seed", "3", "--predictor", "none", "--out", str(folder),
    ]  # fmt: skip
    subprocess.run(cmd, check=True, capture_output=True)
    return folder


def untrained(
    name: str = "risk_aware", label: str = "small", **overrides: int
) -> tuple[str, str, nn.Module, TaskConfig]:
    """(label, model name, model, task) of a randomly initialised model of the small config."""
    torch.manual_seed(0)
    config = replace(model_config(name, "small"), **overrides)
    points = np.random.default_rng(0).normal(0.0, 20.0, (config.n_end, 2))
    model = build_model(name, config, points).eval()
    return f"untrained {name} ({label}, random weights)", name, model, config.task


Stats = dict[str, tuple[float, float]]


def _interleaved(workers: dict[str, Worker], op: str, repeat: int, **args: object) -> Stats:
    """{code: (median, p95)} of `repeat` calls of `op` in each worker, in `ROUNDS` rounds."""
    times: dict[str, list[float]] = {code: [] for code in workers}
    for _ in range(ROUNDS):
        for code, w in workers.items():
            times[code] += w.call(op, calls=max(1, repeat // ROUNDS), **args)
    stats = {}
    for code, t in times.items():
        t.sort()
        stats[code] = (statistics.median(t), t[min(len(t) - 1, int(0.95 * len(t)))])
    return stats


def before_and_now(
    checkpoints: list[Path], data: Path, run: Path, folder: Path, repeat: int
) -> tuple[list[tuple[str, int, str, Stats]], list[tuple[str, int, str, Stats]]]:
    """`predict` and one in-loop prediction step, in two codes: (predict rows, loop rows).

    Each row (checkpoint, targets, runtime, {code: (median, p95)}), the code of
    `tools.bench_before.BEFORE` and this tree's, each a worker process on this core
    (`tools.bench_worker`), their calls interleaved in `ROUNDS` rounds. The loop's step
    (`PredictionLoop.predict`: the history buffers' arrays, `samples_from_history`,
    `predict`, the world frame) runs on the histories of `run`'s busiest event at its onset.
    """
    trees = {"before": before_tree(BEFORE, folder), "now": ROOT}
    calls, steps = [], []
    for path in checkpoints:
        workers = {code: Worker(tree, f"{code} code") for code, tree in trees.items()}
        try:
            vehicles = []
            for w in workers.values():
                w.call("predict_setup", checkpoint=str(path.resolve()), data=str(data),
                       batches=list(BATCHES), runtimes=list(RUNTIMES))  # fmt: skip
                vehicles = w.call("loop_setup", checkpoint=str(path.resolve()), run=str(run),
                                  runtimes=list(RUNTIMES))  # fmt: skip
            for b in BATCHES:
                for r in RUNTIMES:
                    stats = _interleaved(workers, "predict", repeat, runtime=r, targets=b)
                    calls.append((path.name, b, r, stats))
                    stats = _interleaved(
                        workers, "loop", repeat // 2, runtime=r, targets=vehicles[:b]
                    )
                    steps.append((path.name, min(b, len(vehicles)), r, stats))
        finally:
            for w in workers.values():
                w.close()
    return calls, steps


def verdict(label: str, rows: list[tuple[str, str, int, int, str, float, float]]) -> list[str]:
    """Issue 19's latency targets, met or missed, for the rows of `label` in the default runtime."""
    out = []
    for _, _, _, b, runtime, median, p95 in rows:
        if b in TARGETS_MS and runtime == DEFAULT_RUNTIME:
            ok = median <= TARGETS_MS[b] and p95 <= P95_RATIO * median
            out.append(
                f"{b} targets, {label}, {runtime}: {median:.1f} ms median, p95 {p95:.1f} ms, "
                f"against at most {TARGETS_MS[b]:.0f} ms and p95 at most {P95_RATIO} x the "
                f"median ({'met' if ok else 'missed'})."
            )
    return out


def main() -> None:
    """Measure, print, and write the `inference` section of docs/benchmarks.md."""
    parser = benchmark_parser(__doc__)
    parser.add_argument("--checkpoint", action="append", type=Path, help="checkpoint JSON")
    parser.add_argument("--data", type=Path, help="a run or dataset folder (default: a new run)")
    parser.add_argument("--repeat", type=int, default=200)
    parser.add_argument("--no-smaller", action="store_true", help="skip the smaller models")
    args = parser.parse_args()
    torch.set_num_threads(1)
    checkpoints = args.checkpoint or [p for p in SHIPPED_CHECKPOINTS.values() if p.is_file()]
    load_before = os.getloadavg()[0]

    with tempfile.TemporaryDirectory() as tmp:
        data = args.data or make_run(Path(tmp) / "run")
        models = []
        for path in checkpoints:
            model, info = load_checkpoint(path, "cpu")
            models.append((path.name, info.model_name, model, info.config.task))
        if not models:
            models.append(untrained())
        if not args.no_smaller:
            models += [untrained("risk_aware", label, **o) for label, o in SMALLER.items()]
        rows: list[tuple[str, str, int, int, str, float, float]] = []
        for label, model_name, model, task in models:
            samples = load_samples(data, None, task, cache_dir=False)
            if len(samples) < max(BATCHES):
                raise SystemExit(f"{data}: {len(samples)} samples, need {max(BATCHES)}")
            params = sum(p.numel() for p in model.parameters())
            stem = Path(label).stem if label.endswith(".json") else "bench-" + label.split()[1]
            runtimes = {r: runtime_predictor(model, stem, r) for r in RUNTIMES}
            for b in BATCHES:
                batch = samples.batch(np.arange(b))
                fns: dict[str, Callable[[], object]] = {
                    r: (lambda batch=batch, p=p: p.predict(batch)) for r, p in runtimes.items()
                }
                for r, (median, p95) in side_by_side(fns, args.repeat).items():
                    rows.append((label, model_name, params, b, r, median, p95))
        # Building samples from tables: the same events, taken b at a time.
        run = next(iter(sorted(Path(data).glob("**/events.parquet")))).parent
        events = pq.read_table(run / "events.parquet")
        tracks = pq.read_table(run / "tracks.parquet")
        lanes = pq.read_table(run / "lanes.parquet")
        build = []
        task = models[0][3]
        for b in BATCHES:
            ev = events.slice(0, b)
            tr = tracks.filter(pc.is_in(tracks["event_id"], ev["event_id"]))
            median, p95 = timed(
                lambda ev=ev, tr=tr: samples_from_tables(ev, tr, lanes, task), args.repeat // 10
            )
            build.append((b, median, p95))
        codes, in_loop = before_and_now(
            checkpoints, Path(data).resolve(), run.resolve(), Path(tmp) / "before", args.repeat
        )
    load_after = os.getloadavg()[0]

    torch_ms = {(r[0], r[3]): r[5] for r in rows if r[4] == "torch"}
    lines = [
        "| checkpoint | model | parameters | targets | runtime | median (ms) | p95 (ms) "
        "| p95 / median | torch / this |",
        "|---|---|---:|---:|---|---:|---:|---:|---:|",
    ]
    for name, model_name, params, b, r, median, p95 in rows:
        lines.append(
            f"| {name} | {model_name} | {params:,} | {b} | {r} | {median:.1f} | {p95:.1f} "
            f"| {p95 / median:.2f} | {torch_ms[(name, b)] / median:.2f}x |"
        )
    lines += [
        "",
        "Building the samples from the tables (agent frames, map polylines, risk features, and"
        " the future and its risk, which the loop's `samples_from_history` does without):",
        "",
        "| targets | build median (ms) | p95 (ms) |",
        "|---:|---:|---:|",
    ]
    lines += [f"| {b} | {median:.1f} | {p95:.1f} |" for b, median, p95 in build]
    lines += [
        "",
        f"Before and after issue 19's speed work, in main's code at {BEFORE} and in this tree, "
        "each a worker process on the same core (`tools.bench_worker`), their calls "
        f"interleaved in {ROUNDS} rounds: `predict` ({args.repeat} calls each), and one "
        "prediction step in the loop (`cosim.online_prediction.PredictionLoop.predict`: the "
        "history buffers' arrays, `samples_from_history`, `predict`, the world frame; "
        f"{args.repeat // 2} calls each), the targets in one neighbourhood (an event window at "
        "its onset):",
        "",
        "| checkpoint | call | targets | runtime | before median (ms) | p95 (ms) "
        "| now median (ms) | p95 (ms) | before / now |",
        "|---|---|---:|---|---:|---:|---:|---:|---:|",
    ]
    for what, rows_of in (("predict", codes), ("loop step", in_loop)):
        lines += [
            f"| {n} | {what} | {b} | {r} | {c['before'][0]:.1f} | {c['before'][1]:.1f} "
            f"| {c['now'][0]:.1f} | {c['now'][1]:.1f} | {c['before'][0] / c['now'][0]:.2f}x |"
            for n, b, r, c in rows_of
        ]
    first = models[0][0]
    verdicts = verdict(first, [r for r in rows if r[0] == first])
    body = (
        f"One core, one thread, {args.repeat} calls per runtime after 3 warm-ups, interleaved in "
        f"{ROUNDS} rounds, CPU time. `onnx` (the loop's default, `predictor.runtime`): "
        "`final_layer` exported by `torch.export` and `torch.onnx` and run by ONNX Runtime; "
        "`torch`: eager PyTorch (`--runtime torch`); the same NMS after each. The `untrained` "
        "rows are randomly initialised models (random weights and intention points), measured "
        "for their cost only. Load average (1 min) before and after: "
        f"{load_before:.1f} and {load_after:.1f} on {os.cpu_count()} CPUs. "
        + " ".join(verdicts)
        + "\n\n"
        + "\n".join(lines)
        + "\n"
    )
    print(body)
    write_figures(
        args.json,
        [
            (f"inference latency, {name}, {b} target{'s' if b > 1 else ''}, {r}",
             f"{median:.1f} ms", f"p95 {p95:.1f} ms; the target: "
             + (f"{TARGETS_MS[b]:.0f} ms" if b in TARGETS_MS else "none"))
            for name, _, _, b, r, median, p95 in rows
            if name == first and r == DEFAULT_RUNTIME
        ],
    )  # fmt: skip
    if not args.no_doc:
        command = "python -m tools.bench_inference" + (
            "".join(f" --checkpoint {p}" for p in args.checkpoint) if args.checkpoint else ""
        )
        write_section("inference", "Inference latency", command, body)


if __name__ == "__main__":
    main()
