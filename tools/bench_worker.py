"""A benchmark worker: timed calls of the `predictor` it imports, asked for over stdin.

Run by `tools.bench_before.Worker` as a script, with `PYTHONPATH` on the tree to time (today's,
or another revision's from `before_tree`): it imports only what both have (`predictor`,
numpy, torch), never `tools`. One JSON request a line in, one answer a line out
(`{"result": ...}` or `{"error": ...}`); the requests are `OPS`. Times are the CPU time of
this process (one thread) in ms, per call.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import traceback  # noqa: E402
from collections.abc import Callable, Iterator  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402
from torch import nn  # noqa: E402

STATE: dict[str, Any] = {}


def _times(fn: Callable[[], object], calls: int) -> list[float]:
    out = []
    for _ in range(calls):
        t0 = time.process_time()
        fn()
        out.append((time.process_time() - t0) * 1e3)
    return out


def predict_setup(checkpoint: str, data: str, batches: list[int], runtimes: list[str]) -> int:
    """Load `checkpoint` in each runtime and the first `b` onset samples of `data` for each b.

    Returns the model's parameter count. Three warm-up calls of each.
    """
    from predictor.checkpoint import load_checkpoint
    from predictor.runtime import runtime_predictor
    from predictor.samples import load_samples

    model, info = load_checkpoint(Path(checkpoint), "cpu")
    samples = load_samples(Path(data), None, info.config.task, cache_dir=False)
    STATE["predictors"] = {r: runtime_predictor(model, Path(checkpoint).stem, r) for r in runtimes}
    STATE["batches"] = {b: samples.batch(np.arange(b)) for b in batches}
    for p in STATE["predictors"].values():
        for batch in STATE["batches"].values():
            for _ in range(3):
                p.predict(batch)
    return sum(p.numel() for p in model.parameters())


def predict(runtime: str, targets: int, calls: int) -> list[float]:
    """The CPU times of `calls` batched predictions of `targets` targets in `runtime`."""
    predictor, batch = STATE["predictors"][runtime], STATE["batches"][targets]
    return _times(lambda: predictor.predict(batch), calls)


def loop_setup(checkpoint: str, run: str, runtimes: list[str]) -> list[str]:
    """A `PredictionLoop` per runtime, fed the frames of `run`'s busiest event up to its onset.

    The event with the most vehicles on the road at its onset, frame by frame as `cosim run`
    feeds them. Returns the vehicles on the road at the onset (the targets to ask for).
    """
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    from cosim.online_prediction import PredictionLoop, choose_predictor
    from cosim.simulation import Frame
    from predictor.config import TaskConfig
    from predictor.samples import STATE_COLUMNS

    task = TaskConfig()
    columns = [*STATE_COLUMNS, "event_id", "frame", "vehicle_id", "vclass"]
    tracks = pq.read_table(Path(run) / "tracks.parquet", columns=columns)
    at_onset = tracks.filter(pc.equal(tracks["frame"], task.onset_frame))
    counts = pc.value_counts(at_onset["event_id"]).to_pylist()
    event = max(counts, key=lambda c: c["counts"])["values"]
    mine = tracks.filter(pc.equal(tracks["event_id"], event))
    cols = {c: mine[c].to_numpy(zero_copy_only=False) for c in mine.column_names}
    lanes = pq.read_table(Path(run) / "lanes.parquet")
    loops = {r: PredictionLoop(choose_predictor(checkpoint, runtime=r), lanes) for r in runtimes}
    for f in range(task.onset_frame + 1):
        sel = cols["frame"] == f
        ids = [str(v) for v in cols["vehicle_id"][sel]]
        states = {k: cols[k][sel].astype(np.float64) for k in STATE_COLUMNS}
        frame = Frame(step=f, time=f * 0.05, vehicle_id=ids, lane_id=[""] * len(ids),
                      vclass=[str(c) for c in cols["vclass"][sel]], **states)  # fmt: skip
        for loop in loops.values():
            loop.push(frame)
    STATE["loops"], STATE["onset"] = loops, task.onset_frame
    now = [str(v) for v in cols["vehicle_id"][cols["frame"] == task.onset_frame]]
    for loop in loops.values():
        for _ in range(3):
            loop.predict(task.onset_frame, now[:4])
    return now


def loop(runtime: str, targets: list[str], calls: int) -> list[float]:
    """The CPU times of `calls` prediction steps of the loop (`PredictionLoop.predict`)."""
    prediction_loop, onset = STATE["loops"][runtime], STATE["onset"]
    return _times(lambda: prediction_loop.predict(onset, targets), calls)


def _step_of(model: nn.Module) -> tuple[torch.optim.Optimizer, Callable[[Any], object]]:
    """The optimizer and the training step of this tree's `predictor.train`.

    Its `adamw` and `train_step` where it has them; before them, what `train` did inline.
    """
    from predictor import train

    if hasattr(train, "train_step"):
        optimizer = train.adamw(model, 1e-4, 0.01)
        return optimizer, lambda batch: train.train_step(model.loss, model, optimizer, batch, 1e3)
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-4, weight_decay=0.01)

    def step(batch: Any) -> None:
        terms = model.loss(batch)
        optimizer.zero_grad(set_to_none=True)
        terms.total.backward()
        nn.utils.clip_grad_norm_(model.parameters(), 1000.0)
        optimizer.step()

    return optimizer, step


def _batches(sizes: np.ndarray, n: int, batch_size: int, bucket: bool) -> Iterator[np.ndarray]:
    from predictor.samples import bucketed_batches

    rng = np.random.default_rng(0)
    while True:
        if bucket:
            yield from bucketed_batches(sizes, batch_size, rng)
        else:
            order = rng.permutation(n)
            yield from (order[i : i + batch_size] for i in range(0, n, batch_size))


def train_setup(data: list[str], batch_size: int, setups: list[dict[str, Any]]) -> int:
    """A `risk_aware` small model per setup (the same initial weights), its batches, its step.

    Each setup: `name`, `bucket`, `attention_dropout`, `query_centre_update`. Returns the
    parameter count.
    """
    from predictor.build import build_model
    from predictor.config import model_config
    from predictor.samples import Samples, load_samples

    base = model_config("risk_aware", "small")
    samples = Samples.concat(
        [load_samples(Path(f), None, base.task, cache_dir=False) for f in data], base.task
    )
    points = np.random.default_rng(0).normal(0.0, 20.0, (base.n_end, 2))
    torch.manual_seed(0)
    first = None
    STATE["samples"], STATE["setups"] = samples, {}
    for s in setups:
        config = model_config(
            "risk_aware",
            "small",
            attention_dropout=s["attention_dropout"],
            query_centre_update=s["query_centre_update"],
        )
        model = build_model("risk_aware", config, points)
        first = model.state_dict() if first is None else first
        model.load_state_dict(first)
        model.train()
        _, step = _step_of(model)
        batches = _batches(samples.sizes(), len(samples), batch_size, s["bucket"])
        STATE["setups"][s["name"]] = (model, step, batches)
    return sum(p.numel() for p in model.parameters())


def train(setup: str, calls: int) -> dict[str, list[Any]]:
    """The CPU times of `calls` training steps of `setup` (gathering the batch included).

    Returns `{"times": [...], "sizes": [[N, M], ...]}`: each batch's agent and polyline axes.
    """
    _, step, batches = STATE["setups"][setup]
    samples = STATE["samples"]
    times, sizes = [], []
    for _ in range(calls):
        t0 = time.process_time()
        batch = samples.batch(next(batches))
        step(batch)
        times.append((time.process_time() - t0) * 1e3)
        sizes.append([int(batch.agents.shape[1]), int(batch.map.shape[1])])
    return {"times": times, "sizes": sizes}


OPS: dict[str, Callable[..., Any]] = {
    "predict_setup": predict_setup,
    "predict": predict,
    "loop_setup": loop_setup,
    "loop": loop,
    "train_setup": train_setup,
    "train": train,
}


def main() -> None:
    """Answer requests until stdin closes."""
    torch.set_num_threads(1)
    for line in sys.stdin:
        request = json.loads(line)
        op = request.pop("op")
        try:
            answer = {"result": OPS[op](**request)}
        except Exception as err:  # the benchmark reports it and stops
            traceback.print_exc()
            answer = {"error": f"{op}: {type(err).__name__}: {err}"}
        sys.stdout.write(json.dumps(answer) + "\n")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
