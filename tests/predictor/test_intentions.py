from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from predictor.intentions import (
    dataset_intentions,
    kmeans,
    load_intentions,
    save_intentions,
    target_endpoints,
)
from predictor.samples import Samples

CENTRES = np.array([[0.0, 0.0], [40.0, 0.0], [80.0, 3.5], [120.0, -3.5]])


def blobs(seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.concatenate([c + rng.normal(0.0, 0.5, size=(50, 2)) for c in CENTRES])


def test_kmeans_finds_separated_clusters_in_a_fixed_order() -> None:
    centres = kmeans(blobs(), 4, seed=0)
    np.testing.assert_allclose(centres, CENTRES, atol=0.3)


def test_kmeans_is_reproducible() -> None:
    points = np.random.default_rng(5).normal(0.0, 30.0, size=(300, 2))
    a = kmeans(points, 16, seed=7)
    b = kmeans(points.copy(), 16, seed=7)
    np.testing.assert_array_equal(a, b)
    c = kmeans(points, 16, seed=8)
    assert a.shape == c.shape == (16, 2)
    assert (np.diff(a[:, 0]) >= 0).all()  # sorted by x


def test_kmeans_rejects_too_few_points() -> None:
    with pytest.raises(ValueError, match="need >= 5 distinct points, have 3"):
        kmeans(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [2.0, 0.0]]), 5)
    with pytest.raises(ValueError, match="finite"):
        kmeans(np.array([[0.0, np.nan]]), 1)


def test_save_and_load(tmp_path: Path) -> None:
    points = kmeans(blobs(), 4)
    save_intentions(tmp_path / "i.json", points, {"k": 4})
    np.testing.assert_array_equal(load_intentions(tmp_path / "i.json"), points)
    (tmp_path / "bad.json").write_text('{"format": "something else"}')
    with pytest.raises(ValueError, match=r"bad\.json: not an intentions file"):
        load_intentions(tmp_path / "bad.json")


def test_dataset_intentions_are_cached(samples: Samples, tmp_path: Path) -> None:
    ends, ok = target_endpoints(samples)
    assert ok.all() and ends.shape == (len(samples), 2)
    first = dataset_intentions(samples, 4, seed=0, cache_dir=tmp_path)
    files = list(tmp_path.glob("intentions-k4-seed0-*.json"))
    assert len(files) == 1
    np.testing.assert_array_equal(dataset_intentions(samples, 4, 0, tmp_path), first)
    np.testing.assert_array_equal(first, kmeans(ends, 4, seed=0))
