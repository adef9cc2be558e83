"""Collision cost, comprehensive risk, the predictor's risk channels, and the state container."""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import risk
import risk.pairwise
from risk import DEFAULT_RISK_PARAMS as P
from risk import VehicleStates
from risk.reference import pair_risk

FIELDS = ("x", "y", "heading", "speed", "yaw_rate", "length", "width", "mass")


def car(**kw: object) -> VehicleStates:
    """One car (4 m x 2 m, 1500 kg) standing at the origin facing +x, with overrides."""
    values: dict[str, object] = {
        "x": 0.0,
        "y": 0.0,
        "heading": 0.0,
        "speed": 0.0,
        "yaw_rate": 0.0,
        "length": 4.0,
        "width": 2.0,
        "mass": 1500.0,
    }
    values.update(kw)
    return VehicleStates(**values)  # type: ignore[arg-type]


def frames(states: VehicleStates, *shape: int) -> VehicleStates:
    """`states` broadcast to `shape`."""
    return VehicleStates(*(np.broadcast_to(getattr(states, f), shape) for f in FIELDS))


def random_scene(rng: np.random.Generator, n: int, t: int, batch: tuple[int, ...] = ()):
    tgt = (*batch, t)
    obs = (*batch, n, t)
    target = VehicleStates(
        rng.uniform(-3, 3, tgt),
        rng.uniform(-3, 3, tgt),
        rng.uniform(-np.pi, np.pi, tgt),
        rng.choice([0.0, 3.0, 12.0, 30.0], tgt),
        rng.choice([0.0, 0.0, 0.05, -0.2, 1.5, 1e-7], tgt),
        4.5,
        1.8,
        1500.0,
    )
    obstacles = VehicleStates(
        rng.uniform(-25, 25, obs),
        rng.uniform(-25, 25, obs),
        rng.uniform(-np.pi, np.pi, obs),
        rng.uniform(0, 30, obs),
        rng.uniform(-0.3, 0.3, obs),
        rng.uniform(2, 12, (*batch, n, 1)),
        rng.uniform(0.5, 2.6, (*batch, n, 1)),
        rng.choice([75.0, 1500.0, 12000.0], (*batch, n, 1)),
    )
    return target, obstacles


def as_tuple(s: VehicleStates, index: tuple[int, ...]) -> tuple[float, ...]:
    return tuple(float(getattr(s, f)[index]) for f in FIELDS)


def test_the_worked_example_scores_999() -> None:
    assert risk.collision_cost(1500.0, 20.0, 20.0) == 999.0
    # A car oncoming at 20 m/s whose rear edge is 2.4 m ahead of a standing target's centre:
    # that sample point is on the path within s_min, so p = 1, without the footprints touching.
    obstacle = car(x=2.0 + 0.4 + 2.0, heading=np.pi, speed=20.0)
    r = risk.pairwise_risk(frames(car(), 1), frames(obstacle, 1, 1))
    assert not r.overlap[0, 0]
    assert r.p[0, 0] == 1.0
    assert r.cost[0, 0] == pytest.approx(999.0, rel=1e-12)
    assert r.R[0, 0] == pytest.approx(999.0, rel=1e-12)
    # The same closing speed from a target at 40 m/s behind a car at 20 m/s.
    ahead = car(x=4.4, speed=20.0)
    r = risk.pairwise_risk(frames(car(speed=40.0), 1), frames(ahead, 1, 1))
    assert (r.p[0, 0], r.cost[0, 0]) == (1.0, pytest.approx(999.0, rel=1e-12))


def test_cost_terms() -> None:
    assert risk.collision_cost(1500.0, 0.0, 0.0) == P.w_b * P.E_b == 99.0
    assert risk.collision_cost(1500.0, 20.0, 0.0) == 99.0 + 300.0
    assert risk.collision_cost(1500.0, 0.0, 20.0) == 99.0 + 600.0
    # Not capped: a bus at 30 m/s.
    assert risk.collision_cost(12000.0, 30.0, 0.0) == 99.0 + 5400.0
    params = risk.RiskParams(w_b=10.0, w_a=0.0, w_r=1.0)
    assert risk.collision_cost(1000.0, 50.0, 10.0, params) == 10.0 + 50.0
    np.testing.assert_array_equal(
        risk.collision_cost([75.0, 1500.0], [[0.0], [10.0]], 0.0), [[99, 99], [99 + 3.75, 174]]
    )
    with pytest.raises(ValueError, match="mass"):
        risk.collision_cost(0.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="closing_speed"):
        risk.collision_cost(1.0, 1.0, math.nan)


def test_closing_speed_sign() -> None:
    target = frames(car(speed=10.0), 1)
    # Ahead and slower: closing at 4 m/s.
    slower = risk.pairwise_risk(target, frames(car(x=20.0, speed=6.0), 1, 1))
    assert slower.cost[0, 0] == pytest.approx(99 + 1500 * (36 + 2 * 16) / 2000)
    # Ahead and faster: opening, c = 0.
    faster = risk.pairwise_risk(target, frames(car(x=20.0, speed=14.0), 1, 1))
    assert faster.cost[0, 0] == pytest.approx(99 + 1500 * 196 / 2000)
    # Behind and faster: closing at 4 m/s (and no field behind: p = 0, R = 0).
    behind = risk.pairwise_risk(target, frames(car(x=-20.0, speed=14.0), 1, 1))
    assert behind.cost[0, 0] == pytest.approx(99 + 1500 * (196 + 2 * 16) / 2000)
    assert behind.p[0, 0] == 0.0 and behind.R[0, 0] == 0.0
    # Crossing at right angles from the left, 10 m ahead and 10 m left, at 10 m/s: the
    # relative velocity (-10, -10) points straight at the target, |.| = 10 sqrt 2.
    crossing = risk.pairwise_risk(
        target, frames(car(x=10.0, y=10.0, heading=-np.pi / 2, speed=10), 1, 1)
    )
    assert crossing.cost[0, 0] == pytest.approx(99 + 1500 * (100 + 2 * 200) / 2000)


def test_overlap_gives_999_and_probability_1() -> None:
    pedestrian = car(x=2.25, length=0.5, width=0.5, mass=75.0)  # touching the front bumper
    r = risk.pairwise_risk(frames(car(), 1), frames(pedestrian, 1, 1))
    assert r.overlap[0, 0] and r.p[0, 0] == 1.0
    assert r.cost[0, 0] < 100.0
    assert r.R[0, 0] == 999.0 and r.R_0[0] == 999.0
    # A footprint overlapping the target from behind, where the field is 0.
    r = risk.pairwise_risk(frames(car(), 1), frames(car(x=-3.0), 1, 1))
    assert r.overlap[0, 0] and r.p[0, 0] == 1.0 and r.R[0, 0] == 999.0


def test_caps_hold() -> None:
    target = frames(car(speed=30.0), 1)
    # A bus head-on: p cost far above 999, R capped.
    bus = car(x=7.0, heading=np.pi, speed=30.0, length=12.0, mass=12000.0)
    r = risk.pairwise_risk(target, frames(bus, 1, 1))
    assert r.cost[0, 0] > 10_000 and r.p[0, 0] > 0.1
    assert r.R[0, 0] == 999.0
    # Five obstacles of R about 300 each: R_0 capped at 999, not 1500.
    obstacles = VehicleStates(
        np.full((5, 1), 25.0), np.linspace(-3, 3, 5)[:, None], 0.0, 0.0, 0.0, 4.0, 2.0, 12000.0
    )
    r = risk.pairwise_risk(frames(car(speed=20.0), 1), obstacles)
    assert r.R.sum() > 999.0
    assert r.R_0[0] == 999.0
    assert np.all(r.R <= 999.0)


def test_empty_obstacle_set_gives_zero_risk() -> None:
    target = frames(car(speed=10.0), 7)
    none = VehicleStates(
        *(np.zeros((0, 7)) + (1.0 if f in ("length", "width", "mass") else 0.0) for f in FIELDS)
    )
    r = risk.pairwise_risk(target, none)
    assert r.p.shape == r.R.shape == (0, 7)
    np.testing.assert_array_equal(r.R_0, np.zeros(7))
    features = risk.risk_features(target, none)
    assert features.agents.shape == (0, 7, 3)
    np.testing.assert_array_equal(features.target, np.zeros((7, 3)))


def test_matches_the_literal_formula_on_random_scenes() -> None:
    rng = np.random.default_rng(11)
    target, obstacles = random_scene(rng, n=60, t=40)
    r = risk.pairwise_risk(target, obstacles)
    assert r.overlap.sum() > 10 and (r.p > 0.01).mean() > 0.05  # the scene exercises the paths
    for n in range(60):
        for f in range(40):
            p, cost, big_r = pair_risk(as_tuple(target, (f,)), as_tuple(obstacles, (n, f)))
            assert r.p[n, f] == pytest.approx(p, rel=1e-9, abs=1e-12)
            assert r.cost[n, f] == pytest.approx(cost, rel=1e-12)
            assert r.R[n, f] == pytest.approx(big_r, rel=1e-9, abs=1e-9)
    expected_total = np.minimum(999.0, r.R.sum(axis=0))
    np.testing.assert_allclose(r.R_0, expected_total, rtol=1e-12)


def test_probability_is_the_largest_field_over_the_footprint_samples() -> None:
    # A car crossing 15 m ahead: its corners and edge midpoints, not its centre, decide.
    target = frames(car(speed=15.0, yaw_rate=0.1), 1)
    obstacle = car(x=15.0, y=3.0, heading=0.7, length=5.0, width=2.0)
    r = risk.pairwise_risk(target, frames(obstacle, 1, 1))
    c, s = math.cos(0.7), math.sin(0.7)
    xs = [15 + i * 2.5 * c - j * s for i in (-1, 0, 1) for j in (-1, 0, 1)]
    ys = [3 + i * 2.5 * s + j * c for i in (-1, 0, 1) for j in (-1, 0, 1)]
    field = risk.drf(np.array(xs), np.array(ys), 15.0, 0.1)
    assert r.p[0, 0] == pytest.approx(field.max(), rel=1e-12)
    assert field.max() > 1.5 * field[4]  # the centre (index 4) is not the maximum


def test_batches_and_broadcasting_agree_with_single_calls() -> None:
    rng = np.random.default_rng(5)
    target, obstacles = random_scene(rng, n=9, t=12, batch=(4,))
    batched = risk.pairwise_risk(target, obstacles)
    assert batched.p.shape == (4, 9, 12) and batched.R_0.shape == (4, 12)
    for b in range(4):
        one_t = VehicleStates(*(getattr(target, f)[b] for f in FIELDS))
        one_o = VehicleStates(*(getattr(obstacles, f)[b] for f in FIELDS))
        single = risk.pairwise_risk(one_t, one_o)
        np.testing.assert_array_equal(single.p, batched.p[b])
        np.testing.assert_array_equal(single.R, batched.R[b])
        np.testing.assert_array_equal(single.R_0, batched.R_0[b])
    # One target against a batch of obstacle sets.
    shared = VehicleStates(*(getattr(target, f)[0] for f in FIELDS))
    r = risk.pairwise_risk(shared, obstacles)
    assert r.R_0.shape == (4, 12)
    one_o = VehicleStates(*(getattr(obstacles, f)[2] for f in FIELDS))
    np.testing.assert_array_equal(r.R[2], risk.pairwise_risk(shared, one_o).R)


def test_blocking_does_not_change_the_result(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(8)
    target, obstacles = random_scene(rng, n=23, t=17, batch=(3,))
    whole = risk.pairwise_risk(target, obstacles)
    for block, points in ((7, 5), (40, 3), (17 * 23 + 1, 1000)):
        monkeypatch.setattr(risk.pairwise, "_BLOCK", block)
        monkeypatch.setattr(risk.pairwise, "_POINTS_BLOCK", points)
        monkeypatch.setattr(risk.pairwise, "_WORKSPACE", risk.pairwise._Workspace())
        part = risk.pairwise_risk(target, obstacles)
        for name in ("p", "cost", "R", "R_0", "overlap"):
            np.testing.assert_array_equal(getattr(part, name), getattr(whole, name))


def test_absent_agents_are_ignored() -> None:
    rng = np.random.default_rng(9)
    target, obstacles = random_scene(rng, n=6, t=10)
    valid = np.ones((6, 10), dtype=bool)
    valid[2, :] = False
    valid[4, 3:7] = False
    r = risk.pairwise_risk(target, obstacles, valid=valid)
    full = risk.pairwise_risk(target, obstacles)
    for name in ("p", "cost", "R"):
        assert np.all(getattr(r, name)[~valid] == 0.0)
        np.testing.assert_array_equal(getattr(r, name)[valid], getattr(full, name)[valid])
    assert not r.overlap[~valid].any()
    np.testing.assert_allclose(r.R_0, np.minimum(999, np.where(valid, full.R, 0).sum(axis=0)))
    with pytest.raises(ValueError, match="boolean"):
        risk.pairwise_risk(target, obstacles, valid=valid.astype(float))
    with pytest.raises(ValueError, match="valid"):
        risk.pairwise_risk(target, obstacles, valid=np.ones((5, 10), dtype=bool))


def test_shape_errors() -> None:
    with pytest.raises(ValueError, match="frame axis"):
        risk.pairwise_risk(car(), frames(car(), 1, 1))
    with pytest.raises(ValueError, match="obstacle and a frame axis"):
        risk.pairwise_risk(frames(car(), 3), frames(car(), 3))
    with pytest.raises(ValueError, match="do not broadcast"):
        risk.pairwise_risk(frames(car(), 3), frames(car(), 2, 4))


def test_risk_channels() -> None:
    target = frames(car(speed=20.0), 2)
    # Agent 0: in the path, slow; agent 1: in the path, heavier and faster (larger R);
    # agent 2: behind (R = 0) but the heaviest.
    obstacles = VehicleStates(
        np.array([[30.0, 30.0], [20.0, 20.0], [-30.0, -30.0]]),
        np.array([[0.5, 0.5], [-1.0, -1.0], [0.0, 0.0]]),
        0.0,
        np.array([[10.0], [15.0], [0.0]]),
        0.0,
        4.0,
        2.0,
        np.array([[1500.0], [3500.0], [12000.0]]),
    )
    r = risk.pairwise_risk(target, obstacles)
    f = risk.risk_features(target, obstacles)
    assert f.agents.shape == (3, 2, 3) and f.target.shape == (2, 3)
    np.testing.assert_array_equal(f.agents[..., 0], r.p)
    np.testing.assert_array_equal(f.agents[..., 1], r.cost / 999)
    np.testing.assert_array_equal(f.agents[..., 2], r.R / 999)
    assert r.R[1, 0] > r.R[0, 0] > 0 and r.R[2, 0] == 0
    assert r.p[0, 0] != r.p[1, 0]
    np.testing.assert_array_equal(f.target[:, 0], r.p.max(axis=0))
    np.testing.assert_array_equal(f.target[:, 1], r.cost[1] / 999)  # not the heaviest's
    np.testing.assert_array_equal(f.target[:, 2], r.R_0 / 999)


def test_risk_channels_ties_and_no_risk() -> None:
    target = frames(car(), 1)
    # Two overlapping obstacles tie at R = 999: the larger cost is reported.
    obstacles = VehicleStates(
        np.array([[1.0], [-1.0], [-50.0]]),
        0.0,
        0.0,
        np.array([[0.0], [5.0], [30.0]]),
        0.0,
        1.0,
        1.0,
        1500.0,
    )
    r = risk.pairwise_risk(target, obstacles)
    assert r.R[0, 0] == r.R[1, 0] == 999.0 and r.cost[1, 0] > r.cost[0, 0]
    f = risk.features_from_risk(r)
    assert f.target[0, 1] == r.cost[1, 0] / 999
    # Nobody poses a risk: the cost channel is 0, whatever the costs.
    behind = VehicleStates(np.array([[-30.0]]), 0.0, 0.0, 30.0, 0.0, 4.0, 2.0, 1500.0)
    f = risk.risk_features(target, behind)
    assert f.agents[0, 0, 1] > 0
    np.testing.assert_array_equal(f.target, [[0.0, 0.0, 0.0]])


@pytest.mark.parametrize("field", FIELDS)
def test_vehicle_states_reject_non_finite_values(field: str) -> None:
    values = {f: np.ones(3) for f in FIELDS}
    values[field] = np.array([1.0, math.nan, 1.0])
    with pytest.raises(ValueError, match=f"^{field} must be finite"):
        VehicleStates(**values)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("speed", -0.1, "speed must be >= 0"),
        ("length", 0.0, "length must be > 0"),
        ("width", -1.0, "width must be > 0"),
        ("mass", 0.0, "mass must be > 0"),
    ],
)
def test_vehicle_states_reject_out_of_range_values(field: str, value: float, message: str) -> None:
    values = {f: np.ones(3) for f in FIELDS}
    values[field] = np.array([1.0, value, 1.0])
    with pytest.raises(ValueError, match=message):
        VehicleStates(**values)  # type: ignore[arg-type]


def test_vehicle_states_broadcast_and_are_read_only_copies() -> None:
    x = np.zeros((3, 4))
    s = VehicleStates(x, 0.0, 0.0, 1.0, 0.0, np.array([[4.0], [5.0], [6.0]]), 2.0, 1500.0)
    assert s.shape == (3, 4) and s.length.shape == (3, 4)
    x[0, 0] = 99.0
    assert s.x[0, 0] == 0.0
    with pytest.raises(ValueError):
        s.x[0, 0] = 1.0
    assert s.boxes().shape == (3, 4, 5)
    np.testing.assert_allclose(s.velocity()[0, 0], [1.0, 0.0])
    with pytest.raises(ValueError, match="broadcast"):
        VehicleStates(np.zeros(3), np.zeros(4), 0, 0, 0, 1, 1, 1)
    with pytest.raises(ValueError, match="x must be numeric"):
        VehicleStates("a", 0, 0, 0, 0, 1, 1, 1)  # type: ignore[arg-type]


def test_inputs_constant_along_an_axis_give_the_same_result_as_copies() -> None:
    rng = np.random.default_rng(4)
    target, obstacles = random_scene(rng, n=5, t=8)
    # Obstacles parked (constant over the frames) and a target constant over the frames.
    parked = VehicleStates(*(getattr(obstacles, f)[:, :1] for f in FIELDS))
    still = VehicleStates(*(getattr(target, f)[:1] for f in FIELDS))
    for tgt, obs in ((target, parked), (still, obstacles), (still, parked)):
        shape = np.broadcast_shapes(tgt.shape, obs.shape)
        full_t = VehicleStates(
            *(np.array(np.broadcast_to(getattr(tgt, f), shape[-1:])) for f in FIELDS)
        )
        full_o = VehicleStates(*(np.array(np.broadcast_to(getattr(obs, f), shape)) for f in FIELDS))
        r, expected = risk.pairwise_risk(tgt, obs), risk.pairwise_risk(full_t, full_o)
        for name in ("p", "cost", "R", "R_0", "overlap"):
            np.testing.assert_array_equal(getattr(r, name), getattr(expected, name))


def test_concurrent_threads_get_their_own_workspace() -> None:
    rng = np.random.default_rng(12)
    scenes = [random_scene(rng, n=40, t=100) for _ in range(4)]
    expected = [risk.pairwise_risk(t, o).R for t, o in scenes]
    with ThreadPoolExecutor(max_workers=4) as pool:
        for _ in range(3):
            results = list(pool.map(lambda s: risk.pairwise_risk(*s).R, scenes))
            for got, want in zip(results, expected, strict=True):
                np.testing.assert_array_equal(got, want)


def test_every_mix_of_straight_and_turning_frames_matches_the_formula() -> None:
    # The kernels get the straight and the turning obstacle-frames of a block as column
    # views of one (9, m) workspace: one straight frame among 8 once hit a numpy bug
    # (in-place `np.negative` on an inner stride of 8 float64 gave the wrong elements).
    obstacle = car(x=14.0, y=1.2, heading=0.1, speed=9.0)
    for m in range(1, 19):
        for n_straight in range(m + 1):
            yaw = np.where(np.arange(m) < n_straight, 0.0, 0.08)
            target = VehicleStates(0.0, 0.0, 0.0, 12.0, yaw, 4.5, 1.8, 1500.0)
            r = risk.pairwise_risk(target, frames(obstacle, 1, m))
            for f in range(m):
                p, _, _ = pair_risk(
                    as_tuple(target, (f,)), as_tuple(frames(obstacle, 1, m), (0, f))
                )
                assert r.p[0, f] == pytest.approx(p, rel=1e-9), (m, n_straight, f)
