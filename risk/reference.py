"""A literal, one-point-at-a-time transcription of `shared/spec/risk.md` in plain Python.

Slow on purpose: it is the oracle the vectorised library is tested against and the baseline
`tools/bench_risk.py` compares with. Each line follows the spec's formula as written.
"""

from __future__ import annotations

import math

from risk.params import DEFAULT_RISK_PARAMS, RiskParams

Box = tuple[float, float, float, float, float]
"""(centre x, centre y, heading, length, width) in m, m, rad, m, m."""

State = tuple[float, float, float, float, float, float, float, float]
"""(x, y, heading, speed, yaw_rate, length, width, mass), the fields of `VehicleStates`."""


def drf_point(
    x: float, y: float, v: float, w: float, params: RiskParams = DEFAULT_RISK_PARAMS
) -> float:
    """DRF at target-frame point (x, y) (m) of a target with speed v (m/s), yaw rate w (rad/s)."""
    k = w / max(v, params.v_floor_curvature)
    s_max = params.D * max(v, params.v_floor_s_max) ** params.E
    if abs(k) < params.straight_curvature:
        s, t = x, y
    else:
        s = math.atan2(k * x, 1 - k * y) / k
        t = (1 - math.hypot(k * x, 1 - k * y)) / k
        s_max = min(s_max, math.pi / abs(k))
    if s < 0 or s >= s_max:
        return 0.0
    if s_max <= params.s_min:
        a = params.A  # the limit of the spec's a(s) as s_max approaches s_min from above
    else:
        a = params.A * (s_max - max(s, params.s_min)) ** 2 / (s_max - params.s_min) ** 2
    sigma = params.B * max(s, params.s_min) + params.C
    return a * math.exp(-(t**2) / (2 * sigma**2))


def boxes_overlap_pair(a: Box, b: Box) -> bool:
    """Separating-axis test of two oriented rectangles; touching counts as overlap."""
    axes = []
    corners = []
    for cx, cy, heading, length, width in (a, b):
        c, s = math.cos(heading), math.sin(heading)
        axes += [(c, s), (-s, c)]
        corners.append(
            [
                (
                    cx + i * length / 2 * c - j * width / 2 * s,
                    cy + i * length / 2 * s + j * width / 2 * c,
                )
                for i in (-1, 1)
                for j in (-1, 1)
            ]
        )
    for nx, ny in axes:
        pa = [px * nx + py * ny for px, py in corners[0]]
        pb = [px * nx + py * ny for px, py in corners[1]]
        if max(pa) < min(pb) or max(pb) < min(pa):
            return False
    return True


def sample_points(state: State) -> list[tuple[float, float]]:
    """World coordinates of a footprint's centre, 4 corners and 4 edge midpoints."""
    x, y, heading, _, _, length, width, _ = state
    c, s = math.cos(heading), math.sin(heading)
    return [
        (x + i * length / 2 * c - j * width / 2 * s, y + i * length / 2 * s + j * width / 2 * c)
        for i in (-1, 0, 1)
        for j in (-1, 0, 1)
    ]


def pair_risk(
    target: State, obstacle: State, params: RiskParams = DEFAULT_RISK_PARAMS
) -> tuple[float, float, float]:
    """(p_i, cost_i, R_i) of one obstacle against one target in one frame."""
    tx, ty, th, tv, tw, tl, twid, _ = target
    ox, oy, oh, ov, _, ol, owid, om = obstacle
    c, s = math.cos(th), math.sin(th)
    p = 0.0
    for px, py in sample_points(obstacle):
        # World to target frame: origin at the target's centre, x forward, y left.
        fx = c * (px - tx) + s * (py - ty)
        fy = -s * (px - tx) + c * (py - ty)
        p = max(p, drf_point(fx, fy, tv, tw, params))
    rel_vx = ov * math.cos(oh) - tv * math.cos(th)
    rel_vy = ov * math.sin(oh) - tv * math.sin(th)
    distance = math.hypot(ox - tx, oy - ty)
    if distance > 0:
        closing = max(0.0, -(rel_vx * (ox - tx) + rel_vy * (oy - ty)) / distance)
    else:
        closing = 0.0
    e_a = 0.5 * om * ov**2 / 1000
    e_r = 0.5 * om * closing**2 / 1000
    cost = params.w_b * params.E_b + params.w_a * e_a + params.w_r * e_r
    if boxes_overlap_pair((tx, ty, th, tl, twid), (ox, oy, oh, ol, owid)):
        return 1.0, cost, params.risk_cap
    return p, cost, min(params.risk_cap, p * cost)
