"""tools.realism measures what the tracks hold: a staged v3 cut-in, measured by hand beside it."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from cosim.events import STEER_START_SPEED
from cosim.hazards import Gauss
from tests.cosim.test_closed_loop import BRAKER, staged
from tools.realism_measures import FAST_AHEAD, START_UP, measure, standing_elsewhere, targets


def test_the_measures_of_a_staged_cut_in(tmp_path: Path) -> None:
    event, tr = staged("cut_in", tmp_path, BRAKER, ending_cut_in_decel=Gauss(0.0, 0.0, 0.0, 0.0))
    (m,) = measure(tmp_path)
    target, hazard = tr["target"], tr["hazard"]
    assert m.event_id == event["event_id"] and m.collision is False
    assert m.onset_speed == target["speed"][100] and m.speed_5s == target["speed"][199]
    assert m.speed_drop == pytest.approx(target["speed"][100] - target["speed"][199])
    assert m.peak_decel == pytest.approx(-target["accel"][100:].min())
    # The target never left its lane: the lateral displacement is what it wandered in it.
    assert m.lateral_displacement < 0.3
    # The vehicle ahead of it at +5 s is the intruder, in its lane.
    gap = hazard["x"][199] - target["x"][199] - 4.5
    assert m.ahead_gap_5s == pytest.approx(gap, abs=1e-6)
    assert m.ahead_speed_5s == pytest.approx(hazard["speed"][199], rel=1e-6)
    assert m.recovered_time == event["recovered_time"] and m.min_ttc == event["min_ttc"]
    # The stimulus: the intruder moving over towards the target's lane (y = -5.25 on the
    # staged highway_merge), from where it first did so faster than 0.2 m/s up to the onset.
    toward = -np.diff(hazard["y"][:101]) / 0.05  # the intruder comes from the left (higher y)
    moving = toward > STEER_START_SPEED
    lead = 0
    while moving[-1 - lead]:
        lead += 1
    assert lead > 0 and m.stimulus_lead == pytest.approx(lead * 0.05)
    # Braking starts after the onset: dated where the deceleration first holds 1 m/s^2,
    # timed from the stimulus.
    first = int(np.flatnonzero(target["accel"][100:] <= -1.0)[0])
    assert m.brake_reaction == pytest.approx(first * 0.05 + m.stimulus_lead)
    t = targets([m])
    assert (t.non_collision, t.handed_back) == (1, 1)
    assert t.fast_ahead == int(hazard["speed"][199] >= FAST_AHEAD) == t.fast_ahead_kept_half
    assert pq.read_table(tmp_path / "events.parquet").num_rows == 1


def test_a_target_waiting_behind_a_queue_that_just_set_off_stands_behind_it(
    tmp_path: Path,
) -> None:
    _, tr = staged("cut_in", tmp_path, BRAKER, ending_cut_in_decel=Gauss(0.0, 0.0, 0.0, 0.0))
    (m,) = measure(tmp_path)
    # The intruder kept its speed: the lowest it drove over the last START_UP s is its own.
    recent = tr["hazard"]["speed"][199 - round(START_UP / 0.05) :]
    assert m.ahead_slowest_recent == pytest.approx(recent.min(), rel=1e-6)
    # Standing at +5 s 2 m behind a vehicle pulling away at 2.4 m/s: a queue setting off
    # if that vehicle stood within the last START_UP s, else a stop for nothing.
    waiting = replace(m, speed_5s=0.0, ahead_speed_5s=2.4, ahead_gap_5s=2.0)
    assert standing_elsewhere([replace(waiting, ahead_slowest_recent=0.0)]) == []
    assert standing_elsewhere([replace(waiting, ahead_slowest_recent=2.4)]) == [
        replace(waiting, ahead_slowest_recent=2.4)
    ]
