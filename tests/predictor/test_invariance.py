"""Rotating and translating a whole scene changes nothing but the frames' origins."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
import torch

from predictor.config import TaskConfig
from predictor.model import RiskAwarePredictor
from predictor.samples import Samples, samples_from_tables
from tests.predictor.conftest import intentions, small

ANGLE, SHIFT = 2.1, np.array([-3250.0, 870.5])


def rotate(xy: np.ndarray) -> np.ndarray:
    c, s = np.cos(ANGLE), np.sin(ANGLE)
    return xy @ np.array([[c, s], [-s, c]]) + SHIFT


def moved_tables(run_dir: Path) -> tuple[pa.Table, pa.Table, pa.Table]:
    events = pq.read_table(run_dir / "events.parquet")
    tracks = pq.read_table(run_dir / "tracks.parquet")
    lanes = pq.read_table(run_dir / "lanes.parquet")
    xy = rotate(np.stack([tracks["x"].to_numpy(), tracks["y"].to_numpy()], axis=-1))
    heading = (tracks["heading"].to_numpy() + ANGLE + np.pi) % (2 * np.pi) - np.pi
    for name, values in (("x", xy[:, 0]), ("y", xy[:, 1]), ("heading", heading)):
        tracks = tracks.set_column(tracks.schema.get_field_index(name), name, pa.array(values))
    lines = []
    for line in lanes["centerline"].to_pylist():
        pts = rotate(np.array([[p["x"], p["y"]] for p in line]))
        lines.append([{"x": float(x), "y": float(y)} for x, y in pts])
    column = lanes.schema.get_field_index("centerline")
    lanes = lanes.set_column(
        column, "centerline", pa.array(lines, type=lanes.schema.field(column).type)
    )
    return events, tracks, lanes


@pytest.fixture(scope="module")
def moved(run_dir: Path, samples: Samples) -> Samples:
    events, tracks, lanes = moved_tables(run_dir)
    return samples_from_tables(events, tracks, lanes, TaskConfig())


def test_agent_centric_arrays_do_not_move(samples: Samples, moved: Samples) -> None:
    for name in ("agents", "risk", "future", "future_risk", "map"):
        np.testing.assert_allclose(
            moved.arrays()[name], samples.arrays()[name], atol=2e-3, err_msg=name
        )
    for name in ("agents_valid", "map_valid", "future_valid", "event_id", "group"):
        np.testing.assert_array_equal(moved.arrays()[name], samples.arrays()[name], name)
    np.testing.assert_allclose(moved.origin[:, :2], rotate(samples.origin[:, :2]), atol=1e-6)


def test_world_predictions_move_with_the_scene(samples: Samples, moved: Samples) -> None:
    torch.manual_seed(3)
    model = RiskAwarePredictor(small(), intentions(samples)).eval()
    index = np.arange(len(samples))
    before = model.predict(samples.batch(index))
    after = model.predict(moved.batch(index))
    world_before = before.world_trajectories(samples.origin)
    world_after = after.world_trajectories(moved.origin)
    np.testing.assert_allclose(world_after, rotate(world_before), atol=0.05)
    torch.testing.assert_close(after.probabilities, before.probabilities, atol=1e-3, rtol=0)
    assert before.risk is not None and after.risk is not None
    torch.testing.assert_close(after.risk, before.risk, atol=1e-3, rtol=0)


def test_the_model_never_sees_the_future(run_dir: Path, samples: Samples) -> None:
    """Live use: only the history is recorded yet. The samples convert, and every model
    input, hence every prediction, is the same as with the future in the tables."""
    events = pq.read_table(run_dir / "events.parquet")
    tracks = pq.read_table(run_dir / "tracks.parquet")
    lanes = pq.read_table(run_dir / "lanes.parquet")
    past = tracks.filter(pc.less_equal(tracks["frame"], TaskConfig().onset_frame))
    live = samples_from_tables(events, past, lanes, TaskConfig())
    for name in ("agents", "agents_valid", "risk", "map", "map_valid", "origin"):
        np.testing.assert_array_equal(live.arrays()[name], samples.arrays()[name], name)
    assert not live.future_valid.any() and not live.others_valid.any()
    torch.manual_seed(5)
    model = RiskAwarePredictor(small(), intentions(samples)).eval()
    index = np.arange(len(samples))
    a, b = model.predict(samples.batch(index)), model.predict(live.batch(index))
    torch.testing.assert_close(a.trajectories, b.trajectories)
    torch.testing.assert_close(a.probabilities, b.probabilities)
