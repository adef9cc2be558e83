"""v3 on real SUMO: closed-loop braking, the hand-back, hazards that end, the event's SSM."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from cosim import nets
from cosim.closed_loop import HANDBACK_DECEL
from cosim.drivers import POPULATIONS, DriverProfile
from cosim.hazards import Gauss, HazardParams
from cosim.runner.config import HazardRunConfig
from cosim.runner.hazard_run import HazardRun
from cosim.runner.loop import simulate
from tests.cosim.staged import staged_net

DT = 0.05
ONSET = 100


def v3(
    name: str, reaction: float, brake: float, mix: tuple[float, float, float, float]
) -> DriverProfile:
    """A v3 driver with a fixed reaction time and braking limit (no spread)."""
    return DriverProfile(
        name, reaction, 0.0, brake, 0.0, 40.0, 5.0, 0.8, 0.4, mix,
        grip_to_steer=True, follow_curve=True, swerve_needs_road=True, closed_loop=True,
    )  # fmt: skip


BRAKER = v3("braker", 0.6, 8.0, (1.0, 0.0, 0.0, 0.0))
SWERVER = v3("swerver", 0.6, 8.0, (0.0, 1.0, 0.0, 0.0))
LATE_WEAK = v3("late_weak", 1.5, 3.0, (1.0, 0.0, 0.0, 0.0))


def staged(
    conflict: str, folder: Path, profile: DriverProfile, **hazard: object
) -> tuple[dict[str, object], dict[str, dict[str, np.ndarray]]]:
    """One staged v3 event: its events row and the target's and hazard's tracks by frame.

    `hazard` holds `HazardParams` fields, and `speed` (m/s) for both vehicles' speed if not
    the layout's (`staged_net`).
    """
    speed = hazard.pop("speed", None)
    assert speed is None or isinstance(speed, float)
    folder.mkdir(parents=True, exist_ok=True)
    params = replace(HazardParams(), conflict_weights={conflict: 1.0}, warmup=0.0, **hazard)
    config = HazardRunConfig(
        hazards=1, seed=1, hazard=params, drivers="v3", profiles=(profile,),
        target_ids=("ego",), max_time=30.0,
    )  # fmt: skip
    simulate(HazardRun(staged_net(conflict, folder, speed), config), folder)
    (event,) = pq.read_table(folder / "events.parquet").to_pylist()
    tracks = pq.read_table(folder / "tracks.parquet").sort_by("frame").to_pydict()
    by_role: dict[str, dict[str, np.ndarray]] = {}
    for role in ("target", "hazard"):
        rows = [i for i, r in enumerate(tracks["role"]) if r == role]
        by_role[role] = {k: np.asarray([v[i] for i in rows]) for k, v in tracks.items()}
    return event, by_role


def lead_stops(decel: float) -> dict[str, object]:
    """Hazard settings of a rear-end lead that brakes at `decel` (m/s^2) to a stand for 10 s."""
    return {
        "rear_end_stop_share": 1.0,
        "rear_end_stop_time": Gauss(10.0, 0.0, 10.0, 10.0),
        "rear_end_decel": Gauss(decel, 0.0, decel, decel),
        "decel_threshold": Gauss(4.0, 0.0, 4.0, 4.0),
    }


def assert_continuous(track: dict[str, np.ndarray], back: int | None = None) -> None:
    """No position step beyond speed * dt + 0.1 m, no speed step beyond 1 m/s.

    With `back` (the hand-back's frame): SUMO goes on from the model's speed and brakes no
    harder than `HANDBACK_DECEL` in the first frames it drives (no emergency brake).
    """
    step = np.hypot(np.diff(track["x"]), np.diff(track["y"]))
    assert np.all(step <= track["speed"][1:] * DT + 0.1), step.max()
    assert np.all(np.abs(np.diff(track["speed"])) <= 1.0)
    if back is not None:
        first = np.diff(track["speed"][back - 1 : back + 5]) / DT
        assert first.min() >= -HANDBACK_DECEL - 1e-6, first


def test_a_cut_in_that_keeps_its_speed_is_braked_for_released_and_followed(
    tmp_path: Path,
) -> None:
    # The intruder changes lanes at the target's speed and does not brake.
    event, tr = staged("cut_in", tmp_path, BRAKER, ending_cut_in_decel=Gauss(0.0, 0.0, 0.0, 0.0))
    target, hazard = tr["target"], tr["hazard"]
    assert event["collision"] is False and event["maneuver"] == "braking_only"
    accel = target["accel"][ONSET:]
    assert accel.min() < -3.0  # it braked for the intruder ...
    recovered = event["recovered_time"]
    assert recovered is not None and 0.6 < recovered < 5.0  # ... and was handed back
    back = ONSET + round(recovered / DT)
    # The brake is off at the hand-back: it coasts, then SUMO drives it.
    assert accel[back - ONSET] > -0.5 and target["speed"][back] < target["speed"][ONSET] - 2.0
    speed = target["speed"]
    assert speed[-1] > 0.5 * speed[ONSET]  # the issue's +5 s target
    assert hazard["speed"].min() > 0.95 * hazard["speed"][ONSET]  # it kept its speed
    # It follows the intruder: in its lane, behind it, at least a car length apart.
    assert target["lane_id"][-1] == hazard["lane_id"][-1]
    assert hazard["x"][-1] - target["x"][-1] > 4.5 + 2.0
    assert_continuous(target, back)


def test_a_swerve_ends_in_the_middle_of_the_next_lane_and_is_handed_back(
    tmp_path: Path,
) -> None:
    # The intruder keeps its speed: SUMO, which does not overtake on the right, has no reason
    # to brake after the hand-back.
    event, tr = staged("cut_in", tmp_path, SWERVER, ending_cut_in_decel=Gauss(0.0, 0.0, 0.0, 0.0))
    target = tr["target"]
    assert event["collision"] is False and event["maneuver"] == "steering_only"
    recovered = event["recovered_time"]
    assert recovered is not None
    back = ONSET + round(recovered / DT)
    # highway_merge's main_up is straight along +x, lanes 3.5 m wide: lane 0's centre at
    # y = -8.75 m, lane 1's (the target's) at -5.25, lane 2's (the intruder's) at -1.75. The
    # target swerved right, away from the intruder, and settled in lane 0's middle.
    assert set(target["lane_id"][back:]) == {"main_up_0"}
    assert abs(target["y"][back] - -8.75) < 0.3
    assert np.abs(target["y"][back:] - -8.75).max() < 0.3
    assert_continuous(target, back)


def test_a_slow_driver_dodges_an_intruder_within_its_lane(tmp_path: Path) -> None:
    # At 6 m/s, below MIN_SWERVE_SPEED, a lane change would take seconds: the swerver moves
    # over within its own lane, away from the intruder coming from the left, and is handed
    # back there.
    event, tr = staged(
        "cut_in", tmp_path, SWERVER, speed=6.0, ending_cut_in_decel=Gauss(0.0, 0.0, 0.0, 0.0)
    )
    target = tr["target"]
    assert event["collision"] is False and event["maneuver"] == "steering_only"
    # Lane 1's centre is at y = -5.25, the lane 3.5 m wide and the car 1.8 m: its right side
    # on the marking plus DODGE_OVER puts its centre 0.85 + 0.2 m right of the centre.
    after = target["y"][ONSET:]
    assert after.min() == pytest.approx(-5.25 - 1.05, abs=0.1)
    assert set(target["lane_id"][ONSET:]) == {"main_up_1"}  # it never left its lane
    assert event["recovered_time"] is not None
    assert_continuous(target)


def test_a_slow_swerve_that_is_dropped_brakes_instead(tmp_path: Path) -> None:
    # A steering-only driver at 6 m/s behind a lead that stops has no intruder to dodge:
    # it brakes, though its plan held no braking, and stops behind the lead.
    event, tr = staged("rear_end", tmp_path, SWERVER, speed=6.0, **lead_stops(6.0))
    target, hazard = tr["target"], tr["hazard"]
    assert event["collision"] is False and hazard["speed"][-1] < 0.1
    # Closing in on its standstill gap at walking pace (a driver that kept its 6 m/s hit).
    assert target["speed"][-1] < 1.0
    assert hazard["x"][-1] - target["x"][-1] - 4.5 > 0.0
    assert np.abs(target["y"][ONSET:] - target["y"][ONSET]).max() < 0.1  # no swerve


def test_a_rear_end_lead_that_stops_is_stopped_behind_or_hit(tmp_path: Path) -> None:
    stop = lead_stops(8.0)
    # An attentive driver braking up to 8 m/s^2 stops behind the lead, which stays standing.
    event, tr = staged("rear_end", tmp_path / "stops", BRAKER, **stop)
    target, hazard = tr["target"], tr["hazard"]
    assert event["collision"] is False and event["maneuver"] == "braking_only"
    assert hazard["speed"][-20:].max() < 0.1 and target["speed"][-1] < 0.5
    assert 0.0 < hazard["x"][-1] - target["x"][-1] - 4.5 < 10.0
    assert_continuous(target)
    # 1.5 s late and braking at most 3 m/s^2 it cannot stop in time: in 1.5 s at 25 m/s
    # and 25^2 / (2 x 3) m of braking it covers 142 m, the lead stands after 28 + 39 m.
    event, _ = staged("rear_end", tmp_path / "hits", LATE_WEAK, **stop)
    assert event["collision"] is True and event["collision_partner"] == "intruder"
    assert event["recovered_time"] is None  # after a contact nothing is handed back


def test_the_ssm_of_a_staged_rear_end_match_a_hand_computation(tmp_path: Path) -> None:
    event, tr = staged("rear_end", tmp_path, BRAKER)
    target, hazard = tr["target"], tr["hazard"]
    # main_up is straight along +x and both stay in lane 1: the path frame is x itself.
    assert np.allclose(target["y"][ONSET:], target["y"][ONSET], atol=1e-6)
    sl = slice(ONSET, None)
    gap = hazard["x"][sl] - target["x"][sl] - 0.5 * (target["length"][sl] + hazard["length"][sl])
    v_t = target["speed"][sl] * np.cos(target["heading"][sl])
    v_h = hazard["speed"][sl] * np.cos(hazard["heading"][sl])
    closing = v_t - v_h
    ttc = gap[closing > 0] / closing[closing > 0]
    assert event["min_ttc"] == pytest.approx(ttc.min(), rel=1e-6)
    assert event["min_thw"] == pytest.approx((gap / v_t).min(), rel=1e-6)
    assert event["max_drac"] == pytest.approx(
        (closing[closing > 0] ** 2 / (2 * gap[closing > 0])).max(), rel=1e-6
    )
    assert event["pet"] is None  # a rear-end has none


def test_v3_hazards_end_and_v2_hazards_do_not(tmp_path: Path) -> None:
    # v3: the rear-end leader brakes to a lower speed and SUMO drives it on again.
    lower = {"rear_end_stop_share": 0.0, "rear_end_end_speed": Gauss(0.4, 0.0, 0.4, 0.4)}
    _, tr = staged("rear_end", tmp_path / "v3", BRAKER, **lower)
    speed = tr["hazard"]["speed"]
    low = int(np.argmin(speed))
    assert speed[low] == pytest.approx(0.4 * 25.0, abs=1.0) and speed[low] > 5.0
    assert speed[-1] > speed[low] + 0.5  # accelerating again
    assert all(p.closed_loop for p in POPULATIONS["v3"])
    assert not any(p.closed_loop for p in POPULATIONS["v1"] + POPULATIONS["v2"])


@pytest.mark.slow
def test_a_hazard_handed_back_to_sumo_keeps_its_speed(tmp_path: Path) -> None:
    # ring_merge, seed 0: two of the first 11 events' intruders were handed to SUMO with
    # SUMO's own idea of their speed (its car-following's in the `moveToXY` steps), not the
    # one their tracks recorded: a step of 0.53 and 0.76 m/s in one 0.05 s frame. Released
    # at their own speed, no hazard's speed steps more than 0.5 m/s (10 m/s^2: harder than
    # any braking of the hazards, 9.5 at most, the friction limit 8.8 and SUMO's emergency
    # braking, 9), before its onset or after.
    config = HazardRunConfig(hazards=11, seed=0, targets=8, drivers="v3")
    simulate(HazardRun(nets.bundled("ring_merge"), config), tmp_path)
    tracks = pq.read_table(tmp_path / "tracks.parquet").to_pydict()
    steps: dict[int, list[tuple[int, float]]] = {}
    for e, f, role, v in zip(
        tracks["event_id"], tracks["frame"], tracks["role"], tracks["speed"], strict=True
    ):
        if role == "hazard":
            steps.setdefault(e, []).append((f, v))
    assert len(steps) == 11
    for rows in steps.values():
        speed = np.array([v for _, v in sorted(rows)])
        assert np.abs(np.diff(speed)).max() <= 0.5
