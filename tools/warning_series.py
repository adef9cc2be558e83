"""Replaying recorded events and free driving through each warning source: the score series.

The half of `tools.warning` that computes: every source's score (P, or 1 / TTC) of each val
and test event's target at every warning step (10 Hz) from 3 s before the onset, and of the
chosen vehicles of free-flow runs at every step of their drive, replaying the recorded frames
through the code the loop runs (`cosim.warning`), cached per input digest. `tools.warning`
turns these series into each rule's figures, the operating points and the report.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from cosim.roads import route_edges
from cosim.simulation import Frame
from cosim.warning import (
    WARNING_DT,
    WARNING_STRIDE,
    PendingScores,
    PredictedCollision,
    WarningSource,
)
from predictor.contract.manifest import open_source
from predictor.contract.window import STEP_LENGTH, WINDOW, WINDOW_BEFORE

FIRST_FRAME = WINDOW_BEFORE - 60
"""The first window frame scored (3 s before the onset): a run of n steps can build up before
the false-alarm interval opens at onset - 2 s."""
SPLITS = ("val", "test")
CACHE_VERSION = 1
"""Bumped when the scores a cached file holds would change (the sources' code)."""
PREDICT_BATCH = 64
"""Samples per model call."""
STATE = ("x", "y", "heading", "speed", "accel", "yaw_rate", "length", "width")


# ---------------------------------------------------------------- replaying recorded frames


def frames_of(table: pa.Table, key: str) -> list[Frame]:
    """The frames of a window (`key` = `frame`) or a recording (`step`), ids sorted in each."""
    t = table.sort_by([(key, "ascending"), ("vehicle_id", "ascending")])
    cols = {c: t[c].to_numpy(zero_copy_only=False) for c in (key, *STATE)}
    ids = t["vehicle_id"].to_pylist()
    lanes = [lane or "" for lane in t["lane_id"].to_pylist()]
    vclass = t["vclass"].to_pylist()
    steps = cols[key]
    cuts = np.flatnonzero(np.diff(steps)) + 1
    out = []
    for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(steps)], strict=True):
        a, b = int(a), int(b)
        out.append(
            Frame(
                step=int(steps[a]),
                time=float(steps[a]) * STEP_LENGTH,
                vehicle_id=ids[a:b],
                **{c: cols[c][a:b].astype(np.float64) for c in STATE},
                lane_id=lanes[a:b],
                vclass=vclass[a:b],
            )
        )
    return out


def score_scene(
    sources: Sequence[WarningSource],
    frames: Sequence[Frame],
    plan: dict[int, list[str]],
    routes: dict[str, list[str]],
) -> dict[str, dict[tuple[int, str], float]]:
    """Each source's score of the vehicles `plan` names at each step, frames replayed in order.

    Args:
        sources: the warning sources (reset first).
        frames: consecutive frames.
        plan: step -> the vehicles to score then (each must be in that frame).
        routes: each scored vehicle's edges.

    Returns:
        per source name, {(step, vehicle): score}.
    """
    out: dict[str, dict[tuple[int, str], float]] = {s.name: {} for s in sources}
    for s in sources:
        s.reset()
    # The predictors share one task and map: their samples are made once, from the first's
    # histories, and predicted by each in batches as they come (a sample holds ~0.2 MB).
    predictors = [s for s in sources if isinstance(s, PredictedCollision)]
    others = [s for s in sources if not isinstance(s, PredictedCollision)]
    sampler = predictors[0] if predictors else None
    if any(p.task != predictors[0].task for p in predictors):
        raise ValueError("the predictors were trained on different sample definitions")
    queue: list[tuple[int, list[str], PendingScores]] = []

    def flush() -> None:
        for p in predictors:
            for (step, who, _), values in zip(queue, p.finish([q[2] for q in queue]), strict=True):
                out[p.name].update({(step, v): float(x) for v, x in zip(who, values, strict=True)})
        queue.clear()

    for f in frames:
        who = plan.get(f.step)
        if sampler is not None:
            sampler.push(f)
            if who:
                queue.append((f.step, who, sampler.sample(who)))
                if sum(len(q[1]) for q in queue) >= PREDICT_BATCH:
                    flush()
        for s in others:
            s.push(f)
            if who:
                values = s.scores(f, who, [routes[v] for v in who])
                out[s.name].update(
                    {(f.step, v): float(x) for v, x in zip(who, values, strict=True)}
                )
    flush()
    return out


@dataclass
class EventSeries:
    """The scores of the events of one split: `(E, S)` per source, NaN where not scored.

    Attributes:
        event_id: `(E,)`.
        collision_time: `(E,)` s after onset, NaN if none.
        times: `(S,)` s after onset of the warning steps.
        scores: source name -> `(E, S)`.
    """

    event_id: np.ndarray
    collision_time: np.ndarray
    times: np.ndarray
    scores: dict[str, np.ndarray]


@dataclass
class FreeSeries:
    """The scores of free driving of one split: per source `(F, S)`, NaN padded.

    Attributes:
        vehicles: `(F,)` labels `run/vehicle`.
        scores: source name -> `(F, S)`.
        hours: hours of driving scored (the scored steps x 0.1 s).
    """

    vehicles: list[str]
    scores: dict[str, np.ndarray]
    hours: float


def _cached(cache: Path | None, what: dict[str, Any], compute: Any) -> dict[str, np.ndarray]:
    """`compute()` (arrays by name), kept in `cache` under a hash of `what` for the next run."""
    if cache is None:
        return dict(compute())
    key = hashlib.sha256(json.dumps(what, sort_keys=True).encode()).hexdigest()[:16]
    path = cache / f"{key}.npz"
    if path.is_file():
        with np.load(path) as f:
            return {k: f[k] for k in f.files}
    arrays = dict(compute())
    cache.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.npz")
    np.savez_compressed(tmp, **arrays)
    tmp.rename(path)
    return arrays


def event_series(
    data: Path,
    make_sources: Any,
    splits: Sequence[str],
    limit: int,
    log: Any,
    cache: Path | None = None,
    sources_key: Any = None,
) -> dict[str, EventSeries]:
    """Score every event of `splits` (at most `limit` per split, 0 = all), shard by shard.

    With `cache`, each shard's scores are kept there (under a hash of the shard, its events
    and `sources_key`, which names the sources and their checkpoints) and read back next time.
    """
    src = open_source(data)
    steps = np.arange(FIRST_FRAME, WINDOW, WARNING_STRIDE)
    times = (steps - WINDOW_BEFORE) * STEP_LENGTH
    rows: dict[str, list[tuple[int, float, dict[str, np.ndarray]]]] = {s: [] for s in splits}
    taken = dict.fromkeys(splits, 0)
    for shard in src.shards:
        events = pq.read_table(shard.path / "events.parquet").to_pylist()
        ids = [int(e["event_id"]) for e in events]
        split = dict(zip(ids, src.split_of(ids), strict=True))
        wanted = []
        for e in events:
            name = split[int(e["event_id"])]
            if name in rows and (not limit or taken[name] < limit):
                wanted.append((name, e))
                taken[name] += 1
        if not wanted:
            continue
        what = {
            "shard": str(shard.path.resolve()),
            "events": [int(e["event_id"]) for _, e in wanted],
            "sources": sources_key,
        }
        got = _cached(
            cache, what, functools.partial(_score_events, shard, wanted, make_sources, steps, log)
        )
        for i, (name, e) in enumerate(wanted):
            tc = e["collision_time"]
            series = {k[2:]: v[i] for k, v in got.items() if k.startswith("s/")}
            rows[name].append((int(e["event_id"]), math.nan if tc is None else float(tc), series))
    out = {}
    for name in splits:
        r = rows[name]
        names = list(r[0][2]) if r else []
        out[name] = EventSeries(
            event_id=np.array([x[0] for x in r], np.int64),
            collision_time=np.array([x[1] for x in r], np.float64),
            times=times,
            scores={
                s: np.stack([x[2][s] for x in r]) if r else np.zeros((0, len(steps))) for s in names
            },
        )
    return out


def _score_events(
    shard: Any, wanted: list[tuple[str, dict[str, Any]]], make_sources: Any, steps: Any, log: Any
) -> dict[str, np.ndarray]:
    """Every source's scores `(E, S)` (`s/NAME`) of the `wanted` events of one shard."""
    sources = make_sources(wanted[0][1]["net"], pq.read_table(shard.path / "lanes.parquet"))
    tracks = pq.read_table(
        shard.path / "tracks.parquet",
        filters=[("event_id", "in", [int(e["event_id"]) for _, e in wanted])],
    )
    t0, c0 = time.perf_counter(), time.process_time()
    out: dict[str, list[np.ndarray]] = {f"s/{s.name}": [] for s in sources}
    for _, e in wanted:
        window = tracks.filter(pc.equal(tracks["event_id"], int(e["event_id"])))
        frames = frames_of(window, "frame")
        target = e["target_id"]
        tc = e["collision_time"]
        last = WINDOW if tc is None else WINDOW_BEFORE + round(tc / STEP_LENGTH)
        present = {f.step for f in frames if target in f.vehicle_id}
        plan = {int(s): [target] for s in steps if s < last and int(s) in present}
        mine = window.filter(pc.equal(window["vehicle_id"], target)).sort_by("frame")
        routes = {target: route_edges(mine["lane_id"].to_pylist())}
        got = score_scene(sources, frames, plan, routes)
        for name, values in got.items():
            out[f"s/{name}"].append(
                np.array([values.get((int(k), target), math.nan) for k in steps])
            )
    log(
        f"{shard.name}: {len(wanted)} events scored in {time.perf_counter() - t0:.0f} s "
        f"({time.process_time() - c0:.0f} s of CPU)"
    )
    return {k: np.stack(v) for k, v in out.items()}


def free_series(
    runs: Sequence[Path],
    make_sources: Any,
    vehicles: int,
    seconds: float,
    splits: Sequence[str],
    log: Any,
    cache: Path | None = None,
    sources_key: Any = None,
) -> dict[str, FreeSeries]:
    """Score `vehicles` passenger cars of each free-flow run at every warning step they drive.

    The first `vehicles` passenger cars to enter after the run's first minute (its warm-up),
    scored from a history's worth of frames after they entered until they leave (or for
    `seconds` s, 0: all); alternately assigned to `splits`. Cached as `event_series` is.
    """
    per: dict[str, list[tuple[str, dict[str, np.ndarray]]]] = {s: [] for s in splits}
    k = 0
    for run in runs:
        what = {
            "run": str(run.resolve()),
            "vehicles": vehicles,
            "seconds": seconds,
            "sources": sources_key,
        }
        got = _cached(
            cache, what, functools.partial(_score_free, run, make_sources, vehicles, seconds, log)
        )
        for i, v in enumerate(got.get("vehicles", np.zeros(0)).tolist()):
            series = {n[2:]: m[i][np.isfinite(m[i])] for n, m in got.items() if n.startswith("s/")}
            per[splits[k % len(splits)]].append((f"{run.name}/{v}", series))
            k += 1
    out = {}
    for name in splits:
        r = per[name]
        names = list(r[0][1]) if r else []
        width = max((len(next(iter(x[1].values()))) for x in r), default=0)
        scores = {}
        for s in names:
            m = np.full((len(r), width), math.nan)
            for i, (_, ser) in enumerate(r):
                m[i, : len(ser[s])] = ser[s]
            scores[s] = m
        scored = int(np.isfinite(scores[names[0]]).sum()) if names else 0
        out[name] = FreeSeries([x[0] for x in r], scores, scored * WARNING_DT / 3600.0)
    return out


def _score_free(
    run: Path, make_sources: Any, vehicles: int, seconds: float, log: Any
) -> dict[str, np.ndarray]:
    """One free-flow run's chosen vehicles (`vehicles`) and their scores.

    `s/NAME`: `(V, S)` each vehicle's scores at its warning steps in order, NaN padded.
    """
    meta = json.loads((run / "run.json").read_text())
    lanes = pq.read_table(run / "lanes.parquet")
    table = pq.read_table(run / "trajectories.parquet")
    sources = make_sources(meta["net"], lanes)
    first_step = pc.min_max(table["step"])["min"].as_py()
    t = table.group_by("vehicle_id").aggregate([("step", "min"), ("step", "max")])
    vcl = table.group_by("vehicle_id").aggregate([("vclass", "min")])
    cls = dict(zip(vcl["vehicle_id"].to_pylist(), vcl["vclass_min"].to_pylist(), strict=True))
    warm = 40  # frames of history before a vehicle is scored (2 s)
    span = round(seconds / STEP_LENGTH) if seconds > 0 else 10**9
    enter = sorted(
        (int(a), v, min(int(b), int(a) + warm + span))
        for v, a, b in zip(
            t["vehicle_id"].to_pylist(), t["step_min"].to_pylist(), t["step_max"].to_pylist(),
            strict=True,
        )
        if cls[v] == "passenger" and int(a) >= first_step + 1200
    )[:vehicles]  # fmt: skip
    if not enter:
        return {}
    chosen = {v: (a, b) for a, v, b in enter}
    start, end = min(a for a, _, _ in enter) - warm, max(b for _, _, b in enter)
    table = table.filter(
        pc.and_(pc.greater_equal(table["step"], start), pc.less_equal(table["step"], end))
    )
    frames = frames_of(table, "step")
    lanes_of: dict[str, list[str]] = {v: [] for v in chosen}
    for f in frames:
        for i, v in enumerate(f.vehicle_id):
            if v in lanes_of:
                lanes_of[v].append(f.lane_id[i])
    routes = {v: route_edges(lanes_of[v]) for v in chosen}
    plan: dict[int, list[str]] = {}
    for f in frames:
        if f.step % WARNING_STRIDE:
            continue
        who = [
            v for v in f.vehicle_id if v in chosen and chosen[v][0] + warm <= f.step <= chosen[v][1]
        ]
        if who:
            plan[f.step] = who
    t0, c0 = time.perf_counter(), time.process_time()
    got = score_scene(sources, frames, plan, routes)
    log(
        f"{run.name}: {len(chosen)} free-driving vehicles scored in "
        f"{time.perf_counter() - t0:.0f} s ({time.process_time() - c0:.0f} s of CPU)"
    )
    grids = [[g for g in range(a + warm, b + 1) if g % WARNING_STRIDE == 0] for a, _, b in enter]
    width = max(len(g) for g in grids)
    out: dict[str, np.ndarray] = {"vehicles": np.array([v for _, v, _ in enter])}
    for name, vals in got.items():
        m = np.full((len(enter), width), math.nan)
        for i, ((_, v, _), grid) in enumerate(zip(enter, grids, strict=True)):
            m[i, : len(grid)] = [vals.get((g, v), math.nan) for g in grid]
        out[f"s/{name}"] = m
    return out
