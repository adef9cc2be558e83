"""The benchmark tools' own logic (never their timings): sections, figures, profile parts."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tools import bench, bench_scaling, benchdoc


def test_write_section_replaces_its_own_and_puts_a_new_top_one_first(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    doc = tmp_path / "benchmarks.md"
    monkeypatch.setattr(benchdoc, "DOC", doc)
    benchdoc.write_section("a", "A", "cmd a", "first")
    benchdoc.write_section("b", "B", "cmd b", "second")
    benchdoc.write_section("summary", "Summary", "cmd s", "table", top=True)
    benchdoc.write_section("a", "A", "cmd a", "first again")
    text = doc.read_text()
    assert text.startswith(benchdoc.HEADER)
    assert text.index("bench:summary") < text.index("bench:a") < text.index("bench:b")
    assert "first again" in text and "first\n" not in text
    assert text.count("<!-- bench:a -->") == 1
    benchdoc.write_section("c", "C", "python -m tools.x --json /tmp/f.json --n 3", "body")
    assert "Command: `python -m tools.x --n 3`" in doc.read_text()  # not the hand-over file


def test_figures_round_trip_through_the_suite(tmp_path: Path) -> None:
    benchdoc.write_figures(tmp_path / "f.json", [("steps/s", "1,000", "1.2x")])
    rows = json.loads((tmp_path / "f.json").read_text())["rows"]
    assert rows == [{"figure": "steps/s", "value": "1,000", "ratio": "1.2x"}]
    benchdoc.write_figures(None, [("ignored", "", "")])  # no --json: nothing written
    outcome = bench.Outcome("loop", rows, wall=12.0, peak_mib=250.0, command="python -m x")
    table = bench.summary([outcome], (0.5, 0.7))
    assert "| steps/s | 1,000 | 1.2x | 250 | 12 | `python -m x` |" in table
    assert "shared" not in table
    assert "shared with other jobs" in bench.summary([outcome], (3.0, 2.0))


def test_profile_parts_and_the_growth_exponent() -> None:
    part = bench_scaling.part_of
    assert part("~", "<built-in method libsumo._libsumo.simulation_step>") == "SUMO step"
    assert part("~", "<built-in method libsumo._libsumo.vehicle_getAllSubscriptionResults>") == (
        "other libsumo calls"
    )
    assert part("/x/cosim/simulation.py", "_frame") == "frames (cosim.simulation)"
    assert part("/x/site-packages/pyarrow/parquet/core.py", "write_table") == (
        "recording (Arrow, Parquet)"
    )
    assert part("/x/risk/pairwise.py", "pairwise_risk") == "risk"
    assert part("/usr/lib/python3.11/re/_parser.py", "_parse") == "other"
    assert bench_scaling.loglog_slope([50, 100, 200, 400], [1, 2, 4, 8]) == pytest.approx(1.0)
    assert bench_scaling.loglog_slope([50, 100, 200], [1, 4, 16]) == pytest.approx(2.0)


def test_sumo_alone_drops_only_the_sublane_option() -> None:
    options = ["--net-file", "n.net.xml", "--lateral-resolution", "0.8", "--seed", "1"]
    assert bench_scaling.without_sublanes(options) == ["--net-file", "n.net.xml", "--seed", "1"]
    with pytest.raises(ValueError, match="no --lateral-resolution"):
        bench_scaling.without_sublanes(["--seed", "1"])


def test_ring_demand_fills_the_ring_with_the_vehicles_asked_for(tmp_path: Path) -> None:
    import xml.etree.ElementTree as ET

    from cosim.nets import bundled
    from cosim.sumo_options import sumo_args

    routes = bench_scaling.ring_routes(tmp_path, 120)
    flows = {f.get("id"): f for f in ET.parse(routes).getroot().iter("flow")}
    circulating = [flows["circ_north"], flows["circ_south"]]
    assert sum(int(f.get("number", 0)) for f in circulating) == 120
    assert all(f.get("departSpeed") == "0" and f.get("end") == "10" for f in circulating)
    bundled_flows = ET.parse(bundled("ring_merge").route_files[0]).getroot().iter("flow")
    ramp = {f.get("id"): f.attrib for f in bundled_flows if f.get("id", "").startswith("ramp")}
    assert ramp and all(flows[k].attrib == v for k, v in ramp.items())
    # Real SUMO, stepped alone: all 120 are on the ring within the 20 s (400 steps).
    options = sumo_args(bundled("ring_merge").net_file, [routes], seed=1)
    ms, mean_vehicles, at_end = bench_scaling.sumo_alone_run(options, 400, sublanes=True)
    assert ms > 0 and mean_vehicles < at_end and at_end >= 120


def test_offroad_counts_each_departure_once_before_or_after_the_contact(tmp_path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from tools import offroad

    # Event 1 leaves the road while driving (t = 1.0, no contact); event 2 after its contact
    # at 0.5 s; event 3 was off its lane only before the onset; the hazard of event 3 (not a
    # target) leaves the road too.
    rows = [
        (1, -1.0, "target", "a_0"), (1, 1.0, "target", ""), (1, 1.05, "target", None),
        (2, 0.2, "target", "a_0"), (2, 0.8, "target", ""),
        (3, -0.5, "target", ""), (3, 0.5, "target", "a_1"), (3, 0.5, "hazard", ""),
    ]  # fmt: skip
    event_id, t, role, lane = (list(c) for c in zip(*rows, strict=True))
    shard = tmp_path / "ds" / "shard_0000"
    shard.mkdir(parents=True)
    pq.write_table(pa.table({"event_id": event_id, "t": t, "role": role, "lane_id": lane}),
                   shard / "tracks.parquet")  # fmt: skip
    events = {"event_id": [1, 2, 3], "collision_time": [None, 0.5, None]}
    pq.write_table(pa.table(events), shard / "events.parquet")
    summary = {"summary": {"lost_vehicles": 1}, "config": {"drivers": "v2"}}
    (shard / "run.json").write_text(json.dumps(summary))
    c = offroad.count(tmp_path / "ds")
    assert (c.events, c.while_driving, c.after_contact, c.lost_vehicles) == (3, 1, 1, 1)
    assert c.drivers == "v2"
    assert offroad.run_folders(shard) == [shard]  # a run folder is its own
