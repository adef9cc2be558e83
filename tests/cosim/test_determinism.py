"""The same net, seed and arguments give the same tables: run after run, and on both backends."""

from __future__ import annotations

from pathlib import Path

import pyarrow.parquet as pq
import pytest

from tests.conftest import run_cli

# No predictor: it only watches (it never acts on the simulation: the last test checks), and
# predicting every step would be most of the time of the three runs.
RUN = ["run", "--net", "highway_merge", "--hazards", "3", "--seed", "2", "--predictor", "none"]


@pytest.mark.slow
def test_repeated_runs_and_both_backends_record_the_same_tables(tmp_path: Path) -> None:
    outs = {
        "first": tmp_path / "libsumo_1",
        "second": tmp_path / "libsumo_2",
        "traci": tmp_path / "traci",
    }
    for name, out in outs.items():
        backend = "traci" if name == "traci" else "libsumo"
        proc = run_cli(*RUN, "--backend", backend, "--out", str(out))
        assert proc.returncode == 0, proc.stderr
    for table in ("events.parquet", "tracks.parquet", "lanes.parquet"):
        first = pq.read_table(outs["first"] / table)
        assert first.num_rows > 0
        # Content, not bytes: the tables' rows and schema.
        assert first.equals(pq.read_table(outs["second"] / table)), table
        assert first.equals(pq.read_table(outs["traci"] / table)), f"{table}: traci differs"


@pytest.mark.slow
def test_the_predictor_in_the_loop_does_not_change_the_simulation(tmp_path: Path) -> None:
    bare, predicting = tmp_path / "bare", tmp_path / "predicting"
    assert run_cli(*RUN, "--out", str(bare)).returncode == 0
    # The shipped risk-aware checkpoint, the default, predicting every target at every step.
    with_model = [a for a in RUN if a not in ("--predictor", "none")]
    proc = run_cli(*with_model, "--out", str(predicting))
    assert proc.returncode == 0, proc.stderr
    assert "minADE" in proc.stdout  # it did predict
    for table in ("events.parquet", "tracks.parquet", "lanes.parquet"):
        assert pq.read_table(bare / table).equals(pq.read_table(predicting / table)), table
