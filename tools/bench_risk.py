"""Benchmark `risk.pairwise_risk`: obstacle-frame risk evaluations per second on one core.

    python -m tools.bench_risk [--no-doc] [--json FIGURES.json]

Writes its section of docs/benchmarks.md and docs/risk.md unless `--no-doc`.

One obstacle-frame evaluation is p_i, cost_i and R_i of one obstacle in one frame (9 DRF
samples, the overlap test, the cost), plus its share of R_0. Two scenes, each for 1 target x
100 obstacles x 200 frames and for a batch of 64 targets:

- road: a three-lane road, straight for the first 100 frames and a 300 m radius curve for
  the rest, 100 vehicles within 150 m ahead of and behind the target, moving with the traffic;
- worst case: every obstacle inside the target's field, the target turning in every frame,
  so every obstacle-frame takes the full path (no obstacle is pruned as out of reach).

The baseline is the same formula as a plain per-point Python loop (`risk.reference`), timed
on a subset of obstacle-frames and extrapolated linearly (it is linear by construction).
Times are CPU times of the process (`time.process_time`), best and median of repeats: on a
shared machine they are far steadier than wall times, and on an idle one they are the same.
"""

from __future__ import annotations

import os

# One core: pin the process and keep numpy's libraries single-threaded (before numpy loads).
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"
if hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, {max(os.sched_getaffinity(0))})

import re  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from functools import partial  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import cast  # noqa: E402

import numpy as np  # noqa: E402

import risk  # noqa: E402
from risk.reference import State, pair_risk  # noqa: E402
from tools.benchdoc import benchmark_parser, write_figures, write_section  # noqa: E402

FIELDS = ("x", "y", "heading", "speed", "yaw_rate", "length", "width", "mass")
N_OBSTACLES, N_FRAMES, N_TARGETS = 100, 200, 64
DT = 0.05  # s, 20 Hz
RISK_DOC = Path(__file__).resolve().parents[1] / "docs" / "risk.md"


def road_scene(
    rng: np.random.Generator, batch: tuple[int, ...]
) -> tuple[risk.VehicleStates, risk.VehicleStates]:
    """Target and traffic on a three-lane road: straight, then a 300 m radius left curve."""
    t = np.arange(N_FRAMES) * DT
    lead = (*batch, 1)
    speed_t = rng.uniform(15, 30, (*batch, 1))
    # Obstacles: lane offsets, longitudinal gaps and speeds relative to the target.
    lane = rng.choice([-3.5, 0.0, 3.5], (*batch, N_OBSTACLES, 1))
    start = rng.uniform(-150, 150, (*batch, N_OBSTACLES, 1))
    speed_o = np.clip(speed_t[..., None] + rng.normal(0, 4, (*batch, N_OBSTACLES, 1)), 0, 40)
    s_t = speed_t * t  # arc length of the target along the road (m)
    s_o = start + speed_o * t
    # The road: straight (heading 0) up to where the target is at mid-window, then curving
    # left with k = 1/300.
    k_road = 1 / 300
    s_bend = speed_t * t[N_FRAMES // 2]

    def pose(
        s: np.ndarray, offset: np.ndarray, bend_at: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        heading = k_road * np.maximum(s - bend_at, 0.0)
        cx = np.minimum(s, bend_at) + np.sin(heading) / k_road
        cy = (1 - np.cos(heading)) / k_road
        return cx - offset * np.sin(heading), cy + offset * np.cos(heading), heading

    tx, ty, th = pose(s_t, np.zeros(lead), s_bend)
    yaw_t = np.where(s_t > s_bend, speed_t * k_road, 0.0)
    target = risk.VehicleStates(tx, ty, th, speed_t, yaw_t, 4.5, 1.8, 1500.0)
    ox, oy, oh = pose(s_o, lane, s_bend[..., None])
    truck = rng.random((*batch, N_OBSTACLES, 1)) < 0.15
    obstacles = risk.VehicleStates(
        ox,
        oy,
        oh,
        speed_o,
        np.where(s_o > s_bend[..., None], speed_o * k_road, 0.0),
        np.where(truck, 12.0, 4.5),
        np.where(truck, 2.5, 1.8),
        np.where(truck, risk.mass_of_vclass("truck"), risk.mass_of_vclass("passenger")),
    )
    return target, obstacles


def worst_scene(
    rng: np.random.Generator, batch: tuple[int, ...]
) -> tuple[risk.VehicleStates, risk.VehicleStates]:
    """Every obstacle in the field of a turning target, in every frame."""
    target = risk.VehicleStates(
        0.0, 0.0, 0.0, rng.uniform(10, 30, (*batch, N_FRAMES)), 0.1, 4.5, 1.8, 1500.0
    )
    shape = (*batch, N_OBSTACLES, N_FRAMES)
    obstacles = risk.VehicleStates(
        rng.uniform(4, 30, shape),
        rng.uniform(-5, 5, shape),
        rng.uniform(-0.5, 0.5, shape),
        rng.uniform(0, 30, shape),
        0.0,
        4.5,
        1.8,
        1500.0,
    )
    return target, obstacles


def best_time(fn: Callable[[], object], budget_s: float = 3.0) -> tuple[float, float]:
    """(best, median) CPU time of `fn` over repeats filling about `budget_s` seconds."""
    fn()
    times: list[float] = []
    start = time.process_time()
    while len(times) < 5 or (time.process_time() - start < budget_s and len(times) < 200):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return min(times), statistics.median(times)


def python_loop_time(target: risk.VehicleStates, obstacles: risk.VehicleStates, n: int) -> float:
    """Seconds per obstacle-frame of `risk.reference.pair_risk`, timed on n obstacle-frames."""
    rng = np.random.default_rng(0)
    picks = [
        (int(i), int(f))
        for i, f in zip(rng.integers(0, N_OBSTACLES, n), rng.integers(0, N_FRAMES, n), strict=True)
    ]

    def state(s: risk.VehicleStates, index: tuple[int, ...]) -> State:
        return cast(State, tuple(float(getattr(s, f)[index]) for f in FIELDS))

    pairs = [(state(target, (f,)), state(obstacles, (i, f))) for i, f in picks]
    best = float("inf")
    for _ in range(3):
        t0 = time.process_time()
        for tgt, obs in pairs:
            pair_risk(tgt, obs)
        best = min(best, time.process_time() - t0)
    return best / n


def in_reach(target: risk.VehicleStates, obstacles: risk.VehicleStates) -> float:
    """Fraction of obstacle-frames with p > 0 (a rough measure of the work done)."""
    return float((risk.pairwise_risk(target, obstacles).p > 0).mean())


def main() -> None:
    parser = benchmark_parser(__doc__)
    args = parser.parse_args()
    rng = np.random.default_rng(2024)
    rows = []
    singles = {}
    for name, scene in (("road", road_scene), ("worst case", worst_scene)):
        single = singles[name] = scene(rng, ())
        batched = scene(rng, (N_TARGETS,))
        loop_s = python_loop_time(*single, n=400)
        for label, (target, obstacles), n_targets in (
            ("1 target", single, 1),
            (f"{N_TARGETS} targets", batched, N_TARGETS),
        ):
            evals = n_targets * N_OBSTACLES * N_FRAMES
            best, median = best_time(partial(risk.pairwise_risk, target, obstacles))
            rows.append(
                (
                    name,
                    label,
                    evals,
                    in_reach(target, obstacles),
                    best,
                    median,
                    evals / best,
                    1 / loop_s,
                )
            )
            print(
                f"{name:10s} {label:10s} {evals / best / 1e6:6.2f} M/s (best {best * 1e3:.1f} ms)"
            )
    # End to end, as the predictor's pipeline calls it: the state containers are built (and
    # validated) from plain arrays, then the risk channels.
    target, obstacles = singles["road"]
    raw = [{f: np.array(getattr(s, f)) for f in FIELDS} for s in (target, obstacles)]
    best, median = best_time(
        lambda: risk.risk_features(risk.VehicleStates(**raw[0]), risk.VehicleStates(**raw[1]))
    )
    evals = N_OBSTACLES * N_FRAMES
    rows.append(
        (
            "road, `risk_features` from arrays",
            "1 target",
            evals,
            in_reach(target, obstacles),
            best,
            median,
            evals / best,
            rows[0][7],
        )
    )
    header = (
        "| scene | targets x obstacles x frames | p > 0 | best | median | "
        "evaluations/s (best) | Python loop evaluations/s | speed-up |\n"
        "|---|---|---|---|---|---|---|---|\n"
    )
    lines = [
        f"| {name} | {label} x {N_OBSTACLES} x {N_FRAMES} | {reach:.0%} | "
        f"{best * 1e3:.1f} ms | {median * 1e3:.1f} ms | {rate / 1e6:.2f} M | "
        f"{loop / 1e3:.1f} k | {rate / loop:,.0f}x |"
        for name, label, _, reach, best, median, rate, loop in rows
    ]
    body = (
        "One evaluation = p_i, cost_i and R_i of one obstacle in one frame (9 DRF samples, the "
        "overlap test, the cost) and its share of R_0, float64, one core "
        "(`OMP_NUM_THREADS=1`, pinned), CPU time of the process. The Python loop is "
        "`risk.reference.pair_risk` on 400 obstacle-frames of the same scene, extrapolated "
        "linearly. Target: 5 M evaluations/s. Load average while measuring: "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs.\n\n" + header + "\n".join(lines) + "\n"
    )
    print(body)
    write_figures(
        args.json,
        [
            (
                f"risk evaluations/s, {name}, {label}",
                f"{rate / 1e6:.2f} M",
                f"{rate / loop:,.0f}x the per-point Python loop ({loop / 1e3:.1f} k/s)",
            )
            for name, label, _, _, _, _, rate, loop in rows[:2]
        ],
    )
    if args.no_doc:
        return
    write_section(
        "risk", "Risk: obstacle-frame evaluations per second", "python -m tools.bench_risk", body
    )
    if RISK_DOC.exists():
        text = RISK_DOC.read_text()
        block = re.compile(r"<!-- bench:risk -->.*?<!-- /bench:risk -->", re.S)
        stamp = f"Measured {time.strftime('%Y-%m-%d')} with `python -m tools.bench_risk`.\n\n"
        replacement = f"<!-- bench:risk -->\n{stamp}{body}<!-- /bench:risk -->"
        RISK_DOC.write_text(block.sub(lambda _: replacement, text))


if __name__ == "__main__":
    main()
