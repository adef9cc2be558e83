"""The map: lane centrelines resampled once per network, and the polylines around a target."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from predictor._types import AnyArray, BoolArray, FloatArray, IntArray
from predictor.config import TaskConfig
from predictor.features import MAP_LAYOUT
from predictor.samples.frames import to_agent_frame


@dataclass(frozen=True)
class LanePoints:
    """Every lane's centreline resampled at a fixed spacing, world frame.

    Attributes:
        xy: points `(L, 2)` (m).
        direction: unit tangents `(L, 2)`.
        lane: lane index of each point `(L,)`, points of one lane contiguous and in order.
        width: lane width at each point `(L,)` (m).
        internal: junction-internal lane `(L,)`.
    """

    xy: FloatArray
    direction: FloatArray
    lane: IntArray
    width: FloatArray
    internal: BoolArray


def resample_lanes(lanes: pa.Table, spacing: float) -> LanePoints:
    """Resample the centrelines of `lanes.parquet` every `spacing` metres (ends included).

    Raises:
        ValueError: a centreline has fewer than 2 points.
    """
    cols = lanes.to_pydict()
    xy_parts, dir_parts, lane_parts, width_parts, internal_parts = [], [], [], [], []
    for k, (lane_id, line, width, internal) in enumerate(
        zip(cols["lane_id"], cols["centerline"], cols["width"], cols["internal"], strict=True)
    ):
        pts = np.array([[p["x"], p["y"]] for p in line], dtype=np.float64)
        if len(pts) < 2:
            raise ValueError(f"lane {lane_id!r}: a centreline needs >= 2 points, has {len(pts)}")
        seg = np.diff(pts, axis=0)
        seg_len = np.hypot(seg[:, 0], seg[:, 1])
        keep = seg_len > 1e-9
        if not keep.any():
            continue
        pts = np.concatenate([pts[:1], pts[1:][keep]])
        seg, seg_len = seg[keep], seg_len[keep]
        s = np.concatenate([[0.0], np.cumsum(seg_len)])
        n = max(2, int(np.ceil(s[-1] / spacing)) + 1)
        at = np.linspace(0.0, s[-1], n)
        xy = np.stack([np.interp(at, s, pts[:, 0]), np.interp(at, s, pts[:, 1])], axis=-1)
        which = np.clip(np.searchsorted(s, at, side="right") - 1, 0, len(seg) - 1)
        direction = seg[which] / seg_len[which, None]
        xy_parts.append(xy)
        dir_parts.append(direction)
        lane_parts.append(np.full(n, k, dtype=np.int64))
        width_parts.append(np.full(n, float(width)))
        internal_parts.append(np.full(n, bool(internal)))
    if not xy_parts:
        return LanePoints(
            np.zeros((0, 2)),
            np.zeros((0, 2)),
            np.zeros(0, np.int64),
            np.zeros(0),
            np.zeros(0, np.bool_),
        )
    return LanePoints(
        xy=np.concatenate(xy_parts),
        direction=np.concatenate(dir_parts),
        lane=np.concatenate(lane_parts),
        width=np.concatenate(width_parts),
        internal=np.concatenate(internal_parts),
    )


def map_polylines(
    lanes: LanePoints, origin: FloatArray, task: TaskConfig
) -> tuple[AnyArray, BoolArray]:
    """The map polylines around `origin`: features `(M, P, len(MAP_LAYOUT))` and mask `(M, P)`.

    Points within `task.map_radius` of the origin are kept; each unbroken run of kept points
    of one lane is cut into polylines of `task.polyline_points` points; the `max_polylines`
    polylines with the nearest point are kept, nearest first. `map_polylines_around` of one
    origin.
    """
    feats, valid = map_polylines_around(lanes, np.asarray(origin, np.float64)[None], task)
    return feats[0], valid[0]


def map_polylines_around(
    lanes: LanePoints, origins: FloatArray, task: TaskConfig
) -> tuple[AnyArray, BoolArray]:
    """`map_polylines` of E origins `(E, 3)` at once: `(E, M, P, F)` and `(E, M, P)`.

    Each origin's polylines are what it alone would give; the points of every origin go
    through each step together (the loop's targets: a few numpy calls instead of a few per
    target).
    """
    e_n = len(origins)
    m_max, p_max = task.max_polylines, task.polyline_points
    feats = np.zeros((e_n, m_max, p_max, len(MAP_LAYOUT)), np.float32)
    valid = np.zeros((e_n, m_max, p_max), np.bool_)
    # The points in a box 1 m wider than the radius around each origin first (a rotation
    # keeps distances, to far less than 1 m): each point's frame and distance is then the
    # same computation as over the whole map, for a fraction of its points.
    r = task.map_radius
    box = (np.abs(lanes.xy[None, :, 0] - origins[:, 0, None]) <= r + 1.0) & (
        np.abs(lanes.xy[None, :, 1] - origins[:, 1, None]) <= r + 1.0
    )
    target, near = np.nonzero(box)  # by origin, then by point: each origin's points in order
    local = to_agent_frame(lanes.xy[near], origins[target].T)
    dist = np.hypot(local[:, 0], local[:, 1])
    keep = dist <= r
    if not keep.any():
        return feats, valid
    target, idx, local, dist = target[keep], near[keep], local[keep], dist[keep]
    # A run breaks where the origin or the lane changes or a dropped point lies between two
    # kept ones.
    breaks = np.ones(len(idx), np.bool_)
    breaks[1:] = (np.diff(idx) != 1) | (np.diff(lanes.lane[idx]) != 0) | (np.diff(target) != 0)
    run = np.cumsum(breaks) - 1
    run_start = np.flatnonzero(breaks)
    pos_in_run = np.arange(len(idx)) - run_start[run]
    # A polyline starts with each run and every `p_max` points into it: its index counts
    # the starts (the points are in order, so this is the rank of (origin, run, chunk)).
    pos = pos_in_run % p_max
    starts = pos == 0
    poly = np.cumsum(starts) - 1
    n_poly = int(poly[-1]) + 1
    poly_target = target[starts]
    poly_dist = np.full(n_poly, np.inf)
    np.minimum.at(poly_dist, poly, dist)
    # Nearest first within each origin, ties in polyline order (a stable sort of each).
    order = np.lexsort((poly_dist, poly_target))
    first = np.searchsorted(poly_target[order], np.arange(e_n))
    rank = np.arange(n_poly) - first[poly_target[order]]
    slot = np.full(n_poly, -1, np.int64)
    slot[order] = np.where(rank < m_max, rank, -1)
    point_slot = slot[poly]
    kept = point_slot >= 0
    heading = origins[target, 2]
    c, s = np.cos(heading), np.sin(heading)
    d = lanes.direction[idx]
    values = {
        "x": local[:, 0],
        "y": local[:, 1],
        "dir_x": c * d[:, 0] + s * d[:, 1],
        "dir_y": -s * d[:, 0] + c * d[:, 1],
        "lane_width": lanes.width[idx],
        "internal": lanes.internal[idx].astype(np.float64),
    }
    rows = MAP_LAYOUT.stack(values)
    at = target[kept], point_slot[kept], pos[kept]
    feats[at] = rows[kept]
    valid[at] = True
    return feats, valid
