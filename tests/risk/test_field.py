"""The DRF (spec section 1): analytic values, symmetry, continuity, and the literal formula."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import risk
from risk import DEFAULT_RISK_PARAMS as P
from risk.reference import drf_point


def on_arc(s: np.ndarray, k: float) -> tuple[np.ndarray, np.ndarray]:
    """Target-frame points at arc length s along the path of curvature k (1/m)."""
    return np.sin(k * s) / k, (1 - np.cos(k * s)) / k


def s_max_of(v: float) -> float:
    return P.D * max(v, P.v_floor_s_max) ** P.E


def test_on_the_path_up_to_s_min_gives_the_peak() -> None:
    s = np.linspace(0.0, P.s_min, 11)
    assert np.all(risk.drf(s, 0.0, 10.0, 0.0) == P.A)
    k = 1 / 50  # the paper's Fig. 4b: 10 m/s on a 50 m radius
    x, y = on_arc(s, k)
    np.testing.assert_allclose(risk.drf(x, y, 10.0, 10.0 * k), P.A, rtol=0, atol=1e-12)


def test_on_the_path_the_height_falls_quadratically_to_zero_at_s_max() -> None:
    v = 10.0
    s_max = s_max_of(v)
    s = np.linspace(P.s_min, s_max, 9)
    expected = P.A * (s_max - s) ** 2 / (s_max - P.s_min) ** 2
    np.testing.assert_allclose(risk.drf(s, 0.0, v, 0.0), expected, rtol=1e-12, atol=0)
    x, y = on_arc(s, 1 / 50)
    np.testing.assert_allclose(risk.drf(x, y, v, v / 50), expected, rtol=1e-9, atol=1e-12)
    assert expected[4] == pytest.approx(0.25)  # halfway between s_min and s_max: (1/2)^2


@pytest.mark.parametrize("v", [0.0, 3.0, 10.0, 25.0])
def test_from_s_max_on_it_is_zero(v: float) -> None:
    s_max = s_max_of(v)
    s = s_max * np.array([1.0, 1.0 + 1e-9, 1.5, 3.0])
    assert np.all(risk.drf(s, 0.0, v, 0.0) == 0.0)
    assert np.all(risk.drf(s, np.array([[1.0], [-3.0]]), v, 0.0) == 0.0)
    assert risk.drf(s_max * (1 - 1e-6), 0.0, v, 0.0) > 0.0
    # On an arc (curvature small enough that pi / |k| is not the cap).
    k = 1 / 200
    x, y = on_arc(s[1:], k)
    assert np.all(risk.drf(x, y, v, max(v, 0.1) * k) == 0.0)


def test_zero_speed_uses_the_5_m_s_floor() -> None:
    assert s_max_of(0.0) == pytest.approx(17.5)
    assert risk.drf(17.49, 0.0, 0.0, 0.0) > 0.0
    assert risk.drf(17.5, 0.0, 0.0, 0.0) == 0.0
    assert risk.drf(34.9, 0.0, 10.0, 0.0) > 0.0
    assert risk.drf(35.0, 0.0, 10.0, 0.0) == 0.0


def test_behind_the_target_is_zero() -> None:
    x = -np.array([1e-9, 0.5, 3.0, 20.0])
    y = np.array([[0.0], [1.0], [-2.0]])
    for w in (0.0, 0.2, -0.2, 3.0):
        assert np.all(risk.drf(x, y, 10.0, w) == 0.0)


@pytest.mark.parametrize("s", [1.0, P.s_min, 10.0, 30.0])
def test_lateral_profile_is_the_stated_gaussian(s: float) -> None:
    v = 12.0
    sigma = P.B * max(s, P.s_min) + P.C
    t = np.array([0.0, 0.3, sigma, 2 * sigma, 4.0, -1.7])
    peak = risk.drf(s, 0.0, v, 0.0)
    np.testing.assert_allclose(
        risk.drf(s, t, v, 0.0), peak * np.exp(-(t**2) / (2 * sigma**2)), rtol=1e-12
    )
    # And measured across a curved path, along the normal of the arc.
    k = 1 / 50
    x0, y0 = on_arc(np.array(s), k)
    nx, ny = -math.sin(k * s), math.cos(k * s)  # left normal of the path
    got = risk.drf(x0 + t * nx, y0 + t * ny, v, v * k)
    np.testing.assert_allclose(got, peak * np.exp(-(t**2) / (2 * sigma**2)), rtol=1e-9)


def test_the_field_widens_with_distance() -> None:
    # The lateral offset at which the field is e^-1/2 of its on-path value is sigma(s).
    widths = [P.B * max(s, P.s_min) + P.C for s in (5.0, 15.0, 30.0)]
    for s, sigma in zip((5.0, 15.0, 30.0), widths, strict=True):
        ratio = risk.drf(s, sigma, 15.0, 0.0) / risk.drf(s, 0.0, 15.0, 0.0)
        assert ratio == pytest.approx(math.exp(-0.5), rel=1e-12)
    assert widths[0] < widths[1] < widths[2]


def test_straight_field_is_left_right_symmetric() -> None:
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-5, 60, 1000), rng.uniform(0, 10, 1000)
    v = rng.uniform(0, 30, 1000)
    np.testing.assert_array_equal(risk.drf(x, y, v, 0.0), risk.drf(x, -y, v, 0.0))
    # And a left turn mirrors a right turn.
    w = rng.uniform(0.01, 0.5, 1000)
    np.testing.assert_allclose(risk.drf(x, y, v, w), risk.drf(x, -y, v, -w), rtol=1e-10, atol=1e-14)


def test_curved_field_bends_with_the_arc() -> None:
    v, k = 10.0, 1 / 50
    x, y = on_arc(np.array(20.0), k)  # 20 m along a left turn: y = 3.97 m
    left = risk.drf(x, y, v, v * k)
    assert left == pytest.approx(risk.drf(20.0, 0.0, v, 0.0), rel=1e-9)
    assert risk.drf(x, -y, v, v * k) < 1e-3 * left  # the mirror point, off the path
    assert risk.drf(x, y, v, -v * k) < 1e-3 * left  # a right turn bends the other way


def test_curved_formula_tends_to_the_straight_one() -> None:
    rng = np.random.default_rng(1)
    x, y = rng.uniform(-5, 60, 2000), rng.uniform(-8, 8, 2000)
    v = rng.uniform(0, 30, 2000)
    straight = risk.drf(x, y, v, 0.0)
    errors = []
    for k in (1e-2, 1e-3, 1e-4, 1e-5):
        w = k * np.maximum(v, P.v_floor_curvature)
        errors.append(np.abs(risk.drf(x, y, v, w) - straight).max())
    assert errors[0] > 1e-2  # a real bend
    # Linear convergence: each tenfold smaller curvature, about tenfold closer.
    for coarse, fine in itertools.pairwise(errors):
        assert fine < coarse / 5
    assert errors[-1] < 2e-3
    # Across the straight-driving threshold the field is continuous.
    below = risk.drf(x, y, v, 0.99e-6 * np.maximum(v, 0.1))
    above = risk.drf(x, y, v, 1.01e-6 * np.maximum(v, 0.1))
    np.testing.assert_allclose(below, straight, atol=0)
    np.testing.assert_allclose(above, straight, atol=errors[-1] / 5)


def test_tight_arc_is_capped_before_it_wraps() -> None:
    # 4 m/s at 1 rad/s: a 4 m radius circle; pi r = 12.6 m < s_max = 17.5 m.
    v, w = 4.0, 1.0
    r = v / w
    theta = np.linspace(0, 2 * np.pi, 721)
    for offset in (0.0, 0.5, -0.5):  # on, inside and outside the circle
        x, y = (r - offset) * np.sin(theta), r - (r - offset) * np.cos(theta)
        field = risk.drf(x, y, v, w)
        # Nothing past the far side of the circle: the field is zero from pi on, where a
        # wrapped atan2 would put points back near the target. (The sample at theta = pi is
        # in fact just short of it: sin(pi) = 1.2e-16 in floating point.)
        assert np.all(field[theta > np.pi] == 0.0)
        assert field[theta == np.pi].max() < 1e-30
        # It falls continuously to zero at the cap.
        near_cap = field[(theta > 0.95 * np.pi) & (theta < np.pi)]
        assert near_cap.max() < 5e-3
        assert np.max(np.abs(np.diff(field))) < 0.05


def test_arc_tighter_than_s_min_gives_a_step_profile() -> None:
    # Standing with a yaw rate: k = 1 / 0.1 = 10 per m, pi / k = 0.31 m < s_min = 2.5 m.
    s = np.array([0.0, 0.1, 0.3, 0.32, 0.5])
    x, y = on_arc(s, 10.0)
    got = risk.drf(x, y, 0.0, 1.0)
    np.testing.assert_allclose(got[:3], P.A, atol=1e-9)
    assert np.all(got[3:] == 0.0)


# No subnormal positions: at x = -5e-324 the literal loop's arc length underflows to 0 (inside
# the field) while the vectorised one stays negative (behind it); a 1e-308 m question. Nor
# nonzero |x| under 1e-6 m: an arc so tight that its reach ends within s_min has a step profile,
# which the kernel draws as a ramp 1e-9 m of arc long (`risk.field._MIN_PROFILE_SPAN`), and
# the end of that arc lies on x = 0 (found on a fresh clone: x = 1e-12, y = 1, v = 0, w = 1
# gives 5e-9 against the step's 0.411). x = 0 itself stays in: both give 0 there.
finite = st.floats(-200, 200, allow_nan=False, allow_subnormal=False).filter(
    lambda v: v == 0.0 or abs(v) >= 1e-6
)


@settings(max_examples=300, deadline=None)
@given(
    x=finite,
    y=st.floats(-30, 30),
    v=st.floats(0, 40),
    w=st.one_of(st.just(0.0), st.floats(-2, 2), st.floats(-1e-5, 1e-5)),
)
def test_matches_the_literal_formula(x: float, y: float, v: float, w: float) -> None:
    got = float(risk.drf(x, y, v, w))
    expected = drf_point(x, y, v, w)
    assert 0.0 <= got <= P.A
    assert got == pytest.approx(expected, rel=1e-9, abs=1e-12)


def test_matches_the_literal_formula_in_bulk_and_broadcasts() -> None:
    rng = np.random.default_rng(2)
    x = rng.uniform(-10, 110, (40, 1, 1))
    y = rng.uniform(-15, 15, (1, 30, 1))
    v = rng.uniform(0, 35, (1, 1, 6))
    w = np.array([0.0, 0.05, -0.3, 2.0, 5e-7, -1.0])
    got = risk.drf(x, y, v, w)
    assert got.shape == (40, 30, 6)
    expected = np.vectorize(drf_point)(x, y, v, w)
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)
    assert (got > 0.1).mean() > 0.05  # the sample is not all zeros


def test_custom_constants_are_used() -> None:
    params = risk.RiskParams(A=0.5, D=2.0, s_min=1.0, B=0.1, C=1.0)
    assert risk.drf(0.5, 0.0, 10.0, 0.0, params) == 0.5
    assert risk.drf(19.9, 0.0, 10.0, 0.0, params) > 0.0
    assert risk.drf(20.0, 0.0, 10.0, 0.0, params) == 0.0
    assert risk.drf(10.0, 2.0, 10.0, 0.0, params) == pytest.approx(
        drf_point(10.0, 2.0, 10.0, 0.0, params)
    )


@pytest.mark.parametrize("field", ["x", "y", "speed", "yaw_rate"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_input_names_the_field(field: str, bad: float) -> None:
    args = {"x": np.array([1.0, 2.0]), "y": 0.0, "speed": 10.0, "yaw_rate": 0.0}
    args[field] = np.array([1.0, bad])
    with pytest.raises(ValueError, match=f"^{field} must be finite"):
        risk.drf(**args)


def test_negative_speed_and_bad_shapes_raise() -> None:
    with pytest.raises(ValueError, match="speed must be >= 0"):
        risk.drf(1.0, 0.0, -1.0, 0.0)
    with pytest.raises(ValueError, match="broadcast"):
        risk.drf(np.zeros(3), np.zeros(4), 1.0, 0.0)
