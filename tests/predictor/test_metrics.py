from __future__ import annotations

import numpy as np
import pytest

from predictor.metrics import (
    brier_min_fde,
    classical_metrics,
    displacement,
    metrics_by_group,
    min_ade,
    min_fde,
    miss,
    top_k,
)

GT = np.array([[[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]]])  # (1, 3, 2)


def modes(*offsets: tuple[float, float]) -> np.ndarray:
    """(1, K, 3, 2): the ground truth shifted by a constant offset per mode."""
    return np.stack([GT[0] + np.array(o) for o in offsets])[None]


def test_min_ade_and_fde() -> None:
    pred = modes((0.0, 3.0), (0.0, 1.0))
    assert min_ade(pred, GT).tolist() == [1.0]
    assert min_fde(pred, GT).tolist() == [1.0]
    drift = np.array([[[[1.0, 0.0], [2.0, 0.0], [3.0, 4.0]]]])
    assert min_ade(drift, GT)[0] == pytest.approx(4.0 / 3.0)
    assert min_fde(drift, GT)[0] == pytest.approx(4.0)


def test_valid_mask_uses_the_last_valid_step() -> None:
    drift = np.array([[[[1.0, 0.0], [2.0, 0.0], [3.0, 4.0]]]])
    valid = np.array([[True, True, False]])
    ade, fde = displacement(drift, GT, valid)
    assert ade[0, 0] == 0.0 and fde[0, 0] == 0.0


def test_miss_rate_threshold_is_strict() -> None:
    assert miss(np.array([1.0, 2.0, 2.01])).tolist() == [False, False, True]
    assert miss(np.array([2.5]), threshold=3.0).tolist() == [False]


def test_brier_uses_the_probability_of_the_best_mode() -> None:
    pred = modes((0.0, 3.0), (0.0, 1.0))
    probs = np.array([[0.75, 0.25]])
    assert brier_min_fde(pred, probs, GT)[0] == pytest.approx(1.0 + 0.75**2)


def test_top_k_renormalises_over_the_kept_modes() -> None:
    pred = modes(*[(0.0, float(i)) for i in range(8)])
    probs = np.array([[0.05, 0.3, 0.05, 0.2, 0.1, 0.1, 0.1, 0.1]])
    top, p = top_k(pred, probs, 6)
    assert top.shape == (1, 6, 3, 2)
    np.testing.assert_allclose(p.sum(), 1.0)
    np.testing.assert_allclose(p[0], np.array([0.3, 0.2, 0.1, 0.1, 0.1, 0.1]) / 0.9)
    assert top[0, 0, 0, 1] == 1.0 and top[0, 1, 0, 1] == 3.0
    one, p1 = top_k(pred, probs, 1)
    assert one[0, 0, 0, 1] == 1.0 and p1.tolist() == [[1.0]]


def test_classical_metrics_k1_and_k6() -> None:
    # Mode 0 (most probable) is 4 m off; mode 1 is exact.
    pred = modes((0.0, 4.0), (0.0, 0.0))
    probs = np.array([[0.6, 0.4]])
    k6 = classical_metrics(pred, probs, GT, k=6)
    assert k6 == {
        "minADE": 0.0,
        "minFDE": 0.0,
        "MR": 0.0,
        "brier_minFDE": pytest.approx(0.36),
        "count": 1.0,
    }
    k1 = classical_metrics(pred, probs, GT, k=1)
    assert (k1["minADE"], k1["minFDE"], k1["MR"], k1["brier_minFDE"]) == (4.0, 4.0, 1.0, 4.0)


def test_metrics_by_group() -> None:
    pred = np.concatenate([modes((0.0, 1.0)), modes((0.0, 3.0))])
    gt = np.concatenate([GT, GT])
    out = metrics_by_group(pred, np.ones((2, 1)), gt, np.array([0, 3]))
    assert out["non_collision"]["minFDE"] == 1.0 and out["collision_5s"]["minFDE"] == 3.0
    assert out["all"]["minFDE"] == 2.0 and out["all"]["MR"] == 0.5
    assert out["collision_1s"]["count"] == 0.0 and np.isnan(out["collision_1s"]["minADE"])


def test_bad_inputs_say_why() -> None:
    with pytest.raises(ValueError, match=r"ground truth must be \(N, T, 2\)"):
        min_ade(modes((0.0, 0.0)), GT[:, :2])
    with pytest.raises(ValueError, match="probabilities must be finite and >= 0"):
        top_k(modes((0.0, 0.0)), np.array([[-1.0]]), 6)
    with pytest.raises(ValueError, match="at least one valid"):
        min_ade(modes((0.0, 0.0)), GT, np.zeros((1, 3), dtype=bool))
    with pytest.raises(ValueError, match=r"\(N, K, T, 2\)"):
        min_fde(GT, GT)
