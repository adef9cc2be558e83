"""The loop's cheaper forms compute what they replaced, bit for bit (no SUMO needed).

A shipped dataset must stay regenerable: a speed-up may not move a single float.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from cosim.events import window_rows
from cosim.roads import clip
from cosim.simulation import Frame

EDGES = (-0.0, 0.0, 1.0, -1.0, 0.5, -2.0, 1e-300, -5e-324, math.inf, -math.inf, math.nan)


def same_float(a: float, b: float) -> bool:
    """Equal as bits go: NaN is NaN, -0.0 is not 0.0."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)


def test_clip_is_numpy_clip_for_scalars() -> None:
    rng = np.random.default_rng(0)
    cases = list(itertools.product(EDGES, repeat=3))
    cases += [tuple(rng.normal(0.0, 3.0, 3)) for _ in range(5000)]
    for value, lo, hi in cases:
        want = float(np.clip(value, lo, hi))
        assert same_float(clip(value, lo, hi), want), (value, lo, hi)
        assert same_float(clip(np.float64(value), lo, np.float64(hi)), want), (value, lo, hi)


def _frame(step: int, ids: list[str], rng: np.random.Generator) -> Frame:
    n = len(ids)
    return Frame(
        step=step, time=0.05 * step, vehicle_id=ids,
        x=rng.uniform(-150.0, 150.0, n), y=rng.uniform(-150.0, 150.0, n),
        heading=rng.uniform(-3.0, 3.0, n), speed=rng.uniform(0.0, 30.0, n),
        accel=rng.normal(0.0, 2.0, n), yaw_rate=rng.normal(0.0, 0.1, n),
        length=np.full(n, 4.5), width=np.full(n, 1.8),
        lane_id=["e_0" if i % 3 else "" for i in range(n)], vclass=["passenger"] * n,
    )  # fmt: skip


def _window_rows_frame_by_frame(frames: list[Frame], target: str, radius: float) -> set[str]:
    """The definition: every vehicle within `radius` of the target at a frame holding both."""
    keep: set[str] = set()
    for f in frames:
        if target not in f.vehicle_id:
            continue
        i = f.vehicle_id.index(target)
        near = np.hypot(f.x - f.x[i], f.y - f.y[i]) <= radius
        keep.update(v for v, n in zip(f.vehicle_id, near.tolist(), strict=True) if n)
    return keep


def test_window_rows_keep_the_vehicles_near_the_target_frame_by_frame() -> None:
    rng = np.random.default_rng(1)
    pool = [f"v{i}" for i in range(40)]
    frames = []
    for step in range(200):
        ids = sorted(rng.choice(pool, size=int(rng.integers(0, 30)), replace=False).tolist())
        if step % 7 == 0 and "v3" in ids:
            ids.remove("v3")  # frames without the target
        frames.append(_frame(step, ids, rng))
    keep = _window_rows_frame_by_frame(frames, "v3", 100.0)
    rows = window_rows(5, frames, "v3", "v4")
    assert set(rows.vehicles) == keep
    cols = rows.columns
    want_ids = [v for f in frames for v in f.vehicle_id if v in keep]
    assert cols["vehicle_id"] == want_ids
    for name in ("x", "y", "heading", "speed"):
        want = np.concatenate([getattr(f, name) for f in frames])
        mask = np.array([v in keep for f in frames for v in f.vehicle_id], dtype=bool)
        assert np.array_equal(cols[name], want[mask])  # type: ignore[arg-type]
