"""Samples of the present from a live history, for prediction in the simulation loop."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

import risk
from predictor._types import BoolArray, FloatArray
from predictor.config import TaskConfig
from predictor.contract.tables import STATE_COLUMNS
from predictor.contract.window import NEIGHBOUR_RADIUS, collision_group
from predictor.features import TYPE_OF_VCLASS, VEHICLE_TYPES
from predictor.samples.arrays import Samples, empty_samples, zero_arrays
from predictor.samples.convert import history_features
from predictor.samples.lanes import LanePoints, map_polylines_around


def samples_from_history(
    vehicle_id: Sequence[str],
    states: Mapping[str, FloatArray],
    valid: BoolArray,
    vclass: Sequence[str],
    targets: Sequence[int],
    lanes: LanePoints,
    task: TaskConfig,
    radius: float = NEIGHBOUR_RADIUS,
) -> Samples:
    """Samples of the present for prediction in the loop: every target predicted from now.

    The conversion `samples_from_tables` makes of an event's window at its onset, for the
    current moment instead, and for all targets at once: each target's agents are the
    vehicles within `radius` of it at some history step, ordered and cut as
    `_event_sample` does (nearest at their last observed step first, ties in id order),
    their features and risk input from the same `history_features`; no future (every
    future step invalid, so the future, future risk and `others_*` arrays are empty).
    Shapes: V vehicles, Th = `task.history_steps`, E targets.

    Args:
        vehicle_id: SUMO ids `(V,)`.
        states: the state columns of `tracks.parquet` (`x`, `y`, `heading`, `speed`, `accel`,
            `yaw_rate`, `length`, `width`), each `(V, Th)`, world frame, SI units, at the
            history steps of `task` (every `task.stride`-th frame, the last one now).
        valid: `(V, Th)` the vehicle is on the road at that step.
        vclass: SUMO vehicle class of each vehicle `(V,)`.
        targets: row of each target `(E,)`; it must be valid at the last step.
        lanes: the map, resampled once (`resample_lanes`).
        task: the sample definition.
        radius: neighbourhood of a target (m); by default the one a recorded window keeps.

    Returns:
        E samples; `event_id` is the index into `targets`, `group` non-collision.

    Raises:
        ValueError: shapes disagree, a target is not valid now, or a vehicle class is unknown.
    """
    th, n_max = task.history_steps, task.max_agents
    v = len(vehicle_id)
    if valid.shape != (v, th) or any(states[c].shape != (v, th) for c in STATE_COLUMNS):
        raise ValueError(f"samples_from_history: states and valid must be ({v}, {th}) arrays")
    e_n = len(targets)
    if e_n == 0:
        return empty_samples(task)
    tgt = np.asarray(targets, np.int64)
    for t in tgt.tolist():
        if not valid[t, -1]:
            raise ValueError(f"target {vehicle_id[t]!r} is not on the road now")
    x, y = states["x"], states["y"]
    gap = np.hypot(x[None] - x[tgt, None], y[None] - y[tgt, None])  # (E, V, Th)
    near: BoolArray = np.any(valid[None] & valid[tgt, None] & (gap <= radius), axis=2)  # (E, V)
    near[np.arange(e_n), tgt] = False
    for c in {vclass[i] for i in np.flatnonzero(near.any(axis=0)).tolist() + tgt.tolist()}:
        if c not in TYPE_OF_VCLASS:
            raise ValueError(f"vehicle class {c!r} has no type category")

    # The agents as `_event_sample` orders them: the target, then the nearest (at their last
    # observed history step) first, ties in id order; row v pads (never valid).
    last = th - 1 - np.argmax(valid[:, ::-1], axis=1)  # (V,)
    at_last = np.arange(v), last
    dist = np.hypot(x[at_last][None] - x[tgt, -1, None], y[at_last][None] - y[tgt, -1, None])
    by_id = np.argsort(np.asarray(vehicle_id, dtype=object), kind="stable")
    key = np.where(near, dist, np.inf)[:, by_id]
    order = np.argsort(key, axis=1, kind="stable")[:, : n_max - 1]
    found = np.isfinite(np.take_along_axis(key, order, axis=1))
    others = np.full((e_n, n_max - 1), v, np.int64)
    others[:, : order.shape[1]] = np.where(found, by_id[order], v)
    # Only the agent slots some target fills (n <= N): the rest are padding, whose features
    # and risk input are zeros; computing them was most of a step's sample building.
    n = 1 + int(found.sum(axis=1).max(initial=0))
    rows = np.concatenate([tgt[:, None], others[:, : n - 1]], axis=1)  # (E, n)

    padded: dict[str, FloatArray] = {}
    for name in STATE_COLUMNS:
        a = states[name]
        if name in ("length", "width"):
            # An absent step still needs a footprint for the risk code (it is masked out).
            a = np.where(valid, a, a.max(axis=1, keepdims=True))
        pad = 1.0 if name in ("length", "width") else 0.0
        padded[name] = np.concatenate([a, np.full((1, th), pad)])[rows]  # (E, N, Th)
    valid_h = np.concatenate([valid, np.zeros((1, th), np.bool_)])[rows]
    mass = np.array([risk.mass_of_vclass(c) for c in vclass] + [1.0])
    type_of = np.array([VEHICLE_TYPES.index(TYPE_OF_VCLASS[c]) if c in TYPE_OF_VCLASS else 0
                        for c in vclass] + [0])  # fmt: skip
    origin = np.stack([x[tgt, -1], y[tgt, -1], states["heading"][tgt, -1]], axis=-1)
    agents, risk_in = history_features(padded, valid_h, type_of[rows], mass[rows], origin, task)
    map_feats, map_valid = map_polylines_around(lanes, origin, task)
    arrays = zero_arrays(task, e_n)  # the future's arrays stay zero: it is unknown
    arrays["agents"][:, :n] = agents
    arrays["agents_valid"][:, :n] = valid_h
    arrays["risk"][:, :n] = risk_in
    arrays.update(
        map=map_feats,
        map_valid=map_valid,
        event_id=np.arange(e_n, dtype=np.int64),
        group=np.full(e_n, collision_group(None), np.int64),
        origin=origin,
        target_size=np.stack([states["length"][tgt, -1], states["width"][tgt, -1]], axis=-1),
        target_mass=mass[tgt],
        collision_time=np.full(e_n, np.nan),
        collision_rel_speed=np.full(e_n, np.nan),
    )
    return Samples(**arrays)
