"""`cosim export --format av2`: read back by Argoverse 2's own loaders, checked against our tables.

The expected lane graph is read from the network's XML here (its `<connection>` and `<lane>`
elements), not with the exporter's sumolib code; positions, headings and speeds come from
`tracks.parquet`, lane centrelines and widths from `lanes.parquet`.
"""

from __future__ import annotations

import json
import signal
import xml.etree.ElementTree as ET
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from cosim.nets import bundled
from predictor.contract.manifest import split_of
from predictor.contract.tables import LANE_TOPOLOGY_COLUMNS
from tests.conftest import popen_cosim, run_cli, wait_for_file

NETS = ("ring_merge", "urban_intersection")
# What a reader of av2 expects each SUMO class to be (the classes our nets drive).
OBJECT_TYPE = {"passenger": "vehicle", "truck": "vehicle", "bus": "bus",
               "motorcycle": "motorcyclist", "bicycle": "cyclist"}  # fmt: skip
CATEGORY = {"target": 3, "hazard": 2, "background": 1}  # FOCAL, SCORED, UNSCORED


@pytest.fixture(scope="module")
def av2() -> dict[str, ModuleType]:
    return {
        "scenarios": pytest.importorskip(
            "av2.datasets.motion_forecasting.scenario_serialization",
            reason="av2 is installed by `make venv` (pip install --no-deps av2==0.3.6)",
        ),
        "maps": pytest.importorskip("av2.map.map_api"),
    }


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two shards, one per net, two events each; the manifest puts an event in every split."""
    out = tmp_path_factory.mktemp("export_ds") / "ds"
    proc = run_cli("dataset", "--out", str(out), "--nets", ",".join(NETS), "--events", "4",
                   "--events-per-shard", "2", "--seed", "5", "--workers", "2")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    manifest = json.loads((out / "manifest.json").read_text())
    ids = sorted(i for ids in manifest["split"].values() for i in ids)
    assert len(ids) == 4
    names = ("train", "val", "test", "holdout")
    manifest["split"] = {s: [i] for s, i in zip(names, ids, strict=True)}
    (out / "manifest.json").write_text(json.dumps(manifest))
    return out


@pytest.fixture(scope="module")
def exported(dataset: Path) -> Path:
    out = dataset.parent / "av2"
    proc = run_cli("export", "--format", "av2", "--data", str(dataset), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "4 scenarios" in proc.stdout
    return out


def split_by_event(dataset: Path) -> dict[int, str]:
    manifest = json.loads((dataset / "manifest.json").read_text())
    return {i: s for s, ids in manifest["split"].items() for i in ids}


def scenarios(dataset: Path, out: Path) -> list[tuple[Path, dict[str, Any], Path]]:
    """(scenario folder, its events.parquet row, its shard) of every event."""
    found = []
    splits = split_by_event(dataset)
    for shard in sorted(dataset.glob("shard_*")):
        for row in pq.read_table(shard / "events.parquet").to_pylist():
            folder = out / splits[row["event_id"]] / f"{row['net']}_{row['event_id']}"
            found.append((folder, row, shard))
    return found


Links = dict[str, set[str]]
Beside = dict[str, tuple[str | None, str | None]]


def expected_graph(net_file: Path) -> tuple[Links, Links, Beside]:
    """Successors, predecessors and (left, right) neighbours from the XML itself."""
    root = ET.parse(net_file).getroot()
    succ: Links = {}
    pred: Links = {}
    for c in root.iter("connection"):
        src = f"{c.get('from')}_{c.get('fromLane')}"
        dst = c.get("via") or f"{c.get('to')}_{c.get('toLane')}"
        succ.setdefault(src, set()).add(dst)
        pred.setdefault(dst, set()).add(src)
    beside: Beside = {}
    for edge in root.iter("edge"):
        lanes = sorted(edge.iter("lane"), key=lambda ln: int(ln.get("index", "0")))
        ids = [str(ln.get("id")) for ln in lanes]
        for k, lane_id in enumerate(ids):
            beside[lane_id] = (ids[k + 1] if k + 1 < len(ids) else None, ids[k - 1] if k else None)
    return succ, pred, beside


def distance_to_polyline(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    a, b = line[:-1], line[1:]
    ab = b - a
    u = np.clip(np.einsum("pij,ij->pi", points[:, None] - a, ab) / np.sum(ab * ab, axis=1), 0, 1)
    return np.min(np.linalg.norm(points[:, None] - (a + u[..., None] * ab), axis=2), axis=1)


@pytest.mark.slow
def test_every_event_is_a_scenario_folder_in_its_split(dataset: Path, exported: Path) -> None:
    found = scenarios(dataset, exported)
    assert len(found) == 4
    for folder, _, _ in found:
        sid = folder.name
        assert sorted(p.name for p in folder.iterdir()) == [
            f"log_map_archive_{sid}.json",
            f"scenario_{sid}.parquet",
        ]
    assert sorted(p.name for p in exported.iterdir()) == [
        "export.json",
        "holdout",
        "scenarios.parquet",
        "test",
        "train",
        "val",
    ]
    doc = json.loads((exported / "export.json").read_text())
    assert doc["target_format"] == "av2"
    assert doc["scenarios"] == {"train": 1, "val": 1, "test": 1, "holdout": 1}
    labels = pq.read_table(exported / "scenarios.parquet").to_pylist()
    splits = split_by_event(dataset)
    assert sorted((r["event_id"], r["split"], r["scenario_id"]) for r in labels) == sorted(
        (row["event_id"], splits[row["event_id"]], folder.name) for folder, row, _ in found
    )
    assert not [p for p in exported.parent.iterdir() if p.name.startswith(".")]


@pytest.mark.slow
def test_av2_reads_back_every_track_as_recorded(
    av2: dict[str, ModuleType], dataset: Path, exported: Path
) -> None:
    load = av2["scenarios"].load_argoverse_scenario_parquet
    for folder, event, shard in scenarios(dataset, exported):
        scenario = load(folder / f"scenario_{folder.name}.parquet")
        assert scenario.scenario_id == folder.name
        assert scenario.focal_track_id == event["target_id"]
        assert scenario.city_name == event["net"]
        # 10 Hz, 99 steps, the onset the 50th (the last observed one).
        times = np.asarray(scenario.timestamps_ns) / 1e9
        assert len(times) == 99
        np.testing.assert_allclose(np.diff(times), 0.1, atol=1e-6)
        assert times[49] == pytest.approx(event["onset_time"], abs=1e-6)

        tracks = pq.read_table(shard / "tracks.parquet").to_pandas()
        tracks = tracks[tracks.event_id == event["event_id"]]
        recorded = tracks[(tracks.frame >= 2) & (tracks.frame % 2 == 0)]
        assert {t.track_id for t in scenario.tracks} == set(recorded.vehicle_id)
        roles = tracks.groupby("vehicle_id").role.first()
        vclasses = tracks.groupby("vehicle_id").vclass.first()
        assert roles[event["target_id"]] == "target" and roles[event["hazard_id"]] == "hazard"
        for track in scenario.tracks:
            assert track.category.value == CATEGORY[roles[track.track_id]]
            assert track.object_type.value == OBJECT_TYPE[vclasses[track.track_id]]
            mine = recorded[recorded.vehicle_id == track.track_id].sort_values("frame")
            steps = np.array([s.timestep for s in track.object_states])
            np.testing.assert_array_equal(steps, (mine.frame.to_numpy() - 2) // 2)
            np.testing.assert_array_equal(
                [s.observed for s in track.object_states], mine.frame.to_numpy() <= 100
            )
            xy = np.array([s.position for s in track.object_states])
            np.testing.assert_array_equal(xy, mine[["x", "y"]].to_numpy())
            heading = np.array([s.heading for s in track.object_states])
            np.testing.assert_array_equal(heading, mine.heading.to_numpy())
            velocity = np.array([s.velocity for s in track.object_states])
            speed, h = mine.speed.to_numpy(), mine.heading.to_numpy()
            np.testing.assert_allclose(
                velocity, np.stack([speed * np.cos(h), speed * np.sin(h)], axis=1), atol=1e-12
            )
        # The sizes av2 lacks, beside its columns.
        extra = pq.read_table(folder / f"scenario_{folder.name}.parquet").to_pandas()
        mine = recorded.set_index(["vehicle_id", "frame"])
        keys = list(zip(extra.track_id, extra.timestep * 2 + 2, strict=True))
        np.testing.assert_array_equal(extra.length, mine.loc[keys, "length"])
        np.testing.assert_array_equal(extra.width, mine.loc[keys, "width"])
        assert list(extra.sumo_vclass) == list(mine.loc[keys, "vclass"])


@pytest.mark.slow
def test_av2_reads_back_the_map_with_the_network_topology(
    av2: dict[str, ModuleType], dataset: Path, exported: Path
) -> None:
    from_json = av2["maps"].ArgoverseStaticMap.from_json
    graphs = {net: expected_graph(bundled(net).net_file) for net in NETS}
    seen_links = 0
    for folder, event, shard in scenarios(dataset, exported):
        path = folder / f"log_map_archive_{folder.name}.json"
        avm = from_json(path)
        raw = json.loads(path.read_text())
        sumo = {int(k): s["sumo_lane_id"] for k, s in raw["lane_segments"].items()}
        ours = {sumo[k]: k for k in sumo}
        assert set(avm.vector_lane_segments) == set(sumo)
        succ, pred, beside = graphs[event["net"]]
        lanes = pq.read_table(shard / "lanes.parquet").to_pandas().set_index("lane_id")
        for seg_id, seg in avm.vector_lane_segments.items():
            lane_id = sumo[seg_id]
            assert seg.is_intersection == lane_id.startswith(":")
            assert {sumo[s] for s in seg.successors} == succ.get(lane_id, set()) & set(ours)
            assert {sumo[p] for p in seg.predecessors} == pred.get(lane_id, set()) & set(ours)
            left, right = beside[lane_id]
            assert seg.left_neighbor_id == ours.get(left or "")
            assert seg.right_neighbor_id == ours.get(right or "")
            seen_links += len(seg.successors) + len(seg.predecessors)
            # av2's centreline (the midline of the boundaries) is ours; the boundaries are a
            # lane's width apart.
            line = np.array([[p["x"], p["y"]] for p in lanes.loc[lane_id, "centerline"]])
            mid = avm.get_lane_segment_centerline(seg_id)[:, :2]
            assert distance_to_polyline(mid, line).max() < 0.05, lane_id
            gap = seg.left_lane_boundary.xyz[0, :2] - seg.right_lane_boundary.xyz[0, :2]
            assert np.linalg.norm(gap) == pytest.approx(lanes.loc[lane_id, "width"], abs=0.01)
        # The map covers the target: its lane at every observed step is in it.
        tracks = pq.read_table(shard / "tracks.parquet").to_pandas()
        tracks = tracks[tracks.event_id == event["event_id"]]
        target = tracks[(tracks.vehicle_id == event["target_id"]) & (tracks.frame <= 100)]
        assert set(target.lane_id.dropna()) <= set(ours)
        areas = avm.get_scenario_vector_drivable_areas()
        assert areas and all(len(a.xyz) >= 4 for a in areas)
        assert not {a.id for a in areas} & set(sumo)
    assert seen_links > 0


@pytest.mark.slow
def test_split_exports_that_split_only_and_overwrite_replaces_an_export(dataset: Path) -> None:
    out = dataset.parent / "val_only"
    proc = run_cli("export", "--format", "av2", "--data", str(dataset), "--out", str(out),
                   "--split", "val")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    (val_event,) = [e for e, s in split_by_event(dataset).items() if s == "val"]
    assert sorted(p.name for p in out.iterdir()) == ["export.json", "scenarios.parquet", "val"]
    assert [p.name.rsplit("_", 1)[1] for p in (out / "val").iterdir()] == [str(val_event)]

    again = run_cli("export", "--format", "av2", "--data", str(dataset), "--out", str(out),
                    "--split", "test", "--overwrite")  # fmt: skip
    assert again.returncode == 0, again.stderr
    assert sorted(p.name for p in out.iterdir()) == ["export.json", "scenarios.parquet", "test"]
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]


@pytest.mark.slow
def test_a_run_folder_is_split_by_the_split_rule(dataset: Path, tmp_path: Path) -> None:
    shard = sorted(dataset.glob("shard_*"))[0]
    proc = run_cli("export", "--format", "av2", "--data", str(shard), "--out", str(tmp_path / "o"))
    assert proc.returncode == 0, proc.stderr
    ids = pq.read_table(shard / "events.parquet").column("event_id").to_pylist()
    net = pq.read_table(shard / "events.parquet").column("net")[0].as_py()
    for event_id in ids:
        assert (tmp_path / "o" / split_of(event_id) / f"{net}_{event_id}").is_dir()


def one_line_error(proc: Any, code: int, *words: str) -> None:
    assert proc.returncode == code, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    for word in words:
        assert word in lines[0]


def test_an_unknown_format_is_a_usage_error(tmp_path: Path) -> None:
    proc = run_cli("export", "--format", "waymo", "--data", str(tmp_path), "--out",
                   str(tmp_path / "o"))  # fmt: skip
    one_line_error(proc, 2, "unknown --format 'waymo'", "av2")
    assert not (tmp_path / "o").exists()


def test_a_folder_that_is_neither_a_run_nor_a_dataset_is_refused(tmp_path: Path) -> None:
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "events.parquet").write_text("not all the tables")
    proc = run_cli("export", "--format", "av2", "--data", str(tmp_path / "data"), "--out",
                   str(tmp_path / "o"))  # fmt: skip
    one_line_error(proc, 2, str(tmp_path / "data"), "neither a dataset folder")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data"]


@pytest.mark.slow
def test_a_non_empty_out_is_refused_and_left_as_it_was(dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "o"
    out.mkdir()
    (out / "mine.txt").write_text("keep me")
    for extra in ([], ["--overwrite"]):  # --overwrite replaces an export, not any folder
        proc = run_cli("export", "--format", "av2", "--data", str(dataset), "--out", str(out),
                       *extra)  # fmt: skip
        one_line_error(proc, 2, str(out))
        assert [p.name for p in out.iterdir()] == ["mine.txt"]
        assert (out / "mine.txt").read_text() == "keep me"
        assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]


@pytest.mark.slow
def test_data_broken_midway_leaves_nothing_behind(dataset: Path, tmp_path: Path) -> None:
    broken = tmp_path / "ds"
    broken.mkdir()
    (broken / "manifest.json").write_text((dataset / "manifest.json").read_text())
    shards = sorted(dataset.glob("shard_*"))
    for shard in shards:
        (broken / shard.name).symlink_to(shard)
    # The second shard's tracks cut in two: the first shard is exported before it is met.
    last = broken / shards[-1].name
    last.unlink()
    last.mkdir()
    for f in shards[-1].iterdir():
        (last / f.name).write_bytes(f.read_bytes())
    tracks = last / "tracks.parquet"
    tracks.write_bytes(tracks.read_bytes()[: tracks.stat().st_size // 2])
    out = tmp_path / "out"
    proc = run_cli("export", "--format", "av2", "--data", str(broken), "--out", str(out))
    one_line_error(proc, 1, str(tracks), "not a readable Parquet table")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]


@pytest.mark.slow
def test_sigterm_midway_leaves_the_earlier_export_as_it_was(dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "o"
    first = run_cli("export", "--format", "av2", "--data", str(dataset), "--out", str(out),
                    "--split", "val")  # fmt: skip
    assert first.returncode == 0, first.stderr
    before = sorted(str(p.relative_to(out)) for p in out.rglob("*"))
    proc = popen_cosim("export", "--format", "av2", "--data", str(dataset), "--out", str(out),
                       "--overwrite")  # fmt: skip
    wait_for_file(tmp_path, ".o.*.tmp", proc=proc)  # the new export has begun
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert err.strip().splitlines() == [f"stopped by SIGTERM: nothing exported; {out} is as it was"]
    assert sorted(str(p.relative_to(out)) for p in out.rglob("*")) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]


@pytest.mark.slow
def test_a_users_network_is_found_through_run_json(
    av2: dict[str, ModuleType], tmp_path: Path
) -> None:
    net = tmp_path / "my_road.net.xml"
    net.write_bytes(bundled("curved_road").net_file.read_bytes())
    routes = bundled("curved_road").route_files[0]
    run = tmp_path / "run"
    proc = run_cli("run", "--net", str(net), "--routes", str(routes), "--hazards", "1",
                   "--predictor", "none", "--seed", "3", "--out", str(run))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    (event_id,) = pq.read_table(run / "events.parquet").column("event_id").to_pylist()
    out = tmp_path / "av2"
    proc = run_cli("export", "--format", "av2", "--data", str(run), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    folder = out / split_of(event_id) / f"my_road_{event_id}"
    avm = av2["maps"].ArgoverseStaticMap.from_json(folder / f"log_map_archive_{folder.name}.json")
    assert avm.vector_lane_segments

    net.unlink()  # the map cannot be made without the network
    proc = run_cli("export", "--format", "av2", "--data", str(run), "--out", str(tmp_path / "o"))
    one_line_error(proc, 1, "no network file of 'my_road'", str(run))
    assert not (tmp_path / "o").exists()


def export_maps(run: Path, out: Path) -> dict[str, dict[str, Any]]:
    """`cosim export` of a run folder: each scenario's map JSON by scenario id."""
    proc = run_cli("export", "--format", "av2", "--data", str(run), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    return {p.parent.name: json.loads(p.read_text()) for p in out.glob("*/*/log_map_archive_*")}


@pytest.mark.slow
def test_the_map_is_the_recorded_lane_graph_or_for_older_runs_the_networks(
    dataset: Path, tmp_path: Path
) -> None:
    shard = next(
        s for s in sorted(dataset.glob("shard_*")) if "urban" in (s / "run.json").read_text()
    )
    maps = export_maps(shard, tmp_path / "as_recorded")
    segments = [s for m in maps.values() for s in m["lane_segments"].values()]
    lane = next(s["sumo_lane_id"] for s in segments if s["successors"] and s["predecessors"])

    def copy(name: str, edit: Any) -> Path:
        run = tmp_path / name
        run.mkdir()
        for f in shard.iterdir():
            (run / f.name).write_bytes(f.read_bytes())
        pq.write_table(edit(pq.read_table(shard / "lanes.parquet")), run / "lanes.parquet")
        return run

    # A run recorded before lanes.parquet held the graph: the network file's, the same map.
    older = copy("older", lambda t: t.drop_columns(list(LANE_TOPOLOGY_COLUMNS)))
    assert export_maps(older, tmp_path / "older_av2") == maps

    # The graph the map holds is the recorded one: a successor taken out of the table is gone.
    def cut(table: Any) -> Any:
        rows = table.to_pylist()
        for r in rows:
            if r["lane_id"] == lane:
                r["successors"] = []
        return pa.Table.from_pylist(rows, schema=table.schema)

    edited = export_maps(copy("edited", cut), tmp_path / "edited_av2")
    for sid, local in edited.items():
        for key, seg in local["lane_segments"].items():
            mine = maps[sid]["lane_segments"][key]
            if seg["sumo_lane_id"] == lane:
                assert seg["successors"] == [] != mine["successors"]
            else:
                assert seg == mine
