"""The paired benefit on real SUMO: one replayed state, every assist; its table; bad input."""

from __future__ import annotations

import json
import math
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from cosim.assist import AssistChoice, choose_assist
from cosim.benefit import NO_ASSIST, FreeDriving, Outcome, PairedRun, _track_deviation
from cosim.benefit_table import benefit_table, pair
from cosim.runner.hazard_run import HazardRun
from cosim.runner.loop import simulate
from tests.conftest import run_cli
from tests.cosim.staged import staged_net
from tests.cosim.test_assist import (
    NEVER,
    TTC_3S,
    assert_one_line_error,
    broken_checkpoint,
    staged_config,
)


def paired(folder: Path, assists: dict[str, AssistChoice | None]) -> dict[str, Outcome]:
    """The staged rear-end, paired over `assists`: each assist's outcome."""
    folder.mkdir(parents=True, exist_ok=True)
    run = PairedRun(staged_net("rear_end", folder), staged_config(), assists)
    simulate(run, folder)
    assert len({o.event_id for o in run.paired.outcomes}) == 1
    return {o.assist: o for o in run.paired.outcomes}


def test_the_same_replayed_state_collides_without_an_assist_and_not_with_ttc(
    tmp_path: Path,
) -> None:
    got = paired(tmp_path / "p", {NO_ASSIST: None, "ttc": TTC_3S})
    none, ttc = got[NO_ASSIST], got["ttc"]
    assert none.recorded and ttc.recorded
    # The replay without an assist is the original run, to the bit.
    assert none.pairing_deviation == 0.0
    assert none.collision and none.rel_speed is not None and none.rel_speed > 5.0
    assert none.cost is not None and none.cost > 99.0  # the base cost, plus the energies
    assert none.warning_time is None and none.brake_time is None
    assert not ttc.collision and ttc.cost is None
    assert ttc.brake_time is not None and ttc.braking_seconds > 1.0
    # The original run recorded what the replay without an assist lived.
    (row,) = pq.read_table(tmp_path / "p" / "events.parquet").to_pylist()
    assert row["collision"] and row["collision_time"] == none.collision_time
    assert row["assist_brake_time"] is None  # no assist acts on the original run


def test_an_assist_that_never_triggers_changes_no_table(tmp_path: Path) -> None:
    got = paired(tmp_path / "p", {NO_ASSIST: None, "never": NEVER})
    never, none = got["never"], got[NO_ASSIST]
    same = {k: v for k, v in vars(never).items() if k not in ("assist", "pairing_deviation")}
    assert same == {k: v for k, v in vars(none).items() if k in same}
    # The paired run's own tables are those of the plain run without an assist.
    plain = tmp_path / "plain"
    plain.mkdir()
    simulate(HazardRun(staged_net("rear_end", plain), staged_config()), plain)
    for name in ("events.parquet", "tracks.parquet"):
        assert pq.read_table(tmp_path / "p" / name).equals(pq.read_table(plain / name)), name


def test_the_pairing_check_sees_any_difference() -> None:
    a = {
        "frame": np.arange(3), "vehicle_id": ["a", "b", "c"],
        **{c: np.zeros(3) for c in ("x", "y", "heading", "speed", "accel")},
    }  # fmt: skip
    assert _track_deviation(a, dict(a)) == 0.0
    assert _track_deviation(a, {**a, "y": np.array([0.0, 1e-9, 0.0])}) == pytest.approx(1e-9)
    assert _track_deviation(a, {**a, "vehicle_id": ["a", "c", "b"]}) == math.inf


def outcome(event: int, assist: str, t: float | None, braked: bool) -> Outcome:
    hit = t is not None
    return Outcome(
        event, "n", 0, assist, "rear_end", True, hit, t, 10.0 if hit else None,
        500.0 if hit else None, None, 0.5 if braked else None, 0.0, 7.0,
    )  # fmt: skip


def test_the_table_counts_paired_events() -> None:
    # 4 events: none hits in 0 (at 0.5 s), 1 (1.5 s) and 2 (4 s); the assist avoids 1 and 2,
    # and brakes needlessly in 3 (no collision without it).
    times = {NO_ASSIST: [0.5, 1.5, 4.0, None], "a": [0.5, None, None, None]}
    braked = {NO_ASSIST: [False] * 4, "a": [True, True, True, True]}
    outcomes = [
        outcome(e, a, times[a][e], braked[a][e]) for a in (NO_ASSIST, "a") for e in range(4)
    ]
    free = {"a": FreeDriving(brakings=2, warnings=2, target_hours=0.5)}
    table = benefit_table(pair(outcomes, [NO_ASSIST, "a"]), free)
    m = table["metrics"]
    assert table["events"] == 4
    assert m["collisions"][NO_ASSIST][0] == 750.0 and m["collisions"]["a"][0] == 250.0
    assert m["collisions_1s"][NO_ASSIST][0] == 250.0 and m["collisions_2s"][NO_ASSIST][0] == 500.0
    assert m["avoided"]["a"][0] == 500.0 and m["caused"]["a"][0] == 0.0
    assert m["unnecessary_per_event"]["a"][0] == 0.25
    assert m["brakings_outside_per_hour"]["a"][0] == 4.0
    hours = 0.5 + 4 * 7.0 / 3600.0
    assert m["unnecessary_per_hour"]["a"][0] == pytest.approx((1 + 2) / hours, rel=1e-5)
    assert m["cost"][NO_ASSIST][0] == 375_000.0
    for key in ("collisions", "avoided", "unnecessary_per_event", "brakings_outside_per_hour"):
        value, lo, hi = m[key]["a"]
        assert lo <= value <= hi
    assert m["rel_speed_mean"]["a"][0] == 10.0
    # Without its shadow an assist's brakings per hour are not measured, not made up.
    unshadowed = benefit_table(pair(outcomes, [NO_ASSIST, "a"]), {})["metrics"]
    assert unshadowed["unnecessary_per_hour"]["a"] == [None, None, None]
    assert unshadowed["brakings_outside_per_hour"]["a"] == [None, None, None]


def test_the_same_seed_and_assists_give_the_same_tables(tmp_path: Path) -> None:
    assists = {NO_ASSIST: None, "ttc": TTC_3S}
    runs = [paired(tmp_path / name, assists) for name in ("a", "b")]
    # As JSON: NaN (no pairing check but for none) is then equal to itself.
    assert [json.dumps([asdict(o) for o in r.values()]) for r in runs] == [
        json.dumps([asdict(o) for o in runs[0].values()])
    ] * 2
    tables = [benefit_table(pair(list(r.values()), list(assists)), {}) for r in runs]
    assert tables[0] == tables[1]
    for name in ("events.parquet", "tracks.parquet"):
        assert pq.read_table(tmp_path / "a" / name).equals(pq.read_table(tmp_path / "b" / name))


@pytest.mark.slow
def test_the_benefit_command_writes_its_tables_and_keeps_a_finished_shard(
    tmp_path: Path,
) -> None:
    out = tmp_path / "b"
    args = ("benefit", "--net", "ring_merge", "--hazards", "1", "--assists", "ttc",
            "--out", str(out))  # fmt: skip
    proc = run_cli(*args)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((out / "benefit.json").read_text())
    assert doc["assists"] == [NO_ASSIST, "ttc"]  # none is always measured
    table = doc["tables"]["ring_merge"]
    assert table["events"] == 1 and set(table["metrics"]["collisions"]) == {NO_ASSIST, "ttc"}
    assert table["free_driving_hours"]["ttc"] > 0.0
    assert "| collisions per 1,000 events |" in (out / "benefit.md").read_text()
    shard = out / "ring_merge_0" / "paired.json"
    before = shard.stat().st_mtime_ns
    again = run_cli(*args)  # the finished shard is kept, the tables written again
    assert again.returncode == 0, again.stderr
    assert shard.stat().st_mtime_ns == before
    redone = json.loads((out / "benefit.json").read_text())["tables"]["ring_merge"]
    assert redone["metrics"] == table["metrics"]


@pytest.mark.parametrize(
    ("assist", "says"),
    [("bogus", "unknown assist 'bogus'"), ("BROKEN", "--assists ")],
)
def test_a_bad_assist_is_a_one_line_error_before_anything_runs(
    assist: str, says: str, tmp_path: Path
) -> None:
    if assist == "BROKEN":
        assist = broken_checkpoint(tmp_path)
    out = tmp_path / "benefit"
    proc = run_cli("benefit", "--net", "ring_merge", "--hazards", "1", "--assists",
                   f"none,{assist}", "--out", str(out))  # fmt: skip
    assert_one_line_error(proc, says, out)


def test_an_assist_may_carry_its_own_rule() -> None:
    choice = choose_assist("ttc@0.5/3")
    assert choice is not None and choice.name == "ttc@0.5/3"
    assert (choice.rule.threshold, choice.rule.consecutive) == (0.5, 3)
    for bad in ("ttc@0.5", "ttc@x/3", "ttc@0.5/0"):
        with pytest.raises(ValueError, match="a rule is @THRESHOLD/N"):
            choose_assist(bad)
    with pytest.raises(ValueError, match="unknown assist 'bogus'"):
        choose_assist("bogus@1/2")
