"""`lanes.parquet`'s lane graph, checked against the networks' own XML (not sumolib's reading)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from cosim.lanes import lanes_table
from cosim.nets import bundled, bundled_names
from cosim.simulation import sumo_binary
from predictor.contract.tables import LANE_TOPOLOGY_COLUMNS, LANES, read_table
from tests.cosim.test_export_av2 import expected_graph


@pytest.mark.parametrize("net", bundled_names())
def test_the_lane_graph_is_the_networks(net: str) -> None:
    net_file = bundled(net).net_file
    table = lanes_table(net_file, net)
    assert table.schema.equals(LANES, check_metadata=False)
    succ, pred, beside = expected_graph(net_file)
    rows = table.to_pylist()
    assert {r["lane_id"] for r in rows} == set(beside)
    for r in rows:
        lane_id = r["lane_id"]
        assert r["successors"] == sorted(succ.get(lane_id, ())), lane_id
        assert r["predecessors"] == sorted(pred.get(lane_id, ())), lane_id
        assert (r["left_neighbor"], r["right_neighbor"]) == beside[lane_id], lane_id
        assert r["internal"] == lane_id.startswith(":")
        assert r["allows_passenger"] == ("passenger" in r["allowed_classes"])
    # Junction lanes link the roads they join: a successor of every internal lane is known.
    known = set(beside)
    assert all(set(r["successors"]) <= known for r in rows)
    if net == "urban_intersection":
        assert sum(bool(r["successors"]) for r in rows if r["internal"]) >= 16


NODES = """<nodes>
    <node id="a" x="0" y="0"/><node id="b" x="100" y="0"/><node id="c" x="200" y="0"/>
</nodes>"""
EDGES = """<edges>
    <edge id="ab" from="a" to="b" numLanes="3" speed="13.9">
        <lane index="0" allow="bus taxi"/>
        <lane index="2" disallow="passenger truck"/>
    </edge>
    <edge id="bc" from="b" to="c" numLanes="2" speed="13.9"/>
</edges>"""


def test_allowed_classes_are_the_lanes_permissions(tmp_path: Path) -> None:
    (tmp_path / "n.nod.xml").write_text(NODES)
    (tmp_path / "n.edg.xml").write_text(EDGES)
    net_file = tmp_path / "n.net.xml"
    subprocess.run(
        [sumo_binary("netconvert"), "-n", str(tmp_path / "n.nod.xml"), "-e",
         str(tmp_path / "n.edg.xml"), "-o", str(net_file), "--no-warnings"],
        check=True, capture_output=True,
    )  # fmt: skip
    rows = {r["lane_id"]: r for r in lanes_table(net_file, "n").to_pylist()}
    assert rows["ab_0"]["allowed_classes"] == ["bus", "taxi"]
    assert not rows["ab_0"]["allows_passenger"]
    restricted = set(rows["ab_2"]["allowed_classes"])
    assert "passenger" not in restricted and "truck" not in restricted and "bus" in restricted
    assert set(rows["ab_1"]["allowed_classes"]) == restricted | {"passenger", "truck"}
    assert rows["ab_1"]["left_neighbor"] == "ab_2" and rows["ab_1"]["right_neighbor"] == "ab_0"
    assert rows["ab_0"]["right_neighbor"] is None and rows["ab_2"]["left_neighbor"] is None


def test_a_lanes_table_recorded_before_the_graph_still_reads(tmp_path: Path) -> None:
    net = "ring_merge"
    old = lanes_table(bundled(net).net_file, net).drop_columns(list(LANE_TOPOLOGY_COLUMNS))
    pq.write_table(old, tmp_path / "lanes.parquet")
    read = read_table(tmp_path / "lanes.parquet", "lanes")  # the whole table: what it has
    assert read.column_names == old.column_names
    some = read_table(tmp_path / "lanes.parquet", "lanes", ("lane_id", "centerline"))
    assert some.column_names == ["lane_id", "centerline"]
    # A reader that needs the graph names it, and is told the table predates it.
    wanted = ("lane_id", "centerline", *LANE_TOPOLOGY_COLUMNS)
    predates = r"missing columns successors, predecessors.*\(written before they were added\)"
    with pytest.raises(ValueError, match=predates):
        read_table(tmp_path / "lanes.parquet", "lanes", wanted)
