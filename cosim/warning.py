"""Collision warnings: a score per target and step, raised at >= threshold for n steps in a row.

`shared/spec/metrics.md` (Online collision warning). A warning source scores each target at
every warning step (every `WARNING_STRIDE` recorded frames, 10 Hz, the models' step); the
warning is raised at a step where the score has been >= the threshold for `consecutive` steps
in a row (`WarningRule`). The sources:

- **A predictor's collision probability** (`PredictedCollision`: a learned checkpoint, or
  constant velocity). P = the summed renormalised probabilities of the target's top-6 modes
  that make contact with another vehicle. In the loop (and so here, offline, the same code)
  nobody knows the other vehicles' futures: they are extrapolated at constant velocity and
  heading from their state now (`constant_velocity_futures`), and no vehicle is marked as the
  hazard (a car cannot tell which vehicle is about to do something dangerous). This P is
  what an assist can act on; the offline P of `predictor.safety`, against the others' recorded
  futures, is not.
- **Time-to-collision** (`TimeToCollision`): the bumper-to-bumper TTC with the nearest
  vehicle ahead on the target's lane path (the path corridor of `cosim.closed_loop`); the
  score is 1 / TTC (1/s, 0 when not closing in), so a TTC threshold `tau_ttc` is the score
  threshold `1 / tau_ttc`.

Both need only what a car's sensors and map give: the frame (and, for a predictor, the frames
of its history) and the target's route.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import pyarrow as pa
from numpy.lib.stride_tricks import sliding_window_view

import risk
from cosim.closed_loop import MIN_REACH, REACH_TIME, nearest_ahead
from cosim.history import HistoryBuffer
from cosim.roads import Path2D, RoadMap
from cosim.simulation import Frame
from cosim.ssm import time_to_collision
from predictor.features import OTHERS_LAYOUT
from predictor.safety import collision_probability
from predictor.samples import LanePoints, Samples, resample_lanes, samples_from_history
from predictor.samples.frames import to_agent_frame, wrap_angle

if TYPE_CHECKING:
    from predictor.config import TaskConfig
    from predictor.prediction import Predictor

WARNING_STRIDE = 2
"""Recorded frames (20 Hz) between two warning steps: 10 Hz, the models' step."""
WARNING_DT = 0.1
"""Seconds between two warning steps."""
MAX_TTC_SCORE = 100.0
"""The TTC score (1/s) of a target whose gap is already gone (TTC 0)."""
SCORE_TOLERANCE = 1e-6
"""A score this close under the threshold reaches it: P is a sum of float32 probabilities,
which lands within 1e-7 either side of 1 when every mode touches (the shipped rule is P >= 1),
and which side depended on the runtime and the batching."""


@dataclass(frozen=True)
class WarningRule:
    """Raise a warning where the score has been >= `threshold` for `consecutive` steps.

    Attributes:
        threshold: score threshold (P for a predictor, 1 / tau_ttc (1/s) for TTC).
        consecutive: warning steps in a row, n >= 1 (`WARNING_DT` s each).
    """

    threshold: float
    consecutive: int

    def __post_init__(self) -> None:
        if not math.isfinite(self.threshold):
            raise ValueError(f"WarningRule.threshold must be finite, got {self.threshold}")
        if int(self.consecutive) != self.consecutive or self.consecutive < 1:
            raise ValueError(
                f"WarningRule.consecutive must be an integer >= 1, got {self.consecutive}"
            )

    def active(self, scores: Any) -> np.ndarray:
        """Where the warning is raised, `(..., S)` bool, over the last axis of `scores` `(..., S)`.

        Step s is raised if the scores of steps s - n + 1 .. s are all >= the threshold (within
        `SCORE_TOLERANCE`); NaN
        (no score: a step not predicted) breaks a run.
        """
        s = np.asarray(scores, np.float64)
        with np.errstate(invalid="ignore"):
            hit = s >= self.threshold - SCORE_TOLERANCE
        n = int(self.consecutive)
        if n == 1:
            return hit
        pad = np.zeros((*hit.shape[:-1], n - 1), np.bool_)
        windows = sliding_window_view(np.concatenate([pad, hit], axis=-1), n, axis=-1)
        return np.asarray(windows.all(axis=-1))


class WarningState:
    """The warning of each target step by step, as the loop sees it (`WarningRule` online)."""

    def __init__(self, rule: WarningRule) -> None:
        self.rule = rule
        self._run: dict[str, int] = {}

    def update(self, target: str, score: float) -> bool:
        """Count one warning step of `target`; whether its warning is raised now."""
        hit = math.isfinite(score) and score >= self.rule.threshold - SCORE_TOLERANCE
        run = self._run.get(target, 0) + 1 if hit else 0
        self._run[target] = run
        return run >= self.rule.consecutive

    def drop(self, target: str) -> None:
        """Forget one target's steps in a row (it counts from 0 again)."""
        self._run.pop(target, None)

    def forget(self, alive: set[str]) -> None:
        """Drop the targets no longer on the road."""
        for vid in [v for v in self._run if v not in alive]:
            del self._run[vid]


class WarningSource(Protocol):
    """Scores targets for a collision warning; higher is more alarming."""

    name: str

    def reset(self) -> None:
        """Forget every vehicle (a new scene)."""
        ...

    def push(self, frame: Frame) -> None:
        """See one frame (every recorded frame, before `scores`)."""
        ...

    def scores(
        self, frame: Frame, targets: Sequence[str], routes: Sequence[Sequence[str]]
    ) -> np.ndarray:
        """The score `(E,)` of each target (on the road in `frame`) now; `routes` its edges."""
        ...


# ---------------------------------------------------------------- a predictor's P


def constant_velocity_futures(
    states: dict[str, np.ndarray],
    valid: np.ndarray,
    vclass: Sequence[str],
    target: int,
    origin: np.ndarray,
    times: np.ndarray,
    max_others: int,
) -> tuple[np.ndarray, np.ndarray]:
    """The other vehicles' futures as a car would guess them: constant speed and heading.

    Args:
        states: state columns (`x`, `y`, `heading`, `speed`, `length`, `width`...) `(V,)` now,
            world frame, SI.
        valid: `(V,)` on the road now.
        vclass: `(V,)` SUMO vehicle classes.
        target: the target's row (left out).
        origin: `(3,)` the target's world x, y (m), heading (rad) now.
        times: `(Tf,)` seconds ahead.
        max_others: vehicles kept, nearest now first.

    Returns:
        `(max_others, Tf, len(OTHERS_LAYOUT))` in the target's agent frame (zero rows pad) and
        the mask `(max_others, Tf)`, as `predictor.samples.others_future` gives them.
    """
    x, y = states["x"], states["y"]
    gap = np.hypot(x - x[target], y - y[target])
    gap = np.where(valid, gap, np.inf)
    gap[target] = np.inf
    order = np.argsort(gap, kind="stable")[:max_others]
    keep = order[np.isfinite(gap[order])]
    h, v = states["heading"][keep], states["speed"][keep]
    t = np.asarray(times, np.float64)[None]
    wx = x[keep, None] + (v * np.cos(h))[:, None] * t
    wy = y[keep, None] + (v * np.sin(h))[:, None] * t
    xy = to_agent_frame(np.stack([wx, wy], axis=-1), origin)
    shape = xy.shape[:2]
    values = {
        "x": xy[..., 0],
        "y": xy[..., 1],
        "heading": np.broadcast_to(wrap_angle(h - origin[2])[:, None], shape),
        "speed": np.broadcast_to(v[:, None], shape),
        "yaw_rate": np.zeros(shape),
        "length": np.broadcast_to(states["length"][keep, None], shape),
        "width": np.broadcast_to(states["width"][keep, None], shape),
        "mass": np.broadcast_to(
            np.array([risk.mass_of_vclass(vclass[i]) for i in keep.tolist()])[:, None], shape
        ),
    }
    future = np.zeros((max_others, len(times), len(OTHERS_LAYOUT)))
    future[: len(keep)] = OTHERS_LAYOUT.stack(values)
    mask = np.zeros((max_others, len(times)), np.bool_)
    mask[: len(keep)] = True
    return future, mask


@dataclass(frozen=True)
class PendingScores:
    """One step's samples, not yet predicted (`PredictedCollision.sample`).

    Attributes:
        samples: E samples, one per target.
        others: `(E, V, Tf, len(OTHERS_LAYOUT))` the others' constant-velocity futures.
        others_valid: `(E, V, Tf)`.
    """

    samples: Samples
    others: np.ndarray
    others_valid: np.ndarray


class PredictedCollision:
    """A predictor's collision probability P as a warning score (module doc).

    Args:
        name: how reports call it.
        model: the predictor (a checkpoint's model, or `predictor.baselines.PhysicsPredictor`).
        task: its sample definition.
        lanes: `lanes.parquet` of the network.
    """

    def __init__(self, name: str, model: Predictor, task: TaskConfig, lanes: pa.Table) -> None:
        self.name = name
        self.model = model
        self.task = task
        self.lanes: LanePoints = resample_lanes(lanes, self.task.polyline_spacing)
        self._span = int(self.task.stride * (self.task.history_steps - 1) + 1)
        self.history = HistoryBuffer(self._span)

    def reset(self) -> None:
        """Forget every vehicle's history."""
        self.history = HistoryBuffer(self._span)

    def push(self, frame: Frame) -> None:
        """Append a frame to the histories."""
        self.history.push(frame)

    def sample(self, targets: Sequence[str]) -> PendingScores:
        """The samples of `targets` now, from the histories (what a car could observe)."""
        task = self.task
        ids, states, valid, vclass = self.history.history(task.stride, task.history_steps)
        row = {v: i for i, v in enumerate(ids)}
        rows = [row[t] for t in targets]
        samples = samples_from_history(ids, states, valid, vclass, rows, self.lanes, task)
        now = {name: values[:, -1] for name, values in states.items()}
        times = task.future_times
        futures = [
            constant_velocity_futures(
                now, valid[:, -1], vclass, r, samples.origin[e], times, task.max_others
            )
            for e, r in enumerate(rows)
        ]
        others = np.stack([f[0] for f in futures]) if futures else np.zeros((0,))
        others_valid = np.stack([f[1] for f in futures]) if futures else np.zeros((0,), bool)
        return PendingScores(samples, others, others_valid)

    def finish(self, pending: Sequence[PendingScores]) -> list[np.ndarray]:
        """P `(E,)` of each step's samples, all predicted in one batched call."""
        sizes = [len(p.samples) for p in pending]
        if sum(sizes) == 0:
            return [np.zeros(0) for _ in pending]
        samples = Samples.concat([p.samples for p in pending if len(p.samples)], self.task)
        pred = self.model.predict(samples.batch(np.arange(len(samples))))
        traj = pred.trajectories.detach().cpu().numpy().astype(np.float64)
        prob = pred.probabilities.detach().cpu().numpy().astype(np.float64)
        kept = [p for p in pending if len(p.samples)]
        p_all = collision_probability(
            traj,
            prob,
            np.concatenate([p.others for p in kept]),
            np.concatenate([p.others_valid for p in kept]),
            samples.target_size.astype(np.float64),
            samples.target_mass.astype(np.float64),
            self.task,
        )
        out, at = [], 0
        for n in sizes:
            out.append(p_all[at : at + n])
            at += n
        return out

    def scores(
        self, frame: Frame, targets: Sequence[str], routes: Sequence[Sequence[str]]
    ) -> np.ndarray:
        """P `(E,)` of each target now (`routes` are not needed)."""
        if not targets:
            return np.zeros(0)
        return self.finish([self.sample(targets)])[0]


# ---------------------------------------------------------------- time-to-collision


class TimeToCollision:
    """1 / TTC (1/s) with the nearest vehicle ahead on the target's lane path (module doc).

    Args:
        road: the network's lanes.
    """

    name = "ttc"

    def __init__(self, road: RoadMap) -> None:
        self.road = road
        self._paths: dict[tuple[str, tuple[str, ...]], Path2D] = {}

    def reset(self) -> None:
        """Nothing to forget (TTC looks at the frame only)."""

    def push(self, frame: Frame) -> None:
        """TTC needs no history."""

    def path(self, lane_id: str, route: Sequence[str]) -> Path2D | None:
        """The centreline path from `lane_id` along `route` (cached), None off the map."""
        if lane_id not in self.road.lanes:
            return None
        key = (lane_id, tuple(route))
        path = self._paths.get(key)
        if path is None:
            if len(self._paths) > 4096:
                self._paths.clear()
            path = self._paths[key] = self.road.path_ahead(lane_id, list(route))
        return path

    def ttc(self, frame: Frame, row: int, route: Sequence[str]) -> float:
        """TTC (s) of the vehicle at `row` with the one ahead on its path; inf if none closes."""
        path = self.path(frame.lane_id[row], route)
        if path is None:
            return math.inf
        x, y = float(frame.x[row]), float(frame.y[row])
        s_own, d_own, heading = path.project(x, y)
        half = 0.5 * float(frame.width[row])
        speed = float(frame.speed[row])
        reach = max(MIN_REACH, REACH_TIME * speed)
        ahead = nearest_ahead(frame, row, path, s_own, (d_own - half, d_own + half), reach)
        if ahead is None:
            return math.inf
        closing = speed * math.cos(float(frame.heading[row]) - heading) - ahead.speed
        ttc = float(time_to_collision(np.array([ahead.gap]), np.array([closing]))[0])
        return math.inf if math.isnan(ttc) else ttc

    def scores(
        self, frame: Frame, targets: Sequence[str], routes: Sequence[Sequence[str]]
    ) -> np.ndarray:
        """1 / TTC `(E,)` (1/s; 0 where nothing ahead closes in, `MAX_TTC_SCORE` at contact)."""
        index = {v: i for i, v in enumerate(frame.vehicle_id)}
        out = np.zeros(len(targets))
        for e, (t, route) in enumerate(zip(targets, routes, strict=True)):
            ttc = self.ttc(frame, index[t], route)
            out[e] = MAX_TTC_SCORE if ttc <= 1.0 / MAX_TTC_SCORE else 1.0 / ttc
        return out
