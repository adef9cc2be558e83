"""Collision probability: the driver's risk field (DRF), spec section 1 / paper Section IV-A.

The target keeps its speed v and yaw rate w, so it drives an arc of signed curvature
k = w / max(v, 0.1) (1/m, positive = turning left). A point (x, y) of the target frame (origin
at the target's centre, x forward, y left; metres) maps to arc coordinates (s, t): s the arc
length along the path, t the lateral offset. The field is a Gaussian ridge along the arc:

    DRF(s, t) = a(s) * exp(-t^2 / (2 sigma(s)^2)),   zero behind (s < 0) and beyond s_max.

The two kernels below (straight and curved target) are the single implementation: `drf` and
`risk.pairwise_risk` both call them. They run on every footprint sample point, so they work
in place on caller-provided arrays, and the curved one works in angle units (see
`CurvedArcs`), which is the spec's formula rearranged, not changed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from risk._checks import (
    MAX_COORDINATE,
    MAX_SPEED,
    BoolArray,
    FloatArray,
    at_most,
    broadcast,
    finite_array,
    require,
)
from risk.params import DEFAULT_RISK_PARAMS, RiskParams

_SQRT2 = math.sqrt(2.0)
# a(s) divides by s_max - s_min; an arc so tight that its capped reach is within s_min has a
# step profile (a = A on [0, s_max)), which this floor on the denominator reproduces.
_MIN_PROFILE_SPAN = 1e-9
# numpy's exp leaves its vectorised path, 20 to 100 times slower, for arguments below about
# -708, so the Gaussian's exponent is clamped at -700. Field values at or below exp(-700)
# ~ 1e-304 (the clamped tails included) are returned as exactly 0: see `flush_tiny`.
_EXP_CLAMP = 700.0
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


def flush_tiny(field: FloatArray) -> FloatArray:
    """Set field values at or below exp(-700) (~1e-304, the clamped tails) to 0, in place."""
    field *= field > _EXP_FLOOR
    return field


def negate_in_place(a: FloatArray) -> None:
    """`a *= -1`, safe on every view.

    Not `np.negative(a, out=a)`: numpy 2.4.6 negates the wrong elements in place when the
    inner stride is 8 float64 (or 4 float32) elements, e.g. a column `(9, 1)` of a `(9, 8)`
    array, as the field kernels get for one straight (or one curved) obstacle-frame among 8
    (`tests/risk/test_field.py::test_kernels_on_every_view`).
    """
    np.multiply(a, -1.0, out=a)


def _gaussian_in_place(u: FloatArray) -> FloatArray:
    """exp(-u^2), the exponent clamped at `-_EXP_CLAMP`, written into `u`; returns `u`."""
    np.square(u, out=u)
    np.minimum(u, _EXP_CLAMP, out=u)
    negate_in_place(u)
    np.exp(u, out=u)
    return u


def straight_field(
    x: FloatArray,
    y: FloatArray,
    s_max: FloatArray,
    inv_span: FloatArray,
    params: RiskParams,
    out: FloatArray,
    ahead: BoolArray,
) -> FloatArray:
    """DRF / A of a straight-driving target (k = 0: s = x, t = y), written into `out`.

    Args:
        x: target-frame x (m) of the points; overwritten.
        y: target-frame y (m); overwritten.
        s_max: the target's reach (m), broadcasting against `x`.
        inv_span: 1 / (s_max - s_min) (1/m) from `profile_span_inverse`, broadcasting.
        params: the constants.
        out: float array of the points' shape, for the result.
        ahead: bool scratch array of the points' shape.

    Returns:
        `out`; before `flush_tiny`, clamped tails hold tiny positive values.
    """
    # a(s) / A = ((s_max - max(s, s_min)) / (s_max - s_min))^2 on [0, s_max): clipping
    # (s_max - s) / (s_max - s_min) to [0, 1] gives exactly this base, flat top included.
    q = out
    np.subtract(s_max, x, out=q)
    q *= inv_span
    np.clip(q, 0.0, 1.0, out=q)
    np.greater_equal(x, 0.0, out=ahead)
    q *= ahead
    q *= q
    # exp(-t^2 / (2 sigma^2)) with sqrt(2) sigma = sqrt(2) (B max(s, s_min) + C).
    np.maximum(x, params.s_min, out=x)
    x *= _SQRT2 * params.B
    x += _SQRT2 * params.C
    y /= x
    q *= _gaussian_in_place(y)
    return q


@dataclass(frozen=True)
class CurvedArcs:
    """Per-target constants of the curved kernel, for curvature k != 0, each broadcastable.

    The kernel mirrors the points by sign(k), y' = sign(k) y, so that every arc turns left
    with kappa = |k|, and measures the swept angle theta' = kappa s in [0, 2 pi), so that the
    points behind the target (which the spec's atan2 puts at s < 0) land beyond pi >= kappa
    s_max, where a(s) is 0 already. With phi = theta' - pi = atan2(-kappa x, kappa y' - 1):

        (s_max - s) / (s_max - s_min) = (phi_max - phi) * c1
        sqrt(2) sigma(s) kappa        = sqrt(2) B max(phi, phi_min) + a0
        t / (sqrt(2) sigma(s))        = (1 - hypot(kappa x, 1 - kappa y')) / (sqrt(2) sigma kappa)

    Attributes:
        sign: sign(k), for mirroring y.
        neg_kappa: -|k| (1/m).
        kappa: |k| (1/m).
        phi_max: |k| s_max - pi.
        c1: 1 / (|k| (s_max - s_min)).
        phi_min: |k| s_min - pi.
        a0: sqrt(2) (B pi + C |k|).
    """

    sign: FloatArray
    neg_kappa: FloatArray
    kappa: FloatArray
    phi_max: FloatArray
    c1: FloatArray
    phi_min: FloatArray
    a0: FloatArray

    @classmethod
    def of(cls, k: FloatArray, s_max: FloatArray, params: RiskParams) -> CurvedArcs:
        """The constants for curvature `k` (1/m, nonzero) and capped reach `s_max` (m)."""
        kappa = np.abs(k)
        return cls(
            sign=np.sign(k),
            neg_kappa=-kappa,
            kappa=kappa,
            phi_max=kappa * s_max - np.pi,
            c1=profile_span_inverse(s_max, params) / kappa,
            phi_min=kappa * params.s_min - np.pi,
            a0=_SQRT2 * (params.B * np.pi + params.C * kappa),
        )

    def rows(self) -> tuple[FloatArray, ...]:
        """The constants in attribute order."""
        return (
            self.sign,
            self.neg_kappa,
            self.kappa,
            self.phi_max,
            self.c1,
            self.phi_min,
            self.a0,
        )


def curved_field(
    x: FloatArray,
    y_mirrored: FloatArray,
    arcs: CurvedArcs,
    params: RiskParams,
    out: FloatArray,
    scratch: FloatArray,
) -> FloatArray:
    """DRF / A of a target on an arc (k != 0), written into `out`.

    Args:
        x: target-frame x (m) of the points; overwritten.
        y_mirrored: target-frame y times sign(k) (m); overwritten.
        arcs: the target's `CurvedArcs`, broadcasting against `x`.
        params: the constants.
        out: float array of the points' shape, for the result.
        scratch: float scratch array of the points' shape.

    Returns:
        `out`; before `flush_tiny`, clamped tails hold tiny positive values.
    """
    kx = scratch
    np.multiply(x, arcs.neg_kappa, out=kx)  # -kappa x
    u = y_mirrored
    u *= arcs.kappa
    u -= 1.0  # -(1 - kappa y')
    phi = x
    np.arctan2(kx, u, out=phi)  # theta' - pi, in (-pi, pi]
    # hypot via sqrt: numpy's hypot is an order of magnitude slower. A square overflows only
    # for absurd curvatures (yaw rates up to 1e300 rad/s in tests/risk/test_extremes.py);
    # numpy warns, and the result stays finite and in range, which that test checks.
    h = kx
    h *= h
    u *= u
    h += u
    np.sqrt(h, out=h)
    q = out
    np.subtract(arcs.phi_max, phi, out=q)
    q *= arcs.c1
    np.clip(q, 0.0, 1.0, out=q)
    q *= q
    sigma_kappa = phi
    np.maximum(phi, arcs.phi_min, out=sigma_kappa)
    sigma_kappa *= _SQRT2 * params.B
    sigma_kappa += arcs.a0
    w = h
    np.subtract(1.0, h, out=w)
    w /= sigma_kappa
    q *= _gaussian_in_place(w)
    return q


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
        The DRF, float64 of the broadcast shape. Values below 1e-304 are returned as 0.

    Raises:
        ValueError: an input is NaN or infinite, speed is negative, |x|, |y| or the speed is
            beyond `risk._checks.MAX_COORDINATE` or `MAX_SPEED`, or shapes do not broadcast.
    """
    names = ("x", "y", "speed", "yaw_rate")
    arrays = [finite_array(n, v) for n, v in zip(names, (x, y, speed, yaw_rate), strict=True)]
    xb, yb, vb, wb = broadcast(names, *arrays)
    require("speed", vb, vb >= 0.0, ">= 0 m/s")
    at_most("x", xb, MAX_COORDINATE, "m")
    at_most("y", yb, MAX_COORDINATE, "m")
    at_most("speed", vb, MAX_SPEED, "m/s")
    shape = xb.shape
    k, s_max = arc_parameters(vb.ravel(), wb.ravel(), params)
    # + 0.0 turns -0.0 into +0.0, so that x = -0.0 counts as s = 0, as in the formula.
    xf, yf = xb.ravel() + 0.0, yb.ravel()
    out = np.empty(xf.shape, dtype=np.float64)
    # Fancy indexing copies, so the kernels may overwrite what they are given.
    idx = np.flatnonzero(k == 0.0)
    px = xf[idx]
    out[idx] = straight_field(
        px,
        yf[idx],
        s_max[idx],
        profile_span_inverse(s_max[idx], params),
        params,
        np.empty_like(px),
        np.empty(px.shape, dtype=np.bool_),
    )
    idx = np.flatnonzero(k != 0.0)
    arcs = CurvedArcs.of(k[idx], s_max[idx], params)
    px = xf[idx]
    py = yf[idx] * arcs.sign
    out[idx] = curved_field(px, py, arcs, params, np.empty_like(px), np.empty_like(px))
    flush_tiny(out)
    out *= params.A
    return out.reshape(shape)
