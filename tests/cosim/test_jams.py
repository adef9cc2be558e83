"""Jams SUMO would leave for ever with teleports off are cleared; waiting vehicles are not.

Real SUMO on the bundled networks, staged: on `ring_merge` a vehicle halts for good on the
off-ramp (held by `setSpeed(0)`; in the soak, SUMO's own lane-change deadlock held two
vehicles before it, which a short staged run does not reproduce) with the off-ramp traffic
queued behind it; on `urban_intersection` vehicles wait at a red light longer than
`JAM_TIMEOUT`.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import libsumo

from cosim import nets
from cosim.hazards import HazardParams
from cosim.runner.clearing import GREEN_GRACE, JAM_TIMEOUT
from cosim.runner.config import HazardRunConfig
from cosim.runner.hazard_run import HazardRun
from cosim.runner.loop import simulate
from cosim.runner.observer import RunView
from cosim.simulation import Frame
from tests.cosim.staged import with_vehicles

VTYPE = (
    '<vType id="staged" vClass="passenger" length="4.5" width="1.8" maxSpeed="25" accel="2.6" '
    'decel="4.5" emergencyDecel="9" sigma="0" tau="1.0" speedFactor="1" lcSpeedGain="0" '
    'lcKeepRight="0"/>'
)
STOP = 140.0
"""s: the blocker's planned stop; the followers have halted `JAM_TIMEOUT` s when it ends."""


class Stager:
    """Holds vehicles still with `setSpeed(0)` while it watches what leaves the network.

    An observer that stages: the run's view is read-only, so it holds the vehicles through
    libsumo itself (the run's backend, one SUMO per process).

    Attributes:
        held: vehicle id -> until when (s) it is held (inf: for good).
        seen: vehicle id -> (first, last) time (s) it was in a frame.
        arrived: vehicles that left by the end of their route.
        removed: vehicles the runner took off the network.
        halted: vehicle id -> seconds it spent below 0.1 m/s, in frames.
    """

    def __init__(self, held: dict[str, float]) -> None:
        self.held = held
        self.seen: dict[str, tuple[float, float]] = {}
        self.arrived: set[str] = set()
        self.removed: set[str] = set()
        self.halted: dict[str, float] = {}

    def step(self, run: RunView, frame: Frame) -> None:
        api = libsumo
        # SUMO lists a vehicle removed by TraCI as arrived, in the step after its removal.
        self.arrived.update(set(api.simulation.getArrivedIDList()) - self.removed)
        self.removed |= run.removed
        for i, vid in enumerate(frame.vehicle_id):
            self.seen[vid] = (self.seen.get(vid, (frame.time, 0.0))[0], frame.time)
            if frame.speed[i] < 0.1:
                self.halted[vid] = self.halted.get(vid, 0.0) + 0.05
        for vid, until in list(self.held.items()):
            if vid in frame.vehicle_id and vid not in run.removed:
                api.vehicle.setSpeed(vid, 0.0 if frame.time < until else -1.0)
                if frame.time >= until:
                    del self.held[vid]

    def event(self, run: RunView, kind: str, event: Any, frame: Frame) -> None:
        pass

    def close(self, run: RunView) -> dict[str, Any]:
        return {}


def _run(net: nets.NetSpec, out: Path, stager: Stager, max_time: float) -> Any:
    config = HazardRunConfig(
        hazards=1, targets=0, seed=1, max_time=max_time, hazard=replace(HazardParams(), warmup=0.0)
    )
    return simulate(HazardRun(net, config), out, observer=stager)


def test_a_vehicle_stuck_before_the_off_ramp_is_removed_and_its_queue_drives_on(
    tmp_path: Path,
) -> None:
    # The blocker first waits at a planned stop (left alone) while the off-ramp traffic queues
    # behind it on the one-lane off-ramp; when the stop ends it stays where it is.
    vehicles = f"""
    <route id="exit" edges="ring_1 ring_dec off_ramp"/>
    <vehicle id="blocker" type="staged" depart="0" departPos="300" departSpeed="0">
        <route edges="off_ramp"/>
        <stop lane="off_ramp_0" startPos="290" endPos="305" duration="{STOP:g}"/>
    </vehicle>
    <flow id="exit" type="staged" route="exit" begin="0" end="30" period="3" departLane="0"
        departSpeed="max"/>
"""
    net = with_vehicles("ring_merge", tmp_path / "stuck.rou.xml", vehicles, VTYPE)
    stager = Stager({"blocker": float("inf")})
    summary = _run(net, tmp_path, stager, max_time=STOP + JAM_TIMEOUT + 60.0)

    followers = sorted(v for v in stager.seen if v.startswith("exit"))
    queued = [v for v in followers if stager.halted.get(v, 0.0) >= JAM_TIMEOUT]
    assert queued, "nothing queued behind the blocker long enough to be a candidate itself"
    # The blocker stood through its stop (a stop is no jam: its wait starts again), then was
    # removed at most JAM_TIMEOUT after the stop ended.
    last = stager.seen["blocker"][1]
    assert STOP < last <= STOP + JAM_TIMEOUT + 0.1, last
    assert stager.removed == {"blocker"} and summary.jam_removed == 1
    # Its queue, which had halted as long, was not removed with it: every follower left by
    # the end of its route.
    assert set(followers) <= stager.arrived, sorted(set(followers) - stager.arrived)


def test_vehicles_waiting_at_a_long_red_light_are_left_alone(tmp_path: Path) -> None:
    # west_in has its green last in the 120 s cycle (90-115 s): from 0 s its red lasts 90 s.
    # A truck at the head: at 1 m/s^2 it is still below 0.1 m/s in the step the light turns
    # green, and must not be taken for stuck then (it was, when only a red light held).
    vehicles = """
    <vType id="truck" vClass="truck" length="16.5" width="2.55" maxSpeed="25" accel="1.0"
        decel="4.0" emergencyDecel="7" sigma="0" tau="1.2" lcSpeedGain="0" lcKeepRight="0"/>
    <route id="west_east" edges="west_in east_out"/>
    <vehicle id="first" type="truck" route="west_east" depart="0" departLane="0"
        departPos="100" departSpeed="max"/>
    <vehicle id="second" type="staged" route="west_east" depart="2" departLane="0"
        departPos="80" departSpeed="max"/>
"""
    net = with_vehicles("urban_intersection", tmp_path / "red.rou.xml", vehicles, VTYPE)
    stager = Stager({})
    summary = _run(net, tmp_path, stager, max_time=140.0)

    assert stager.halted["first"] >= JAM_TIMEOUT  # at the head of its lane, at a red light
    assert stager.halted["second"] >= JAM_TIMEOUT  # queued behind it
    assert summary.jam_removed == 0 and not stager.removed
    assert stager.arrived == {"first", "second"}


def test_a_vehicle_that_halts_through_green_lights_is_removed(tmp_path: Path) -> None:
    # The shard-23 stall: a car at the head of its lane before a light that never moves off
    # (SUMO's: one waiting for a lane change it cannot make; here held by `setSpeed(0)`, 8.6 m
    # before the stop line). The
    # looks a minute apart all fell in west_in's red phase of its 120 s cycle (green 90-115 s).
    vehicles = """
    <route id="west_east" edges="west_in east_out"/>
    <vehicle id="stuck" type="staged" route="west_east" depart="0" departLane="0"
        departPos="225" departSpeed="0"/>
"""
    net = with_vehicles("urban_intersection", tmp_path / "green.rou.xml", vehicles, VTYPE)
    stager = Stager({"stuck": float("inf")})
    summary = _run(net, tmp_path, stager, max_time=400.0)

    # Removed within the first green after it was overdue, plus the grace: 90 + 2 x 10 s.
    assert stager.removed == {"stuck"} and summary.jam_removed == 1
    assert 90.0 < stager.seen["stuck"][1] <= 90.0 + 2 * GREEN_GRACE + 0.1, stager.seen["stuck"]
