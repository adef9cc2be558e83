"""Random and extreme states (zero and huge speeds and sizes, far points, empty sets, NaN):
the risk functions give finite values in their documented ranges, or a ValueError naming the
field; never a silent NaN. (NaN in each field is rejected in test_pairwise and test_field.)"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from risk import (
    DEFAULT_RISK_PARAMS,
    VehicleStates,
    collision_cost,
    drf,
    first_contact,
    pairwise_risk,
    risk_features,
)
from risk._checks import MAX_COORDINATE, MAX_MASS, MAX_SIZE, MAX_SPEED

CAP = DEFAULT_RISK_PARAMS.risk_cap
SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def extreme(low: float, high: float, specials: tuple[float, ...] = ()) -> st.SearchStrategy[float]:
    """Floats in [low, high], with the bounds, zero-ish and `specials` drawn often."""
    edges = [v for v in (low, high, 0.0, 5e-324, 1e-300, -1e-300, *specials) if low <= v <= high]
    return st.one_of(
        st.sampled_from(edges), st.floats(low, high, allow_nan=False, allow_infinity=False)
    )


COORD = extreme(-MAX_COORDINATE, MAX_COORDINATE, (1e6, -1e6, 3.0))
SPEED = extreme(0.0, MAX_SPEED, (5.0, 30.0))
ANGLE = extreme(-1e6, 1e6, (np.pi, -np.pi, np.pi / 2))
YAW_RATE = extreme(-1e300, 1e300, (1e-9, -1e-9, 1.0))
SIZE = extreme(1e-300, MAX_SIZE, (4.5, 1.8))
MASS = extreme(1e-300, MAX_MASS, (1500.0,))


@st.composite
def states(draw: st.DrawFn, shape: tuple[int, ...]) -> VehicleStates:
    n = int(np.prod(shape))

    def field(strategy: st.SearchStrategy[float]) -> np.ndarray:
        return np.array(draw(st.lists(strategy, min_size=n, max_size=n))).reshape(shape)

    return VehicleStates(
        x=field(COORD), y=field(COORD), heading=field(ANGLE), speed=field(SPEED),
        yaw_rate=field(YAW_RATE), length=field(SIZE), width=field(SIZE), mass=field(MASS),
    )  # fmt: skip


@st.composite
def scenes(draw: st.DrawFn) -> tuple[VehicleStates, VehicleStates]:
    frames = draw(st.integers(1, 3))
    obstacles = draw(st.integers(0, 3))  # 0: the empty set
    return draw(states((frames,))), draw(states((obstacles, frames)))


@SETTINGS
@given(scene=scenes())
def test_pairwise_risk_is_finite_and_in_range(scene: tuple[VehicleStates, VehicleStates]) -> None:
    target, obstacles = scene
    r = pairwise_risk(target, obstacles)
    for name in ("p", "cost", "R", "R_0"):
        assert np.isfinite(getattr(r, name)).all(), name
    assert ((r.p >= 0) & (r.p <= 1)).all()
    assert (r.cost >= 0).all()
    assert ((r.R >= 0) & (r.R <= CAP)).all() and ((r.R_0 >= 0) & (r.R_0 <= CAP)).all()
    features = risk_features(target, obstacles)
    assert np.isfinite(features.agents).all() and np.isfinite(features.target).all()
    assert r.R_0.shape == target.shape and (obstacles.shape[0] > 0 or (r.R_0 == 0).all())


@SETTINGS
@given(x=COORD, y=COORD, speed=SPEED, yaw_rate=YAW_RATE)
def test_drf_is_finite_and_between_zero_and_a(
    x: float, y: float, speed: float, yaw_rate: float
) -> None:
    value = drf(np.array([x, 0.0, 10.0]), np.array([y, 0.0, 0.5]), speed, yaw_rate)
    assert np.isfinite(value).all()
    assert ((value >= 0) & (value <= DEFAULT_RISK_PARAMS.A)).all()


@SETTINGS
@given(mass=MASS, speed=SPEED, closing=extreme(0.0, 2 * MAX_SPEED))
def test_collision_cost_is_finite(mass: float, speed: float, closing: float) -> None:
    cost = collision_cost(mass, speed, closing)
    assert np.isfinite(cost) and cost >= 0


@SETTINGS
@given(scene=scenes(), data=st.data())
def test_first_contact_gives_a_frame_and_a_finite_speed(
    scene: tuple[VehicleStates, VehicleStates], data: st.DataObject
) -> None:
    target, obstacles = scene
    contact = first_contact(
        target.boxes()[None], obstacles.boxes(), target.velocity()[None], obstacles.velocity()
    )
    frames = target.shape[0]
    assert ((contact.frame >= -1) & (contact.frame < frames)).all()
    hit = contact.frame >= 0
    # NaN is the documented "no contact" value, and only there.
    assert np.isfinite(contact.relative_speed[hit]).all()
    assert np.isnan(contact.relative_speed[~hit]).all()


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("x", 1.1 * MAX_COORDINATE, "x must be at most"),
        ("y", -1e300, "y must be at most"),
        ("speed", 1.1 * MAX_SPEED, "speed must be at most"),
        ("speed", 1.7e308, "speed must be at most"),
        ("length", 1e300, "length must be at most"),
        ("width", 2 * MAX_SIZE, "width must be at most"),
        ("mass", 1e30, "mass must be at most"),
    ],
)
def test_states_beyond_the_limits_are_refused(field: str, value: float, message: str) -> None:
    base = dict(x=0.0, y=0.0, heading=0.0, speed=10.0, yaw_rate=0.0, length=4.5, width=1.8)
    with pytest.raises(ValueError, match=message):
        VehicleStates(**{**base, "mass": 1500.0, field: value})


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((0.0, 0.0, 1.7e308, 0.0), "speed must be at most"),  # was NaN everywhere
        ((1e300, 0.0, 10.0, 0.0), "x must be at most"),
        ((0.0, float("nan"), 10.0, 0.0), "y must be finite"),
        ((0.0, 0.0, -1.0, 0.0), "speed must be >= 0"),
    ],
)
def test_drf_refuses_what_it_cannot_compute(
    args: tuple[float, float, float, float], message: str
) -> None:
    with pytest.raises(ValueError, match=message):
        drf(*args)


def test_collision_cost_refuses_energies_that_overflow() -> None:
    with pytest.raises(ValueError, match="mass must be at most"):
        collision_cost(1e300, 1e3, 0.0)  # was inf
    with pytest.raises(ValueError, match="speed must be at most"):
        collision_cost(1500.0, 1.7e308, 0.0)
    with pytest.raises(ValueError, match="closing_speed must be"):
        collision_cost(1500.0, 10.0, float("inf"))


def test_far_apart_huge_scene_was_nan_and_is_now_refused() -> None:
    # An obstacle 1e300 m away gave cost = R = R_0 = NaN before the limits.
    with pytest.raises(ValueError, match="x must be at most"):
        VehicleStates(
            x=[[1e300]], y=[[0.0]], heading=[[np.pi]], speed=[[1e6]], yaw_rate=[[0.0]],
            length=[[4.5]], width=[[1.8]], mass=[[1500.0]],
        )  # fmt: skip
