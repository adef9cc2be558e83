"""Driver populations on real SUMO: the choice is checked, v1 is unchanged, v2's plans happen.

v3's closed-loop drivers: tests/cosim/test_closed_loop.py."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from cosim import dataset
from cosim.drivers import (
    DEFAULT_DRIVERS,
    POPULATIONS,
    BicycleState,
    DriverProfile,
    EvasiveDriver,
    ReactionPlan,
    draw_plan,
    population,
)
from cosim.hazards import HazardParams
from cosim.nets import bundled
from cosim.roads import Path2D, RoadMap
from cosim.runner.config import HazardRunConfig
from cosim.runner.hazard_run import HazardRun
from cosim.runner.loop import simulate
from predictor.contract.files import file_sha256
from predictor.contract.manifest import CHECKSUMS
from tests.conftest import run_cli
from tests.cosim.staged import staged_net

V1_STAGED = {
    # (conflict, seed): (profile, maneuver, reaction time, tracks rows, sum of the tracks' x),
    # as the code that made the shipped dataset (main at 5295592) records them.
    ("rear_end", 1): ("cautious", "braking_then_steering", 0.9, 400, 133794.58473354956),
    ("cut_in", 2): ("late", "braking_then_steering", 1.5, 400, 137813.3622942843),
    ("merge", 3): ("attentive", "braking_then_steering", 0.5, 400, 663745.27500087),
}


def staged(
    conflict: str, seed: int, folder: Path, drivers: str, profiles: tuple[DriverProfile, ...] = ()
) -> tuple[dict[str, object], pq.Table]:
    folder.mkdir(exist_ok=True)
    params = replace(HazardParams(), conflict_weights={conflict: 1.0}, warmup=0.0)
    config = HazardRunConfig(
        hazards=1, seed=seed, hazard=params, drivers=drivers, profiles=profiles,
        target_ids=("ego",), max_time=30.0,
    )  # fmt: skip
    simulate(HazardRun(staged_net(conflict, folder), config), folder)
    (event,) = pq.read_table(folder / "events.parquet").to_pylist()
    return event, pq.read_table(folder / "tracks.parquet")


def test_population_names_are_checked() -> None:
    assert DEFAULT_DRIVERS == "v3" and set(POPULATIONS) == {"v1", "v2", "v3"}
    assert population("v1") is POPULATIONS["v1"]
    with pytest.raises(ValueError, match="unknown driver population 'v4': use v1, v2 or v3"):
        population("v4")
    with pytest.raises(ValueError, match="unknown driver population"):
        HazardRunConfig(drivers="v4")
    assert HazardRunConfig().profiles == POPULATIONS["v3"]
    assert HazardRunConfig(drivers="v1").profiles == POPULATIONS["v1"]


def test_cli_refuses_an_unknown_population(tmp_path: Path) -> None:
    run = run_cli("run", "--net", "ring_merge", "--hazards", "1", "--drivers", "v4",
                  "--predictor", "none", "--out", str(tmp_path / "run"))  # fmt: skip
    assert run.returncode == 2
    # One line, naming the populations there are.
    assert run.stderr.strip().splitlines() == ["error: unknown --drivers 'v4': use v1, v2 or v3"]
    assert not (tmp_path / "run").exists()
    ds = run_cli("dataset", "--out", str(tmp_path / "ds"), "--events", "1", "--drivers", "v0")
    assert ds.returncode == 2 and "unknown --drivers 'v0'" in ds.stderr


@pytest.mark.parametrize(("conflict", "seed"), list(V1_STAGED))
def test_v1_records_what_the_shipped_dataset_was_made_with(
    conflict: str, seed: int, tmp_path: Path
) -> None:
    event, tracks = staged(conflict, seed, tmp_path, "v1")
    profile, maneuver, reaction, rows, x_sum = V1_STAGED[conflict, seed]
    assert (event["driver_profile"], event["maneuver"]) == (profile, maneuver)
    assert event["reaction_time"] == reaction and tracks.num_rows == rows
    assert float(sum(tracks["x"].to_pylist())) == x_sum  # every float as it was
    assert json.loads((tmp_path / "run.json").read_text())["config"]["drivers"] == "v1"


BRAKE_THEN_STEER = DriverProfile(
    "brake_then_steer", 0.5, 0.0, 9.0, 0.0, 40.0, 5.0, 0.8, 0.4, (0.0, 0.0, 1.0, 0.0)
)
"""Brakes at the friction limit, then swerves: without easing off the brake it cannot steer."""


def test_v2_driver_steers_after_braking_hard(tmp_path: Path) -> None:
    v2 = replace(BRAKE_THEN_STEER, grip_to_steer=True)
    event, _ = staged("cut_in", 1, tmp_path / "v2", "v2", (v2,))
    assert event["collision"] is False and event["reaction_time"] == pytest.approx(0.5, abs=0.06)
    assert event["maneuver"] == "braking_then_steering"
    # The same plan with v1's execution: braking keeps all the friction, no swerve registers.
    event, _ = staged("cut_in", 1, tmp_path / "v1", "v1", (BRAKE_THEN_STEER,))
    assert event["maneuver"] == "braking_only"


def test_dataset_records_its_population_and_refuses_to_mix(tmp_path: Path) -> None:
    out = tmp_path / "ds"
    v1 = dataset.DatasetConfig(("ring_merge",), 2, events_per_shard=2, drivers="v1")
    manifest = dataset.build(v1, out, workers=1)
    assert manifest["drivers"] == "v1"
    shards = manifest["shards"]
    assert isinstance(shards, list) and shards[0]["drivers"] == "v1"
    assert dataset.shard_drivers(out / "shard_0000") == "v1"
    # Finishing it with the same population keeps the shard; another population is refused.
    before = (out / "shard_0000" / "events.parquet").stat().st_mtime_ns
    dataset.build(v1, out, workers=1)
    assert (out / "shard_0000" / "events.parquet").stat().st_mtime_ns == before
    with pytest.raises(dataset.DatasetError, match="made with --drivers v1, not v2"):
        dataset.build(replace(v1, drivers="v2"), out, workers=1)
    assert (out / "shard_0000" / "events.parquet").stat().st_mtime_ns == before
    # A shard from before populations had names (no `drivers` in its run.json) is v1's.
    run_json = out / "shard_0000" / "run.json"
    doc = json.loads(run_json.read_text())
    del doc["config"]["drivers"]
    run_json.write_text(json.dumps(doc))
    checksums = json.loads((out / "shard_0000" / CHECKSUMS).read_text())
    checksums["run.json"] = file_sha256(run_json)
    (out / "shard_0000" / CHECKSUMS).write_text(json.dumps(checksums))
    assert dataset.shard_drivers(out / "shard_0000") == "v1"
    with pytest.raises(dataset.DatasetError, match="made with --drivers v1"):
        dataset.build(dataset.DatasetConfig(("ring_merge",), 2, events_per_shard=2), out)


def offset_after_a_bend(follow_curve: bool, steer_side: int) -> float:
    """Lateral offset (m, + left) from a 250 m-radius left bend after 6 s at 25 m/s.

    The bend needs 2.5 m/s^2 of lateral acceleration; the driver accepts 2.0 for a swerve.
    steer_side -1: a swerve one lane (3.5 m) to the right, the outside of the bend; 0: no
    swerve, the driver keeps to the lane.
    """
    radius, speed = 250.0, 25.0
    angle = np.linspace(0.0, 1.5, 400)  # rad of the arc: 375 m, more than 6 s of driving
    path = Path2D(np.stack([radius * np.sin(angle), radius * (1 - np.cos(angle))], axis=1))
    profile = replace(
        DriverProfile("bend", 0.5, 0.0, 6.0, 0.0, 20.0, 2.0, 0.4, 0.8, (0.0, 1.0, 0.0, 0.0)),
        follow_curve=follow_curve,
    )
    steer = 0.5 if steer_side else math.inf
    plan = ReactionPlan("steering_only", 0.5, 6.0, math.inf, steer, steer_side)
    state = BicycleState(x=0.0, y=0.0, heading=0.0, speed=speed)
    driver = EvasiveDriver(profile, plan, state, path, 3.5, 2.7, onset_in=0.0)
    for _ in range(120):
        driver.step(0.05)
    assert state.speed == speed  # neither braked
    return path.project(state.x, state.y)[1]


def test_a_swerve_on_a_bend_keeps_to_the_road_with_follow_curve() -> None:
    # v2 (follow_curve): the accepted lateral acceleration is the swerve's, on top of the
    # bend's; the car ends in the next lane, or in its own.
    assert offset_after_a_bend(True, -1) == pytest.approx(-3.5, abs=0.3)
    assert offset_after_a_bend(True, 0) == pytest.approx(0.0, abs=0.1)
    # v1: the cap is the whole lateral acceleration, 0.5 m/s^2 short of the bend's: the car
    # runs wide, off a two-lane road, swerving or not.
    assert offset_after_a_bend(False, -1) < -3.5 - 2.0
    assert offset_after_a_bend(False, 0) < -2.0
    assert all(p.follow_curve for p in POPULATIONS["v2"])
    assert not any(p.follow_curve for p in POPULATIONS["v1"])


def test_an_acceleration_lane_that_ends_is_no_room_to_swerve_into() -> None:
    # rural_merge's on-ramp runs beside the main lanes as lane 0 of `main_acc` (246.7 m), which
    # ends with the edge, on a bend; lane 1 leads on into `main_down`.
    road = RoadMap(bundled("rural_merge").net_file)
    path = road.path_ahead("main_acc_1", ["main_acc", "main_down"])
    width = road.lanes["main_acc_1"].width
    ahead = [0.0, 100.0, 240.0, 255.0, 270.0]
    # One lane to the right of the path: on the ramp lane while it lasts, then off the road.
    right = np.array([path.point_at(s, -width) for s in ahead])
    assert road.on_road(right).tolist() == [True, True, True, False, False]
    assert road.on_road(np.array([path.point_at(s) for s in ahead])).all()
    assert all(p.swerve_needs_road for p in POPULATIONS["v2"])
    assert not any(p.swerve_needs_road for p in POPULATIONS["v1"])


def test_a_reaction_from_the_stimulus_is_that_much_earlier_after_the_onset() -> None:
    """v3 times its reactions from the hazard's first visible action, no earlier than the onset."""
    base = DriverProfile("p", 1.2, 0.0, 6.0, 0.0, 30.0, 5.0, 0.7, 0.5, (0.0, 0.0, 1.0, 0.0))
    stimulus = replace(base, reaction_from_stimulus=True)
    assert all(p.reaction_from_stimulus for p in POPULATIONS["v3"])
    assert not any(p.reaction_from_stimulus for v in ("v1", "v2") for p in POPULATIONS[v])

    def plan(profile: DriverProfile, lead: float) -> ReactionPlan:
        return draw_plan(profile, np.random.default_rng(7), 1, stimulus_lead=lead)

    onset = plan(base, 0.6)  # a profile timed from the onset ignores the lead
    assert (onset.reaction_time, onset.brake_start) == (1.2, 1.2)
    early = plan(stimulus, 0.6)
    assert early.reaction_time == pytest.approx(0.6) and early.brake_start == early.reaction_time
    assert early.steer_start == pytest.approx(onset.steer_start - 0.6)
    assert early.maneuver == onset.maneuver and early.brake_decel == onset.brake_decel
    late = plan(stimulus, 1.5)  # a stimulus longer ago than the reaction: it acts at the onset
    assert late.reaction_time == 0.0 and late.steer_start == pytest.approx(onset.steer_start - 1.5)
