"""Comprehensive risk of a target against obstacles (spec section 3), per obstacle and frame.

For every obstacle i and frame: p_i, the largest DRF of the target over 9 sample points of
the obstacle's footprint (centre, 4 corners, 4 edge midpoints; 1 where the footprints
overlap); cost_i, the weighted impact energy (`risk.cost`); R_i = min(999, p_i cost_i) (999 on
overlap); and per frame the target's total R_0 = min(999, sum_i R_i). The predictor's input
channels made from them: `risk.channels`.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from typing import Any, TypeVar, cast

import numpy as np
from numpy.typing import ArrayLike

from risk._checks import (
    BoolArray,
    FloatArray,
    IntArray,
)
from risk.cost import energy_cost
from risk.field import (
    CurvedArcs,
    arc_parameters,
    curved_field,
    flush_tiny,
    profile_span_inverse,
    straight_field,
)
from risk.geometry import separating_axes_overlap
from risk.params import DEFAULT_RISK_PARAMS, RiskParams
from risk.states import VehicleStates

# Centre-distance pre-filter of the overlap test: boxes can only touch within the sum of their
# half-diagonals. The relative slack keeps exactly touching corners in despite rounding.
_NEAR_SLACK = 1e-9


@dataclass(frozen=True)
class PairwiseRisk:
    """Risk of a target against each obstacle, per frame.

    Attributes:
        p: collision probability p_i in [0, 1], `(..., N, T)`.
        cost: collision cost cost_i (dimensionless score; 99 for a standing obstacle with no
            closing motion), `(..., N, T)`.
        R: comprehensive risk R_i in [0, 999], `(..., N, T)`.
        R_0: the target's total risk in [0, 999], `(..., T)`.
        overlap: whether the footprints overlap (touching included), `(..., N, T)`.
    """

    p: FloatArray
    cost: FloatArray
    R: FloatArray
    R_0: FloatArray
    overlap: BoolArray


def unit_vector(angle: FloatArray, out: tuple[FloatArray, FloatArray]) -> None:
    """(cos, sin) of `angle` (rad), into `out`, from the half-angle tangent u = tan(angle / 2).

    cos = 2 / (1 + u^2) - 1 and sin = 2u / (1 + u^2) agree with np.cos and np.sin to within
    3e-16 and are exact at 0; numpy's tan is vectorised and its cos and sin are not, so this
    is several times faster on obstacle-frame arrays.
    """
    cos, u = out
    np.multiply(angle, 0.5, out=u)
    np.tan(u, out=u)
    np.square(u, out=cos)
    cos += 1.0
    np.divide(2.0, cos, out=cos)
    u *= cos
    cos -= 1.0


ArrayT = TypeVar("ArrayT", bound=np.ndarray[Any, Any])


def _compact(a: ArrayT) -> ArrayT:
    """`a` with its broadcast (zero-stride) axes cut to length 1: the same values, less work."""
    index = tuple(
        slice(0, 1) if stride == 0 and n > 1 else slice(None)
        for stride, n in zip(a.strides, a.shape, strict=True)
    )
    return cast(ArrayT, a[index])


def _to_blocks(a: ArrayT, shape: tuple[int, ...], n_batch: int) -> ArrayT:
    """`a` broadcast to `shape` = (..., N, T), as a `(B, N, T)` array.

    Axes along which `a` is constant keep length 1; a view wherever the broadcast allows.
    """
    c = _compact(np.broadcast_to(a, shape))
    if all(n == 1 for n in c.shape[:-2]):
        return cast(ArrayT, c.reshape(1, *c.shape[-2:]))
    full = np.broadcast_to(c, (*shape[:-2], *c.shape[-2:]))
    return cast(ArrayT, full.reshape(n_batch, *c.shape[-2:]))


def _part(a: ArrayT, index: tuple[slice, slice, slice]) -> ArrayT:
    """The block `index` of a `(B, N, T)` array, keeping its length-1 (constant) axes whole."""
    return cast(
        ArrayT, a[tuple(s if n > 1 else slice(None) for s, n in zip(index, a.shape, strict=True))]
    )


class _TargetFrames:
    """Per-frame quantities of the target as `(B, 1, T)` arrays (B = 1 if shared)."""

    def __init__(self, target: VehicleStates, shape: tuple[int, ...], p: RiskParams) -> None:
        shared = all(n == 1 for n in target.shape[:-1])
        lead, n_frames = shape[:-2], shape[-1]
        n_batch = 1 if shared else int(np.prod(lead, dtype=np.int64))

        def per_frame(a: FloatArray) -> FloatArray:
            if shared:
                blocks = np.broadcast_to(a.reshape(1, 1, a.shape[-1]), (1, 1, n_frames))
            else:
                with_axis = a.reshape(*a.shape[:-1], 1, a.shape[-1])
                full = np.broadcast_to(with_axis, (*lead, 1, n_frames))
                blocks = full.reshape(n_batch, 1, n_frames)
            return np.ascontiguousarray(blocks)

        self.x, self.y = per_frame(target.x), per_frame(target.y)
        self.heading = per_frame(target.heading)
        self.cos, self.sin = np.cos(self.heading), np.sin(self.heading)
        self.speed = per_frame(target.speed)
        self.k, self.s_max = arc_parameters(self.speed, per_frame(target.yaw_rate), p)
        self.inv_span = profile_span_inverse(self.s_max, p)
        self.straight = self.k == 0.0
        # The field is zero outside the sector 0 <= s < s_max: where x < 0, and beyond the
        # line through the arc's centre at the angle |k| s_max (for k = 0, beyond x = s_max).
        # A point (x, y) of the target frame is beyond it where x nx + y ny > off.
        sweep = np.abs(self.k) * self.s_max
        self.nx = np.cos(sweep)
        self.ny = np.sign(self.k) * np.sin(sweep)
        self.off = np.divide(
            np.sin(sweep), np.abs(self.k), out=self.s_max.copy(), where=~self.straight
        )
        # Curvature 1 where straight keeps the curved kernel's constants finite there.
        arcs = CurvedArcs.of(np.where(self.straight, 1.0, self.k), self.s_max, p)
        self.arc_rows = (self.s_max, self.inv_span, *arcs.rows())
        self.length, self.width = per_frame(target.length), per_frame(target.width)
        self.reach = 0.5 * np.sqrt(self.length**2 + self.width**2)


# Obstacle-frames per block, and candidate obstacle-frames per batch of sample points: big
# enough that numpy's per-call overhead (a microsecond or more) is small, small enough that
# the temporaries mostly stay in the cache (measured: smaller batches are slower, larger ones
# no faster). The sample points' workspace is 2.4 MB per thread.
_BLOCK = 32768
_POINTS_BLOCK = 8192


class _Workspace(threading.local):
    """Scratch arrays for 9 sample points of up to _POINTS_BLOCK obstacle-frames.

    One per thread, kept between calls: fresh arrays of this size would be page-faulted in
    on every call.
    """

    def __init__(self) -> None:
        n = 9 * _POINTS_BLOCK
        self.floats = np.empty((4, n))
        self.ahead = np.empty(n, dtype=np.bool_)

    def points(self, m: int) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, BoolArray]:
        """Four float and one bool view `(9, m)` of the scratch arrays."""
        n = 9 * m
        px, py, scratch, spare = (a[:n].reshape(9, m) for a in self.floats)
        return px, py, scratch, spare, self.ahead[:n].reshape(9, m)


_WORKSPACE = _Workspace()


def _largest_field_over_peak(
    footprint: FloatArray, arc: FloatArray, n_straight: int, params: RiskParams
) -> FloatArray:
    """Largest DRF / A over the 9 footprint sample points of m obstacle-frames, `(m,)`.

    Args:
        footprint: `(6, m)`: centre x, y in the target frame (m), unit vector (cos, sin) of
            the obstacle's heading in that frame, half length and half width (m); the rows
            of the curved obstacle-frames are overwritten.
        arc: `(9, m)`: the target's s_max (m) and 1 / (s_max - s_min) (1/m), then its
            `CurvedArcs.rows()`.
        n_straight: the first `n_straight` obstacle-frames have a straight-driving target
            (k = 0); the others a turning one.
        params: the constants.
    """
    m = footprint.shape[1]
    px, py, scratch, spare, ahead = _WORKSPACE.points(m)
    curved = slice(n_straight, None)
    # Mirror the curved ones (y and the heading's sine), as `curved_field` takes them.
    footprint[1, curved] *= arc[2, curved]
    footprint[3, curved] *= arc[2, curved]
    x, y, c, s, hl, hw = footprint
    half_length = (hl * c, hl * s)
    half_width = (np.negative(hw * s), hw * c)
    for pts, mid, lo, wi in zip((px, py), (x, y), half_length, half_width, strict=True):
        # + 0.0 turns -0.0 into +0.0, so that x = -0.0 counts as s = 0, as in the formula.
        np.add(mid, 0.0, out=pts[0])
        np.add(mid, lo, out=pts[1])
        np.subtract(mid, lo, out=pts[2])
        np.add(mid, wi, out=pts[3])
        np.subtract(mid, wi, out=pts[4])
        np.add(pts[1], wi, out=pts[5])
        np.subtract(pts[1], wi, out=pts[6])
        np.add(pts[2], wi, out=pts[7])
        np.subtract(pts[2], wi, out=pts[8])
    straight = slice(None, n_straight)
    if n_straight:
        straight_field(
            px[:, straight],
            py[:, straight],
            arc[0, straight],
            arc[1, straight],
            params,
            scratch[:, straight],
            ahead[:, straight],
        )
    if n_straight < m:
        curved_field(
            px[:, curved],
            py[:, curved],
            CurvedArcs(*arc[2:, curved]),
            params,
            scratch[:, curved],
            spare[:, curved],
        )
    result: FloatArray = scratch.max(axis=0)
    return result


def _risk_block(
    tg: _TargetFrames,
    index: tuple[slice, slice, slice],
    obstacles: tuple[FloatArray, ...],
    mask: BoolArray | None,
    params: RiskParams,
    out: tuple[FloatArray, FloatArray, FloatArray, BoolArray],
) -> None:
    """p, cost, R and overlap of one block of obstacle-frames, written into `out`."""
    ox, oy, oh, ov, ol, ow, om = (_part(a, index) for a in obstacles)
    b, _, t = index
    per_frame = (b, slice(None), t)
    tx, ty, th = _part(tg.x, per_frame), _part(tg.y, per_frame), _part(tg.heading, per_frame)
    ct, st, tv = _part(tg.cos, per_frame), _part(tg.sin, per_frame), _part(tg.speed, per_frame)
    out_p, out_cost, out_risk, out_overlap = out
    shape = out_p.shape
    # The footprint in the target frame, one row each: centre (x, y), heading (c_rel, s_rel),
    # half length, half width.
    footprint = np.empty((6, *shape))
    x, y, c_rel, s_rel, half_length, half_width = footprint
    dx = ox - tx
    dy = oy - ty
    np.multiply(dx, ct, out=x)
    x += dy * st
    np.multiply(dy, ct, out=y)
    y -= dx * st
    unit_vector(oh - th, out=(c_rel, s_rel))
    np.multiply(ol, 0.5, out=half_length)
    np.multiply(ow, 0.5, out=half_width)
    rho = 0.5 * np.sqrt(ol * ol + ow * ow)
    # Only footprints reaching into the sector can have p > 0; every other p is exactly 0.
    reaches = x >= -rho
    beyond = x * _part(tg.nx, per_frame)
    beyond += y * _part(tg.ny, per_frame)
    beyond -= _part(tg.off, per_frame)
    reaches &= beyond <= rho
    dist2 = x * x
    dist2 += y * y
    # Footprints can only touch within the sum of their bounding radii.
    near = dist2 <= (float(_part(tg.reach, per_frame).max()) + rho) ** 2 * (1.0 + _NEAR_SLACK)
    if mask is not None:
        reaches &= mask
        near &= mask

    n_per_frame = tx.shape[0] * shape[2]
    per_frame_rows = np.stack([_part(a, per_frame).reshape(-1) for a in tg.arc_rows])
    flat_footprint = footprint.reshape(6, -1)

    def frame_of(idx: IntArray) -> IntArray:
        # Flat index into the block -> flat index into its (bb, 1, tb) per-frame arrays.
        frame: IntArray = idx % shape[2]
        if n_per_frame > shape[2]:
            frame += (idx // (shape[1] * shape[2])) * shape[2]
        return frame

    p = out_p if out_p.flags.c_contiguous else np.empty(shape)
    p.fill(0.0)
    flat_p = p.reshape(-1)
    straight = _part(tg.straight, per_frame)
    idx_straight = np.flatnonzero(reaches & straight)
    idx = np.concatenate([idx_straight, np.flatnonzero(reaches & ~straight)])
    for j in range(0, idx.size, _POINTS_BLOCK):
        sub = idx[j : j + _POINTS_BLOCK]
        flat_p[sub] = _largest_field_over_peak(
            np.take(flat_footprint, sub, axis=1),
            np.take(per_frame_rows, frame_of(sub), axis=1),
            min(max(idx_straight.size - j, 0), sub.size),
            params,
        )
    flush_tiny(p)
    if params.A != 1.0:
        p *= params.A

    overlap = out_overlap if out_overlap.flags.c_contiguous else np.empty(shape, np.bool_)
    overlap.fill(False)
    touches = False
    idx = np.flatnonzero(near)
    if idx.size:
        frame = frame_of(idx)
        fx, fy, fc, fs, fl, fw = np.take(flat_footprint, idx, axis=1)
        touching = separating_axes_overlap(
            fx,
            fy,
            1.0,
            0.0,
            np.take(_part(tg.length, per_frame).reshape(-1), frame),
            np.take(_part(tg.width, per_frame).reshape(-1), frame),
            fc,
            fs,
            2.0 * fl,
            2.0 * fw,
        )
        touches = bool(touching.any())
        if touches:
            overlap.reshape(-1)[idx] = touching
            p[overlap] = 1.0

    # Closing speed c_i = max(0, -(v_obstacle - v_target) . u), u the unit vector from the
    # target's centre to the obstacle's; in the target frame v_target = (v, 0). The numerator
    # is 0 where the centres coincide, so the floor on dist2 makes c_i = 0 there.
    closing2 = ov * c_rel
    np.subtract(tv, closing2, out=closing2)
    closing2 *= x
    s_rel *= ov
    s_rel *= y
    closing2 -= s_rel
    np.maximum(closing2, 0.0, out=closing2)
    closing2 *= closing2
    np.maximum(dist2, np.finfo(np.float64).tiny, out=dist2)
    closing2 /= dist2
    cost = energy_cost(om, ov * ov, closing2, params, out=out_cost)
    if mask is not None:
        cost *= mask
    np.multiply(p, cost, out=out_risk)
    np.minimum(out_risk, params.risk_cap, out=out_risk)
    if touches:
        out_risk[overlap] = params.risk_cap
    if p is not out_p:
        out_p[...] = p
    if overlap is not out_overlap:
        out_overlap[...] = overlap


def pairwise_risk(
    target: VehicleStates,
    obstacles: VehicleStates,
    params: RiskParams = DEFAULT_RISK_PARAMS,
    valid: ArrayLike | None = None,
) -> PairwiseRisk:
    """p_i, cost_i and R_i of each obstacle, and R_0, per frame.

    Args:
        target: the target vehicle, shape `(..., T)` (e.g. `(T,)`, or `(B, T)` for B targets).
        obstacles: the other agents, shape `(..., N, T)`, broadcasting against the target's
            `(..., 1, T)`. Must not include the target itself (it would overlap itself).
        params: the constants.
        valid: optional boolean mask `(..., N, T)`: False marks an agent absent in that frame
            (its states are then ignored, but must still be valid numbers); it gets p = cost =
            R = 0 and no overlap.

    Returns:
        `PairwiseRisk` with `(..., N, T)` fields and R_0 `(..., T)`. With no obstacles
        (N = 0) everything is empty and R_0 is 0.

    Raises:
        ValueError: the target has no frame axis, the obstacles no obstacle axis, `valid` is
            not boolean, or the shapes do not broadcast.
    """
    if len(target.shape) < 1:
        raise ValueError("target must have a frame axis: shape (..., T)")
    if len(obstacles.shape) < 2:
        raise ValueError("obstacles must have an obstacle and a frame axis: shape (..., N, T)")
    t_shape = (*target.shape[:-1], 1, target.shape[-1])
    try:
        shape = np.broadcast_shapes(t_shape, obstacles.shape)
    except ValueError:
        raise ValueError(
            f"target {target.shape} (as {t_shape}) and obstacles {obstacles.shape} do not broadcast"
        ) from None
    n_obs, n_frames = shape[-2], shape[-1]
    n_batch = int(np.prod(shape[:-2], dtype=np.int64))
    flat = (n_batch, n_obs, n_frames)

    mask: BoolArray | None = None
    if valid is not None:
        given = np.asarray(valid)
        if given.dtype != np.bool_:
            raise ValueError(f"valid must be a boolean array, got dtype {given.dtype}")
        try:
            mask = _to_blocks(given, shape, n_batch)
        except ValueError:
            raise ValueError(f"valid {given.shape} does not broadcast to {shape}") from None

    p = np.zeros(flat)
    cost = np.zeros(flat)
    risk = np.zeros(flat)
    overlap = np.zeros(flat, dtype=np.bool_)
    if p.size:
        tg = _TargetFrames(target, shape, params)
        fields = (
            obstacles.x,
            obstacles.y,
            obstacles.heading,
            obstacles.speed,
            obstacles.length,
            obstacles.width,
            obstacles.mass,
        )
        obs = tuple(_to_blocks(a, shape, n_batch) for a in fields)
        # Blocks of (batch, obstacle, frame) ranges of about _BLOCK obstacle-frames.
        t_step = min(n_frames, _BLOCK)
        n_step = max(1, min(n_obs, _BLOCK // t_step))
        b_step = max(1, _BLOCK // (t_step * n_step))
        for b0 in range(0, n_batch, b_step):
            for n0 in range(0, n_obs, n_step):
                for t0 in range(0, n_frames, t_step):
                    index = (
                        slice(b0, b0 + b_step),
                        slice(n0, n0 + n_step),
                        slice(t0, t0 + t_step),
                    )
                    _risk_block(
                        tg,
                        index,
                        obs,
                        None if mask is None else _part(mask, index),
                        params,
                        (p[index], cost[index], risk[index], overlap[index]),
                    )
    total = np.minimum(risk.sum(axis=1), params.risk_cap)
    return PairwiseRisk(
        p=p.reshape(shape),
        cost=cost.reshape(shape),
        R=risk.reshape(shape),
        R_0=total.reshape((*shape[:-2], n_frames)),
        overlap=overlap.reshape(shape),
    )
