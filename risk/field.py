"""Collision probability: the driver's risk field (DRF), spec section 1 / paper Section IV-A.

The target keeps its speed v and yaw rate w, so it drives an arc of signed curvature
k = w / max(v, 0.1) (1/m, positive = turning left). A point (x, y) of the target frame (origin
at the target's centre, x forward, y left; metres) maps to arc coordinates (s, t): s the arc
length along the path, t the lateral offset. The field is a Gaussian ridge along the arc:

    DRF(s, t) = a(s) * exp(-t^2 / (2 sigma(s)^2)),   zero behind (s < 0) and beyond s_max.

The private kernels below are the single implementation; `drf` and `risk.pairwise_risk` both
call them.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from risk._checks import BoolArray, FloatArray, broadcast, finite_array, require
from risk.params import DEFAULT_RISK_PARAMS, RiskParams

_SQRT2 = math.sqrt(2.0)
# a(s) divides by s_max - s_min; an arc so tight that its capped reach is within s_min has a
# step profile (a = A on [0, s_max)), which this floor on the denominator reproduces.
_MIN_PROFILE_SPAN = 1e-9
_EXP_CLAMP = 700.0
# From numpy's own kernel (which may round differently from libm), so that the shifted tail
# is exactly 0.
_EXP_FLOOR = float(np.exp(np.full(64, -_EXP_CLAMP))[0])


def arc_parameters(
    speed: FloatArray, yaw_rate: FloatArray, params: RiskParams
) -> tuple[FloatArray, FloatArray]:
    """Signed curvature and reach of the DRF of a target with this speed and yaw rate.

    Args:
        speed: target speed v (m/s), any shape.
        yaw_rate: target yaw rate w (rad/s), broadcastable with `speed`.
        params: the constants.

    Returns:
        `(k, s_max)`, both of the broadcast shape. `k` (1/m) is w / max(v, v_floor_curvature)
        and exactly 0 where |k| < straight_curvature (driving straight). `s_max` (m) is
        D * max(v, v_floor_s_max)^E, capped at pi/|k| on an arc: the field is zero from s_max
        on, so it vanishes before the arc's far side, where atan2 would wrap.
    """
    k = yaw_rate / np.maximum(speed, params.v_floor_curvature)
    k = np.where(np.abs(k) < params.straight_curvature, 0.0, k)
    s_max = params.D * np.maximum(speed, params.v_floor_s_max) ** params.E
    with np.errstate(divide="ignore"):
        s_max = np.minimum(s_max, np.pi / np.abs(k))
    return k, s_max


def profile_span_inverse(s_max: FloatArray, params: RiskParams) -> FloatArray:
    """1 / (s_max - s_min) (1/m), the scale of the height profile a(s)."""
    return 1.0 / np.maximum(s_max - params.s_min, _MIN_PROFILE_SPAN)


def field_over_peak(
    s: FloatArray,
    t: FloatArray,
    s_max: FloatArray,
    inv_span: FloatArray,
    params: RiskParams,
    out: FloatArray,
    ahead: BoolArray,
) -> FloatArray:
    """DRF / A at arc coordinates (s, t) (m), written into `out` and returned.

    A kernel run on every footprint sample point, so it works in place: `s` and `t` are
    overwritten; `out` (float) and `ahead` (bool) are scratch arrays of their shape. `s_max`
    and `inv_span` (from `profile_span_inverse`) broadcast against `s`. The result may be
    negative by at most 1e-320 (exp's rounding at the clamp below); callers clip at 0 after
    taking maxima, where it is cheaper.
    """
    # a(s) / A = ((s_max - max(s, s_min)) / (s_max - s_min))^2 on [0, s_max): clipping
    # (s_max - s) / (s_max - s_min) to [0, 1] gives exactly the base, including the flat top.
    q = out
    np.subtract(s_max, s, out=q)
    q *= inv_span
    np.minimum(q, 1.0, out=q)
    np.maximum(q, 0.0, out=q)
    np.greater_equal(s, 0.0, out=ahead)
    q *= ahead
    q *= q
    # exp(-t^2 / (2 sigma^2)) with sqrt(2) sigma = sqrt(2) (B max(s, s_min) + C).
    np.maximum(s, params.s_min, out=s)
    s *= _SQRT2 * params.B
    s += _SQRT2 * params.C
    np.divide(t, s, out=t)
    np.square(t, out=t)
    # numpy's exp leaves its vectorised path, 20 to 100 times slower, for arguments below
    # about -708; the Gaussian is clamped at exp(-700) ~ 1e-304 and shifted down by that, so
    # the tails are exactly 0 there and every other value moves by less than 1e-303.
    np.minimum(t, _EXP_CLAMP, out=t)
    np.negative(t, out=t)
    np.exp(t, out=t)
    t -= _EXP_FLOOR
    q *= t
    return q


def arc_coordinates(
    x: FloatArray, y: FloatArray, k: FloatArray, inv_k: FloatArray, scratch: FloatArray
) -> None:
    """Replace target-frame points (x, y) by their arc coordinates (s, t) (m), in place.

    s = atan2(k x, 1 - k y) / k and t = (1 - hypot(k x, 1 - k y)) / k, for curvature k != 0
    (1/m); `k` and `inv_k = 1/k` broadcast against `x`; `scratch` is a float array of its
    shape. On return `x` holds s and `y` holds t.
    """
    kx = scratch
    np.multiply(k, x, out=kx)
    u = y
    u *= k
    np.subtract(1.0, u, out=u)
    np.arctan2(kx, u, out=x)
    x *= inv_k
    # hypot via sqrt: numpy's hypot is an order of magnitude slower, and nothing here is
    # large enough to overflow a square.
    kx *= kx
    u *= u
    kx += u
    np.sqrt(kx, out=kx)
    np.subtract(1.0, kx, out=y)
    y *= inv_k


def drf(
    x: ArrayLike,
    y: ArrayLike,
    speed: ArrayLike,
    yaw_rate: ArrayLike,
    params: RiskParams = DEFAULT_RISK_PARAMS,
) -> FloatArray:
    """The DRF (collision probability, in [0, A]) at points of the target frame.

    Args:
        x: longitudinal position of the points in the target frame (m, forward).
        y: lateral position of the points in the target frame (m, left).
        speed: target speed v (m/s), >= 0; 0 is valid (s_max uses max(v, 5 m/s)).
        yaw_rate: target yaw rate w (rad/s), positive = turning left.
        params: the constants.

    All four broadcast against each other, e.g. points `(H, W)` against one target's scalars,
    or `(targets, obstacles, frames)` against per-target `(targets, 1, frames)` motion.

    Returns:
        The DRF, float64 of the broadcast shape.

    Raises:
        ValueError: an input is NaN or infinite, speed is negative, or shapes do not broadcast.
    """
    names = ("x", "y", "speed", "yaw_rate")
    arrays = [finite_array(n, v) for n, v in zip(names, (x, y, speed, yaw_rate), strict=True)]
    xb, yb, vb, wb = broadcast(names, *arrays)
    require("speed", vb, vb >= 0.0, ">= 0 m/s")
    shape = xb.shape
    k, s_max = arc_parameters(vb.ravel(), wb.ravel(), params)
    inv_span = profile_span_inverse(s_max, params)
    xf, yf = xb.ravel(), yb.ravel()
    out = np.empty(xf.shape, dtype=np.float64)
    # Fancy indexing copies, so the kernels may overwrite what they are given.
    for idx, curved in ((np.flatnonzero(k == 0.0), False), (np.flatnonzero(k != 0.0), True)):
        s, t = xf[idx], yf[idx]
        scratch = np.empty_like(s)
        if curved:
            kc = k[idx]
            arc_coordinates(s, t, kc, 1.0 / kc, scratch)
        field_over_peak(
            s, t, s_max[idx], inv_span[idx], params, scratch, np.empty(s.shape, np.bool_)
        )
        out[idx] = scratch
    np.maximum(out, 0.0, out=out)
    out *= params.A
    return out.reshape(shape)
