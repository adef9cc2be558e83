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
