"""`cosim dataset`: parallel shards, manifest with checksums, deterministic split, resume."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from cosim.dataset import CRASH_SEED_STRIDE, DatasetConfig, DatasetError, build, crash_seeds, plan
from predictor.contract.manifest import open_source, shard_file_sha256, split_of
from tests.conftest import run_cli

ARGS = ["--nets", "highway_merge,urban_intersection", "--events", "6", "--events-per-shard", "3"]


def test_plan_is_a_function_of_the_arguments() -> None:
    config = DatasetConfig(("a", "b"), 7, seed=2, events_per_shard=3)
    shards = plan(config)
    assert [(s.net, s.events, s.path) for s in shards] == [
        ("a", 3, "shard_0000"), ("b", 3, "shard_0001"), ("a", 1, "shard_0002"),
    ]  # fmt: skip
    assert len({s.seed for s in shards}) == 3
    assert len({s.first_event_id for s in shards}) == 3
    assert plan(DatasetConfig(("a", "b"), 7, seed=2, events_per_shard=3)) == shards


@pytest.mark.parametrize(
    ("fields", "reason"),
    [
        ({"nets": ()}, "at least one network"),
        ({"events": 0}, "events must be >= 1, got 0"),
        ({"events_per_shard": 0}, "events_per_shard must be >= 1, got 0"),
        ({"targets": 0}, "targets must be >= 1, got 0"),
        ({"holdout_net": "c"}, "--holdout-net c is not among --nets a,b"),
        ({"drivers": "v0"}, "unknown driver population 'v0'"),
    ],
)
def test_a_bad_dataset_config_is_refused_with_the_reason(
    fields: dict[str, object], reason: str
) -> None:
    with pytest.raises(ValueError, match=reason):
        DatasetConfig(**{"nets": ("a", "b"), "events": 4, **fields})  # type: ignore[arg-type]


def test_split_is_deterministic_and_near_80_10_10() -> None:
    splits = [split_of(i) for i in range(10_000)]
    assert splits == [split_of(i) for i in range(10_000)]
    assert abs(splits.count("train") / 10_000 - 0.8) < 0.02
    assert abs(splits.count("test") / 10_000 - 0.1) < 0.02


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ds") / "ds"
    proc = run_cli("dataset", "--out", str(out), *ARGS, "--workers", "2", "--seed", "4")
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.mark.slow
def test_manifest_lists_shards_checksums_and_a_complete_split(dataset: Path) -> None:
    m = json.loads((dataset / "manifest.json").read_text())
    assert m["version"] == 1 and len(m["shards"]) == 2
    ids: list[int] = []
    for shard in m["shards"]:
        folder = dataset / shard["path"]
        for name, digest in shard["files"].items():
            assert shard_file_sha256(folder, name) == digest  # run.json: without its clock
        ids += pq.read_table(folder / "events.parquet")["event_id"].to_pylist()
    assert len(ids) == 6 == len(set(ids))  # unique across the dataset
    in_split = [i for part in m["split"].values() for i in part]
    assert sorted(in_split) == sorted(ids)
    assert not list(dataset.glob(".*.tmp"))  # no temporary shard left


@pytest.mark.slow
def test_a_shard_opened_as_a_run_folder_keeps_its_manifest_split(dataset: Path) -> None:
    # Once two hash rules disagreed on a third of the ids: a shard read as a plain run folder
    # put train events in test.
    m = json.loads((dataset / "manifest.json").read_text())
    split_by_id = {i: name for name, ids in m["split"].items() for i in ids}
    for shard in m["shards"]:
        ids = pq.read_table(dataset / shard["path"] / "events.parquet")["event_id"].to_pylist()
        assert open_source(dataset / shard["path"]).split_of(ids) == [split_by_id[i] for i in ids]
        assert open_source(dataset).split_of(ids) == [split_by_id[i] for i in ids]


@pytest.mark.slow
def test_rerun_keeps_complete_shards_and_rebuilds_a_missing_one(dataset: Path) -> None:
    before = json.loads((dataset / "manifest.json").read_text())
    first = dataset / before["shards"][0]["path"]
    stamp = (first / "tracks.parquet").stat().st_mtime_ns
    second = dataset / before["shards"][1]["path"]
    tracks = pq.read_table(second / "tracks.parquet")
    shutil.rmtree(second)
    proc = run_cli("dataset", "--out", str(dataset), *ARGS, "--workers", "1", "--seed", "4")
    assert proc.returncode == 0, proc.stderr
    assert (first / "tracks.parquet").stat().st_mtime_ns == stamp  # not redone
    assert pq.read_table(second / "tracks.parquet").equals(tracks)  # same content, 1 worker
    after = json.loads((dataset / "manifest.json").read_text())
    assert after["split"] == before["split"]


@pytest.mark.slow
def test_holdout_net_stays_out_of_training(tmp_path: Path) -> None:
    out = tmp_path / "ds"
    proc = run_cli(
        "dataset", "--out", str(out), "--nets", "highway_merge,urban_intersection",
        "--events", "4", "--events-per-shard", "2", "--holdout-net", "urban_intersection",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    m = json.loads((out / "manifest.json").read_text())
    urban = next(s for s in m["shards"] if s["net"] == "urban_intersection")
    ids = pq.read_table(out / urban["path"] / "events.parquet")["event_id"].to_pylist()
    assert sorted(ids) == m["split"]["holdout"]
    assert not set(ids) & set(m["split"]["train"] + m["split"]["val"] + m["split"]["test"])


def test_bad_arguments(tmp_path: Path) -> None:
    proc = run_cli("dataset", "--out", str(tmp_path / "d"), "--events", "4", "--nets", "nowhere")
    assert proc.returncode == 2 and "nowhere" in proc.stderr
    proc = run_cli(
        "dataset", "--out", str(tmp_path / "d"), "--events", "4", "--nets", "ring_merge",
        "--holdout-net", "curved_road",
    )  # fmt: skip
    assert proc.returncode == 2 and "holdout" in proc.stderr
    proc = run_cli("dataset", "--out", str(tmp_path / "d"), "--events", "0")
    assert proc.returncode == 2


# Stands in for the Python that runs `cosim run`: dies by SIGSEGV, as libsumo does when SUMO
# crashes, whenever its --seed is in CRASH_ON (comma-separated), else runs the real thing.
CRASHING_PYTHON = """#!/bin/sh
seed=$(echo "$@" | sed -n 's/.*--seed \\([0-9]*\\).*/\\1/p')
case ",$CRASH_ON," in *",$seed,"*) kill -SEGV $$ ;; esac
exec {python} "$@"
"""


def crashing_python(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, seeds: list[int]) -> None:
    wrapper = tmp_path / "python"
    wrapper.write_text(CRASHING_PYTHON.format(python=sys.executable))
    wrapper.chmod(0o755)
    monkeypatch.setattr("cosim.dataset.shards.sys.executable", str(wrapper))
    monkeypatch.setenv("CRASH_ON", ",".join(map(str, seeds)))


def test_a_shard_sumo_crashes_on_is_made_with_its_next_seed_and_the_manifest_says_so(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    config = DatasetConfig(("highway_merge",), 2, seed=3, events_per_shard=2)
    (planned,) = plan(config)
    crashing_python(tmp_path, monkeypatch, [planned.seed])
    notices: list[str] = []
    manifest = build(config, tmp_path / "ds", workers=1, notice=notices.append)
    (entry,) = manifest["shards"]  # type: ignore[misc]
    assert entry["seed"] == planned.seed + CRASH_SEED_STRIDE == crash_seeds(planned)[1]
    assert entry["crashed_seeds"] == [planned.seed]
    run = json.loads((tmp_path / "ds" / planned.path / "run.json").read_text())
    assert run["config"]["seed"] == entry["seed"] and run["summary"]["events"] == 2


def test_a_shard_sumo_crashes_on_with_every_seed_fails_the_build_saying_so(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    config = DatasetConfig(("highway_merge",), 2, seed=3, events_per_shard=2)
    crashing_python(tmp_path, monkeypatch, crash_seeds(plan(config)[0]))
    with pytest.raises(DatasetError, match=r"killed by SIGSEGV \(SUMO crashed on every seed"):
        build(config, tmp_path / "ds", workers=1)
    assert not list((tmp_path / "ds").glob("*shard_0000*"))  # nothing half-made left
