"""Driver populations on real SUMO: the choice is checked, v1 is unchanged, v2's plans happen."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from cosim import dataset
from cosim.drivers import DEFAULT_DRIVERS, POPULATIONS, DriverProfile, population
from cosim.hazards import HazardParams
from cosim.scenario import HazardRunConfig, HazardRunner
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
    HazardRunner(staged_net(conflict, folder), config, folder).run()
    (event,) = pq.read_table(folder / "events.parquet").to_pylist()
    return event, pq.read_table(folder / "tracks.parquet")


def test_population_names_are_checked() -> None:
    assert DEFAULT_DRIVERS == "v2" and set(POPULATIONS) == {"v1", "v2"}
    assert population("v1") is POPULATIONS["v1"]
    with pytest.raises(ValueError, match="unknown driver population 'v3': use v1 or v2"):
        population("v3")
    with pytest.raises(ValueError, match="unknown driver population"):
        HazardRunConfig(drivers="v3")
    assert HazardRunConfig().profiles == POPULATIONS["v2"]
    assert HazardRunConfig(drivers="v1").profiles == POPULATIONS["v1"]


def test_cli_refuses_an_unknown_population(tmp_path: Path) -> None:
    run = run_cli("run", "--net", "ring_merge", "--hazards", "1", "--drivers", "v3",
                  "--predictor", "none", "--out", str(tmp_path / "run"))  # fmt: skip
    assert run.returncode == 2 and "unknown --drivers 'v3': use v1 or v2" in run.stderr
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
    manifest = dataset.build(out, ["ring_merge"], 2, 1, 0, 2, drivers="v1")
    assert manifest["drivers"] == "v1"
    shards = manifest["shards"]
    assert isinstance(shards, list) and shards[0]["drivers"] == "v1"
    assert dataset.shard_drivers(out / "shard_0000") == "v1"
    # Finishing it with the same population keeps the shard; another population is refused.
    before = (out / "shard_0000" / "events.parquet").stat().st_mtime_ns
    dataset.build(out, ["ring_merge"], 2, 1, 0, 2, drivers="v1")
    assert (out / "shard_0000" / "events.parquet").stat().st_mtime_ns == before
    with pytest.raises(dataset.DatasetError, match="made with --drivers v1, not v2"):
        dataset.build(out, ["ring_merge"], 2, 1, 0, 2, drivers="v2")
    assert (out / "shard_0000" / "events.parquet").stat().st_mtime_ns == before
    # A shard from before populations had names (no `drivers` in its run.json) is v1's.
    run_json = out / "shard_0000" / "run.json"
    doc = json.loads(run_json.read_text())
    del doc["config"]["drivers"]
    run_json.write_text(json.dumps(doc))
    checksums = json.loads((out / "shard_0000" / dataset.CHECKSUMS).read_text())
    checksums["run.json"] = dataset.sha256(run_json)
    (out / "shard_0000" / dataset.CHECKSUMS).write_text(json.dumps(checksums))
    assert dataset.shard_drivers(out / "shard_0000") == "v1"
    with pytest.raises(dataset.DatasetError, match="made with --drivers v1"):
        dataset.build(out, ["ring_merge"], 2, 1, 0, 2)
