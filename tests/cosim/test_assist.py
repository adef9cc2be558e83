"""The emergency brake on real SUMO: a staged rear-end it avoids, tables it keeps, bad input."""

from __future__ import annotations

import json
import subprocess
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from cosim.assist import ACTUATION_DELAY, AEB_DECEL, AssistChoice, choose_assist
from cosim.drivers import DriverProfile
from cosim.hazards import Gauss, HazardParams
from cosim.lanes import lanes_table
from cosim.predict_and_record import InLoop
from cosim.rerun_recording import RerunRecording
from cosim.runner.config import HazardRunConfig
from cosim.runner.hazard_run import HazardRun
from cosim.runner.loop import simulate
from cosim.warning import WarningRule
from tests.conftest import run_cli
from tests.cosim.staged import staged_net
from tests.cosim.test_record import _summary as recording_rows

# 1.5 s late and braking at most 3 m/s^2: 23.5 m behind a lead that brakes at 4.5 m/s^2 from
# 25 m/s to a stop, it hits it at about 10 m/s.
LATE_WEAK = DriverProfile(
    "late_weak", 1.5, 0.0, 3.0, 0.0, 40.0, 5.0, 0.8, 0.4, (1.0, 0.0, 0.0, 0.0),
    grip_to_steer=True, follow_curve=True, swerve_needs_road=True, closed_loop=True,
)  # fmt: skip
TTC_3S = AssistChoice("ttc", WarningRule(1.0 / 3.0, 1))
"""A TTC assist that warns below 3 s: the lead's braking (TTC knows nothing of it) leaves a
warning at 2 s too late to avoid this one (it hits at 5 m/s instead of 10)."""
NEVER = AssistChoice("ttc", WarningRule(1e9, 1))
"""A TTC assist whose threshold no scene reaches: it never warns, never brakes."""


def staged_config() -> HazardRunConfig:
    """The staged rear-end's run: a lead braking hard to a stop, a late and weak v3 driver."""
    params = replace(
        HazardParams(),
        conflict_weights={"rear_end": 1.0},
        warmup=0.0,
        rear_end_stop_share=1.0,
        rear_end_stop_time=Gauss(10.0, 0.0, 10.0, 10.0),
        rear_end_decel=Gauss(4.5, 0.0, 4.5, 4.5),
        decel_threshold=Gauss(4.0, 0.0, 4.0, 4.0),
    )
    return HazardRunConfig(
        hazards=1, seed=1, hazard=params, drivers="v3", profiles=(LATE_WEAK,),
        target_ids=("ego",), max_time=30.0,
    )  # fmt: skip


def staged_rear_end(
    folder: Path, assist: AssistChoice | None, rrd: Path | None = None
) -> tuple[dict[str, Any], pa.Table, dict[str, Any]]:
    """The staged rear-end with `assist` (recorded to `rrd` if given): its events row, its
    tracks, its run.json."""
    folder.mkdir(parents=True, exist_ok=True)
    config = staged_config()
    net = staged_net("rear_end", folder)
    observer = None
    if rrd is not None:
        recording = RerunRecording(rrd, "staged", lanes_table(net.net_file, net.name))
        observer = InLoop(None, recording)
    simulate(HazardRun(net, config, assist), folder, observer)
    if rrd is not None:
        recording.publish()
    (event,) = pq.read_table(folder / "events.parquet").to_pylist()
    tracks = pq.read_table(folder / "tracks.parquet")
    return event, tracks, json.loads((folder / "run.json").read_text())


def target_track(tracks: pa.Table) -> dict[str, np.ndarray]:
    rows = tracks.filter(pa.compute.equal(tracks["role"], "target")).sort_by("frame")
    return {c: rows[c].to_numpy() for c in ("frame", "t", "speed", "accel")}


def test_the_ttc_assist_avoids_a_staged_rear_end_that_collides_without_it(tmp_path: Path) -> None:
    without, _, run_none = staged_rear_end(tmp_path / "none", None)
    assert without["collision"] is True and without["collision_partner"] == "intruder"
    assert without["assist_warning_time"] is None and without["assist_brake_time"] is None
    assert run_none["summary"]["assist"] == {}

    event, tracks, run = staged_rear_end(tmp_path / "ttc", TTC_3S, tmp_path / "ttc.rrd")
    assert event["collision"] is False
    warned, braked = event["assist_warning_time"], event["assist_brake_time"]
    # The brake comes on one actuation delay after the warning (and acts on SUMO's next step).
    assert braked == pytest.approx(warned + ACTUATION_DELAY, abs=1e-6)
    # Before the driver's own reaction at 1.5 s, and the warning within the event's window.
    assert -2.0 <= warned < 1.5
    target = target_track(tracks)
    after = target["t"] >= braked + 1.0
    # Ramped to 0.8 g, never beyond it (the driver brakes at most 3 m/s^2 of its own).
    assert target["accel"].min() >= -AEB_DECEL - 1e-6
    assert target["accel"][after].min() < -0.9 * AEB_DECEL or target["speed"][after].min() < 0.5
    assist = run["summary"]["assist"]
    assert assist["assist"] == "ttc" and assist["brakings"] >= 1 and assist["warnings"] >= 1
    assert assist["max_decel"] == pytest.approx(AEB_DECEL)
    # The viewer shows the brake beside the target's risk, and when it came on.
    rows = recording_rows(tmp_path / "ttc.rrd")
    assert rows["/risk/ego/assist_brake"]["temporal"] > 0
    assert rows["/events"]["temporal"] >= 5  # trigger, onset, warning raised, brake on, finish


def test_an_assist_that_never_warns_changes_no_table(tmp_path: Path) -> None:
    _, plain, _ = staged_rear_end(tmp_path / "none", None)
    never_event, never, run = staged_rear_end(tmp_path / "never", NEVER)
    for name in ("events.parquet", "tracks.parquet"):
        a = pq.read_table(tmp_path / "none" / name)
        b = pq.read_table(tmp_path / "never" / name)
        assert a.equals(b), name
    assert never_event["assist_brake_time"] is None
    assert run["summary"]["assist"]["brakings"] == 0
    assert plain.num_rows == never.num_rows


def test_the_same_seed_and_assist_give_the_same_tables(tmp_path: Path) -> None:
    choice = choose_assist("ttc")
    assert choice is not None and choice.name == "ttc"
    staged_rear_end(tmp_path / "a", choice)
    staged_rear_end(tmp_path / "b", choice)
    for name in ("events.parquet", "tracks.parquet"):
        assert pq.read_table(tmp_path / "a" / name).equals(pq.read_table(tmp_path / "b" / name))


@pytest.mark.parametrize(
    ("assist", "says"),
    [("bogus", "unknown assist 'bogus'"), ("BROKEN", "--assist: ")],
)
def test_a_bad_assist_is_a_one_line_error_before_anything_runs(
    assist: str, says: str, tmp_path: Path
) -> None:
    if assist == "BROKEN":
        assist = broken_checkpoint(tmp_path)
    out = tmp_path / "run"
    proc = run_cli(
        "run", "--net", "ring_merge", "--hazards", "1", "--predictor", "none",
        "--assist", assist, "--out", str(out),
    )  # fmt: skip
    assert_one_line_error(proc, says, out)


def broken_checkpoint(folder: Path) -> str:
    """A checkpoint file that cannot load (not JSON)."""
    broken = folder / "broken.json"
    broken.write_text("{not json")
    return str(broken)


def assert_one_line_error(proc: subprocess.CompletedProcess[str], says: str, out: Path) -> None:
    """`proc` failed as a usage error in one line that `says`, and made no `out`."""
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and says in lines[0], proc.stderr
    assert not out.exists()
