"""Footprint geometry: oriented-rectangle overlap (separating axes) and first contact (spec 4).

A box is (centre x, centre y, heading, length, width) in m, m, rad, m, m: a rectangle of
`length` along the heading and `width` across it, centred on (x, y).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from risk._checks import (
    MAX_COORDINATE,
    MAX_SIZE,
    MAX_SPEED,
    BoolArray,
    FloatArray,
    IntArray,
    at_most,
    finite_array,
    require,
)

_OUTLINE = np.array([[0.5, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.5, -0.5], [0.5, 0.5]])
"""A footprint's corners in units of (length, width): front left, rear left, rear right,
front right, and front left again to close the outline."""


def footprint_outline(
    x: ArrayLike, y: ArrayLike, heading: ArrayLike, length: ArrayLike, width: ArrayLike
) -> FloatArray:
    """Closed outlines `(..., 5, 2)` (m) of boxes given as broadcastable `(...)` arrays.

    The four corners of each rectangle and the first again, for drawing (no checks).
    """
    x, y, h, ln, wd = np.broadcast_arrays(
        *(np.asarray(a, np.float64) for a in (x, y, heading, length, width))
    )
    c, s = np.cos(h)[..., None], np.sin(h)[..., None]
    dx = _OUTLINE[:, 0] * ln[..., None]
    dy = _OUTLINE[:, 1] * wd[..., None]
    out: FloatArray = np.stack(
        [x[..., None] + c * dx - s * dy, y[..., None] + s * dx + c * dy], axis=-1
    )
    return out


def separating_axes_overlap(
    dx: FloatArray | float,
    dy: FloatArray | float,
    cos_a: FloatArray | float,
    sin_a: FloatArray | float,
    length_a: FloatArray | float,
    width_a: FloatArray | float,
    cos_b: FloatArray | float,
    sin_b: FloatArray | float,
    length_b: FloatArray | float,
    width_b: FloatArray | float,
) -> BoolArray:
    """Whether rectangles a and b overlap, from their centre offset and unit heading vectors.

    (dx, dy) = centre of b - centre of a (m). Two rectangles are disjoint exactly when, on
    one of the four edge normals, the distance of the centres exceeds the sum of the two
    half-projections; touching (equality) counts as overlap. All arguments broadcast.
    """
    cos_ab = np.abs(cos_a * cos_b + sin_a * sin_b)  # |u_a . u_b| = |v_a . v_b|
    sin_ab = np.abs(cos_a * sin_b - sin_a * cos_b)  # |u_a . v_b| = |v_a . u_b|
    hla, hwa, hlb, hwb = 0.5 * length_a, 0.5 * width_a, 0.5 * length_b, 0.5 * width_b
    on_ua = np.abs(dx * cos_a + dy * sin_a) <= hla + hlb * cos_ab + hwb * sin_ab
    on_va = np.abs(dy * cos_a - dx * sin_a) <= hwa + hlb * sin_ab + hwb * cos_ab
    on_ub = np.abs(dx * cos_b + dy * sin_b) <= hlb + hla * cos_ab + hwa * sin_ab
    on_vb = np.abs(dy * cos_b - dx * sin_b) <= hwb + hla * sin_ab + hwa * cos_ab
    result: BoolArray = on_ua & on_va & on_ub & on_vb
    return result


def _checked_boxes(name: str, boxes: ArrayLike) -> FloatArray:
    array = finite_array(name, boxes)
    if array.ndim == 0 or array.shape[-1] != 5:
        raise ValueError(
            f"{name} must have shape (..., 5) = (x, y, heading, length, width), got {array.shape}"
        )
    require(f"{name} length", array[..., 3], array[..., 3] > 0.0, "> 0 m")
    require(f"{name} width", array[..., 4], array[..., 4] > 0.0, "> 0 m")
    at_most(f"{name} x, y", array[..., :2], MAX_COORDINATE, "m")
    at_most(f"{name} length, width", array[..., 3:], MAX_SIZE, "m")
    return array


def boxes_overlap(a: ArrayLike, b: ArrayLike) -> BoolArray:
    """Whether oriented rectangles overlap (separating-axis test); touching counts.

    Args:
        a: boxes `(..., 5)`: centre x (m), centre y (m), heading (rad), length (m), width (m).
        b: boxes `(..., 5)`, broadcasting against `a` (e.g. pairs, frames).

    Returns:
        Boolean array of the broadcast leading shape.

    Raises:
        ValueError: an entry is NaN or infinite, a size is not > 0, the last axis is not 5,
            or the leading shapes do not broadcast.
    """
    aa, bb = _checked_boxes("a", a), _checked_boxes("b", b)
    try:
        np.broadcast_shapes(aa.shape, bb.shape)
    except ValueError:
        raise ValueError(f"a {aa.shape} and b {bb.shape} do not broadcast") from None
    ha, hb = aa[..., 2], bb[..., 2]
    return separating_axes_overlap(
        bb[..., 0] - aa[..., 0],
        bb[..., 1] - aa[..., 1],
        np.cos(ha),
        np.sin(ha),
        aa[..., 3],
        aa[..., 4],
        np.cos(hb),
        np.sin(hb),
        bb[..., 3],
        bb[..., 4],
    )


@dataclass(frozen=True)
class FirstContact:
    """The first frame at which two footprints touch, per trajectory pair.

    Attributes:
        frame: index of the first overlapping frame, `(...)` int64; -1 where they never touch.
        relative_speed: |v_a - v_b| (m/s) at that frame, `(...)`; NaN where they never touch.
    """

    frame: IntArray
    relative_speed: FloatArray

    @property
    def collides(self) -> BoolArray:
        """Whether the pair touches at all, `(...)`."""
        result: BoolArray = self.frame >= 0
        return result


def first_contact(
    boxes_a: ArrayLike, boxes_b: ArrayLike, velocity_a: ArrayLike, velocity_b: ArrayLike
) -> FirstContact:
    """First contact frame of two footprint trajectories and their relative speed there.

    Args:
        boxes_a: trajectory of footprints `(..., T, 5)` (x, y, heading, length, width).
        boxes_b: `(..., T, 5)`, broadcasting against `boxes_a` (e.g. K predicted modes
            against one ground-truth trajectory).
        velocity_a: world-frame velocity of a `(..., T, 2)` (m/s), e.g. `VehicleStates.velocity`.
        velocity_b: `(..., T, 2)` (m/s).

    Returns:
        `FirstContact` with leading shape `(...)`. The relative speed is the magnitude of the
        relative velocity vector (the paper's "relative collision velocity").

    Raises:
        ValueError: NaN or infinite input, a size not > 0, a value beyond the `MAX_` limits
            of `risk._checks`, wrong last axes, no frame axis, or shapes that do not broadcast.
    """
    overlap = boxes_overlap(boxes_a, boxes_b)
    if overlap.ndim == 0:
        raise ValueError("boxes need a frame axis: shape (..., T, 5)")
    va, vb = finite_array("velocity_a", velocity_a), finite_array("velocity_b", velocity_b)
    for name, v in (("velocity_a", va), ("velocity_b", vb)):
        if v.ndim == 0 or v.shape[-1] != 2:
            raise ValueError(f"{name} must have shape (..., T, 2), got {v.shape}")
        at_most(name, v, MAX_SPEED, "m/s")
    try:
        shape = np.broadcast_shapes(overlap.shape, va.shape[:-1], vb.shape[:-1])
    except ValueError:
        raise ValueError(
            f"boxes {overlap.shape}, velocity_a {va.shape} and velocity_b {vb.shape} "
            "do not broadcast"
        ) from None
    overlap = np.broadcast_to(overlap, shape)
    collides = overlap.any(axis=-1)
    frame = np.where(collides, np.argmax(overlap, axis=-1), -1).astype(np.int64)
    rel = np.linalg.norm(np.broadcast_to(va - vb, (*shape, 2)), axis=-1)
    at_frame = np.take_along_axis(rel, np.maximum(frame, 0)[..., None], axis=-1)[..., 0]
    return FirstContact(frame=frame, relative_speed=np.where(collides, at_frame, np.nan))
