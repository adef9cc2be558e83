"""The collision warning's parts on hand-made scenes on the bundled `highway_merge` map."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.lanes import lanes_table
from cosim.nets import bundled
from cosim.roads import RoadMap, route_edges
from cosim.simulation import Frame
from cosim.warning import (
    MAX_TTC_SCORE,
    PredictedCollision,
    TimeToCollision,
    WarningRule,
    WarningState,
    constant_velocity_futures,
)
from predictor.baselines import PhysicsPredictor
from predictor.config import TaskConfig
from predictor.features import OTHERS_LAYOUT

LANE_Y = {0: -8.75, 1: -5.25, 2: -1.75}
"""`main_up` lane centres (m): straight along +x, 3.5 m wide."""
ROUTE = ["main_up", "main_acc", "main_down"]


def scene(step: int, cars: list[tuple[str, float, int, float]]) -> Frame:
    """A frame of cars (id, x, lane index, speed) on `main_up`, heading +x, 4.5 x 1.8 m."""
    n = len(cars)
    return Frame(
        step=step, time=step * 0.05, vehicle_id=[c[0] for c in cars],
        x=np.array([c[1] for c in cars]), y=np.array([LANE_Y[c[2]] for c in cars]),
        heading=np.zeros(n), speed=np.array([c[3] for c in cars]), accel=np.zeros(n),
        yaw_rate=np.zeros(n), length=np.full(n, 4.5), width=np.full(n, 1.8),
        lane_id=[f"main_up_{c[2]}" for c in cars], vclass=["passenger"] * n,
    )  # fmt: skip


@pytest.fixture(scope="module")
def road() -> RoadMap:
    return RoadMap(bundled("highway_merge").net_file)


def test_a_warning_needs_n_steps_in_a_row_at_the_threshold() -> None:
    p = np.array([0.2, 0.6, 0.7, 0.1, 0.8, 0.9, 0.95, math.nan, 0.9, 0.5])
    rule = WarningRule(0.5, 2)
    expected = [False, False, True, False, False, True, True, False, False, True]
    assert rule.active(p).tolist() == expected
    assert WarningRule(0.5, 1).active(p).tolist() == (np.nan_to_num(p) >= 0.5).tolist()
    # Over the last axis of a batch, and step by step as the loop sees it.
    assert rule.active(np.stack([p, p[::-1]])).tolist()[0] == expected
    state = WarningState(rule)
    assert [state.update("t", float(x)) for x in p] == expected
    with pytest.raises(ValueError, match="consecutive"):
        WarningRule(0.5, 0)
    # Every mode touching sums to 1 in float32 give or take a rounding: that reaches P >= 1.
    probs = np.array([0.1, 0.2, 0.3, 0.15, 0.15, 0.1], np.float32)
    below = float(np.float32(1.0) - np.float32(6e-8))
    assert below < 1.0 and float(probs.sum()) > 1.0 - 1e-6
    assert WarningRule(1.0, 1).active([below, 0.999]).tolist() == [True, False]
    assert WarningState(WarningRule(1.0, 1)).update("t", below)


def test_ttc_is_gap_over_closing_speed_to_the_car_ahead_in_the_lane(road: RoadMap) -> None:
    ttc = TimeToCollision(road)
    f = scene(0, [("ego", 200.0, 1, 25.0), ("lead", 228.0, 1, 15.0), ("side", 210.0, 2, 0.0)])
    score = ttc.scores(f, ["ego"], [ROUTE])
    # 28 m centre to centre, 23.5 m bumper to bumper, closing at 10 m/s: 2.35 s.
    assert score[0] == pytest.approx(10.0 / 23.5)
    # The standing car one lane over is not on its path; a lead that pulls away is no threat.
    f = scene(0, [("ego", 200.0, 1, 25.0), ("lead", 228.0, 1, 30.0), ("side", 210.0, 2, 0.0)])
    assert ttc.scores(f, ["ego"], [ROUTE])[0] == 0.0
    f = scene(0, [("ego", 200.0, 1, 25.0), ("lead", 203.0, 1, 25.0)])  # overlapping: a contact
    assert ttc.scores(f, ["ego"], [ROUTE])[0] == MAX_TTC_SCORE


def test_others_at_constant_velocity_in_the_target_frame() -> None:
    f = scene(0, [("ego", 200.0, 1, 20.0), ("lead", 230.0, 1, 10.0), ("far", 900.0, 0, 5.0)])
    states = {k: getattr(f, k) for k in ("x", "y", "heading", "speed", "length", "width")}
    origin = np.array([200.0, LANE_Y[1], 0.0])
    times = np.array([0.0, 1.0, 2.0])
    fut, valid = constant_velocity_futures(
        states, np.ones(3, bool), f.vclass, 0, origin, times, max_others=4
    )
    assert (
        fut.shape == (4, 3, len(OTHERS_LAYOUT))
        and valid.tolist() == [[True] * 3] * 2 + [[False] * 3] * 2
    )
    x = fut[0, :, OTHERS_LAYOUT.index("x")]
    np.testing.assert_allclose(x, [30.0, 40.0, 50.0])  # nearest first: the lead
    np.testing.assert_allclose(fut[1, :, OTHERS_LAYOUT.index("y")], LANE_Y[0] - LANE_Y[1])


def test_constant_velocity_p_warns_of_a_standing_car_ahead_and_not_beside(road: RoadMap) -> None:
    net = bundled("highway_merge")
    task = TaskConfig()
    cv = PredictedCollision(
        "cv", PhysicsPredictor("cv", task), task, lanes_table(net.net_file, net.name)
    )

    def p_of(lead_lane: int) -> float:
        cv.reset()
        for k in range(40):  # 2 s of history at 20 m/s behind a standing car
            frame = scene(k, [("ego", 100.0 + k, 1, 20.0), ("stand", 160.0, lead_lane, 0.0)])
            cv.push(frame)
        return float(cv.scores(frame, ["ego"], [ROUTE])[0])

    assert p_of(1) == 1.0
    assert p_of(0) == 0.0


def test_route_edges_skip_junctions_and_repeats() -> None:
    lanes = ["a_0", "a_1", ":j_0_0", None, "b_0", "b_0", "a_0"]
    assert route_edges(lanes) == ["a", "b", "a"]


def test_the_runs_online_warning_is_the_rule_on_the_onsets_grid() -> None:
    # `cosim run`'s printed warning: P >= tau for n steps of 0.1 s (every second loop step,
    # counted from the onset), a step without a prediction breaking the run, not any P > 0.5.
    from types import SimpleNamespace

    from cosim.online_prediction import PredictionLoop, warning_rule

    assert warning_rule("cv") == warning_rule("ca") != warning_rule("some/checkpoint.json")
    loop = SimpleNamespace(rule=WarningRule(0.5, 3))
    steps = np.arange(0, 41)
    p = np.zeros(steps.size)
    p[10:15] = 0.9  # grid steps 10, 12, 14 (the onset at 20 is on the grid): 3 in a row
    raised = PredictionLoop._raised(loop, steps, p, 20)  # type: ignore[arg-type]
    assert raised.tolist() == [14]
    p[13:15] = 0.9
    p[11] = 0.0  # the odd loop steps are not warning steps: still raised at 14
    assert PredictionLoop._raised(loop, steps, p, 20).tolist() == [14]  # type: ignore[arg-type]
    gap = steps != 12  # grid step 12 not predicted: the run is broken
    assert PredictionLoop._raised(loop, steps[gap], p[gap], 20).size == 0  # type: ignore[arg-type]
    p[:] = 0.9
    assert PredictionLoop._raised(loop, steps, p, 20).tolist() == list(range(4, 41, 2))  # type: ignore[arg-type]
